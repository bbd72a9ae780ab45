"""The companion core (sans-I/O): MAVLink messages and the time in, frames to send and records out.

    companion.py    Companion: handle(message, now), tick(now), stop(signal, now), ... -> outputs
    outputs.py      what comes out: Send, Log, Entered, StartPlanning, CancelPlanning, Finished
    authority.py    who is flying: a pilot's engagement, a mode taken, a disarm (pure rules)
    engagement.py   the flavor's engagement steps (POLICIES[...].engage_steps) and the commands
                    with their ACK deadlines and retries
    planning.py     keep-out set-up (origin, fence) and the route job, with its deadline

Nothing here imports asyncio, sockets or logging: the runner (runtime/daemon.py) does the I/O,
the timing and the logging, and the tests drive the core in memory with an injected clock.
"""
