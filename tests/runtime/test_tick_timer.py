"""The tick's timerfd wait (runtime/timerfd.py TimerFd) and the choice of tick.timer."""

from __future__ import annotations

import asyncio
import os
import sys
import time

import pytest

from genex_companion.mavlink.codec import MavCodec
from genex_companion.runtime.clock import PhaseLock, TickSchedule
from genex_companion.runtime.config import ConfigError, load_config
from genex_companion.runtime.daemon import Daemon
from genex_companion.runtime.timerfd import TimerFd
from tests.runtime.pair import companion_config, low_mission
from tools.loopback import free_port

linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="timerfd is Linux only")


@linux
def test_timerfd_wakes_the_loop_at_each_deadline_not_before():
    # GIVEN a timerfd on a running event loop and five deadlines 3 ms apart
    async def main() -> list[float]:
        loop = asyncio.get_running_loop()
        timer = TimerFd(loop)
        done = loop.create_future()
        start = time.monotonic()
        deadlines = [start + 0.003 * k for k in range(1, 6)] + [start - 1.0]  # one already past
        early: list[float] = []

        def fired(t: TimerFd) -> None:
            early.append(deadlines[len(early)] - time.monotonic())
            if len(early) < len(deadlines):
                t.arm(deadlines[len(early)])
            else:
                done.set_result(None)

        # WHEN the callback re-arms the timer for each next deadline
        timer.start(deadlines[0], fired)
        try:
            await asyncio.wait_for(done, 5.0)
        finally:
            timer.close()
        return early

    early = asyncio.run(main())
    # THEN every deadline fired once and none before its time (the kernel timer, not a rounded
    # epoll timeout ahead of it); the past one fired at once
    assert len(early) == 6 and max(early) <= 0.0


@linux
def test_a_periodic_timerfd_fires_every_period_without_being_rearmed():
    # GIVEN a timerfd started for a deadline 2 ms ahead with a 3 ms period
    async def main() -> list[float]:
        loop = asyncio.get_running_loop()
        timer = TimerFd(loop)
        done = loop.create_future()
        first = time.monotonic() + 0.002
        fired_at: list[float] = []

        def fired(t: TimerFd) -> None:
            fired_at.append(time.monotonic())
            if len(fired_at) == 5:
                done.set_result(None)

        # WHEN the callback never re-arms it
        timer.start(first, fired, 0.003)
        try:
            await asyncio.wait_for(done, 5.0)
        finally:
            timer.close()
        return [t - (first + 0.003 * k) for k, t in enumerate(fired_at)]

    late = asyncio.run(main())
    # THEN it fired five times, each on or after its deadline first + k * period (a slow
    # callback may make a later one coalesce, never come early)
    assert len(late) == 5
    assert min(late) >= 0.0


@linux
def test_closing_the_timerfd_releases_its_descriptor():
    async def main() -> int:
        timer = TimerFd(asyncio.get_running_loop())
        fd = timer._fd
        timer.close()
        return fd

    fd = asyncio.run(main())
    # THEN the descriptor is closed (fstat fails), nothing leaks per run
    with pytest.raises(OSError):
        os.fstat(fd)


@pytest.mark.parametrize(
    ("timer", "clock", "expected"),
    [
        ("timerfd", time.monotonic, "timerfd" if sys.platform.startswith("linux") else "sleep"),
        ("sleep", time.monotonic, "sleep"),
        ("timerfd", lambda: time.monotonic() + 5.0, "sleep"),  # not CLOCK_MONOTONIC
    ],
)
def test_the_tick_waits_on_the_timer_configured(timer, clock, expected):
    # GIVEN a daemon with tick.timer set and a clock
    cfg = companion_config(tick=dict(timer=timer))
    d = Daemon(low_mission(), cfg, clock=clock)

    async def main():
        t = d._tick_timer()
        if t is not None:
            t.close()
        return t

    # WHEN it picks its tick timer THEN it is the timerfd only for the monotonic clock on Linux
    assert ("timerfd" if asyncio.run(main()) is not None else "sleep") == expected


def test_an_unknown_tick_timer_is_refused_with_the_choices(tmp_path):
    # GIVEN a config file asking for a timer that does not exist
    f = tmp_path / "c.yaml"
    f.write_text("tick:\n  timer: spin\n")
    # THEN loading it names the field and the choices
    with pytest.raises(ConfigError, match=r"tick\.timer: .*one of timerfd, sleep"):
        load_config(f)


@pytest.mark.parametrize("timer", ["timerfd", "sleep"])
def test_an_exception_in_the_tick_ends_the_run_whichever_timer_drives_it(timer):
    async def scenario():
        # GIVEN a running daemon whose core tick has a bug, on either tick timer
        cfg = companion_config(tick=dict(timer=timer)).with_overrides(
            url=f"udpin:127.0.0.1:{free_port()}"
        )
        d = Daemon(low_mission(), cfg)
        calls = []

        def broken(now_s):
            calls.append(now_s)
            if len(calls) == 5:
                raise RuntimeError("injected tick fault")
            return []

        d.core.tick = broken
        # WHEN it runs THEN the fifth tick's exception ends it: exit 1, the error named
        code = await asyncio.wait_for(d.run(), 10)
        assert code == 1 and "injected tick fault" in d.internal_error
        assert len(calls) == 5

    asyncio.run(scenario())


@linux
def test_a_datagram_that_waited_past_the_deadline_lets_the_tick_run_first():
    async def scenario():
        # GIVEN a daemon on the timerfd whose tick deadline has just passed (its timer callback
        # not run yet: the loop is busy with the datagram that arrived at the same time)
        cfg = companion_config(tick=dict(timer="timerfd"))
        d = Daemon(low_mission(), cfg)
        order: list[str] = []
        tick, handle = d.core.tick, d.core.handle
        d.core.tick = lambda now_s: (order.append("tick"), tick(now_s))[1]
        d.core.handle = lambda msg, now_s: (order.append(msg.get_type()), handle(msg, now_s))[1]
        period = cfg.tick.period_s
        d._sched = TickSchedule(period, time.monotonic() - 0.002)
        d._phase = PhaseLock(period)
        d._prev_start = None
        d._timer = TimerFd(asyncio.get_running_loop())
        late = d._sched.deadline_s
        vehicle = MavCodec(1, 1)
        hb = vehicle.encode(vehicle.heartbeat_encode(2, 12, 0, 0, 4))
        try:
            # WHEN the datagram is handled
            d._on_data(hb, ("127.0.0.1", 14580))
        finally:
            d._timer.close()
        return order, late, d._sched.deadline_s, d._crash

    order, late, next_deadline, crash = asyncio.run(scenario())
    # THEN the overdue tick ran before the message was handled, and the schedule moved on
    assert crash is None
    assert order == ["tick", "HEARTBEAT"]
    assert next_deadline > late
