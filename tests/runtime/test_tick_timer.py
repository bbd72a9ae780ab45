"""The tick's timerfd wait (runtime/daemon.py _TimerFd) and the choice of tick.timer."""

from __future__ import annotations

import asyncio
import os
import sys
import time

import pytest

from genex_companion.runtime.config import ConfigError, load_config
from genex_companion.runtime.daemon import Daemon, _TimerFd
from tests.runtime.pair import companion_config, low_mission

linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="timerfd is Linux only")


@linux
def test_timerfd_wakes_the_loop_at_each_deadline_not_before():
    # GIVEN a timerfd on a running event loop
    async def main() -> list[float]:
        timer = _TimerFd(asyncio.get_running_loop())
        early = []
        try:
            # WHEN the tick waits for five deadlines 3 ms apart, and once for one already past
            start = time.monotonic()
            for k in range(1, 6):
                deadline = start + 0.003 * k
                await timer.sleep_until(deadline)
                early.append(deadline - time.monotonic())
            await timer.sleep_until(time.monotonic() - 1.0)
        finally:
            timer.close()
        return early

    early = asyncio.run(main())
    # THEN no wait returned before its deadline (the kernel timer fired, not a rounded epoll
    # timeout ahead of it)
    assert len(early) == 5 and max(early) <= 0.0


@linux
def test_closing_the_timerfd_releases_its_descriptor():
    async def main() -> int:
        timer = _TimerFd(asyncio.get_running_loop())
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
