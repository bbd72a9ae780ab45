"""The companion at run time: a sans-I/O core and the thin asyncio runner around it.

Pure (time passed in, no asyncio, sockets or logging):
    companion.py     the core: handle(message, now), tick(now), stop(signal, now) -> outputs
    outputs.py       what the core hands to the runner
    statemachine.py  every state, event and transition, in one table
    authority.py     who is flying (a pilot's engagement, a mode taken, a disarm)
    engagement.py    the flavor's engagement steps; commands with ACK deadlines and retries
    planning.py      keep-out set-up and the route job, with one deadline
    telemetry.py     LOCAL_POSITION_NED plausibility, HEARTBEAT decoding
    control.py       the per-tick flight logic (setpoint out)
    flightplan.py    the route from the live position, the speed fit
    obstacles.py     the obstacle source (static now, tracked ones with staleness)
    config.py, clock.py
I/O (the runner and its helpers):
    daemon.py        TaskGroup, link, tick timing, signals, planning worker, logs
    tlog.py, logs.py, sdnotify.py; keepout.resolve_keepout (an asyncio adapter of the same
    pure pieces planning.py uses)
"""
