"""The tick's timer on Linux: a CLOCK_MONOTONIC timerfd the event loop watches (the runner's)."""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import ctypes.util
import os
import sys
from collections.abc import Callable

CLOCK_MONOTONIC = 1
TFD_NONBLOCK, TFD_CLOEXEC, TFD_TIMER_ABSTIME = os.O_NONBLOCK, os.O_CLOEXEC, 1


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [("it_interval", _Timespec), ("it_value", _Timespec)]


class TimerFd:
    """A one-shot CLOCK_MONOTONIC timerfd (Linux) the event loop watches with add_reader.

    asyncio rounds its epoll timeout to whole milliseconds and a tick woken by it is up to 1 ms
    late; a timerfd armed for the absolute deadline makes epoll return when the kernel's
    high-resolution timer fires. os.timerfd_* on Python >= 3.13, libc through ctypes before.
    """

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        if hasattr(os, "timerfd_create"):
            self._fd = os.timerfd_create(CLOCK_MONOTONIC, flags=TFD_NONBLOCK | TFD_CLOEXEC)
            self._libc = None
        else:
            if not sys.platform.startswith("linux"):
                raise OSError(f"timerfd is Linux only (this is {sys.platform})")
            self._libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
            self._fd = self._libc.timerfd_create(CLOCK_MONOTONIC, TFD_NONBLOCK | TFD_CLOEXEC)
            if self._fd < 0:
                err = ctypes.get_errno()
                raise OSError(err, f"timerfd_create: {os.strerror(err)}")
        self._spec = _Itimerspec()
        self._on_fire: Callable[[TimerFd], None] | None = None

    def arm(self, deadline_s: float, period_s: float = 0.0) -> None:
        """(Re)arm the timer for the absolute monotonic time deadline_s [s] (a deadline already
        past fires at once), then every period_s [s] after it (0: once)."""
        if self._libc is None:
            os.timerfd_settime(
                self._fd, flags=TFD_TIMER_ABSTIME, initial=deadline_s + 1e-9, interval=period_s
            )
            return
        ns = int(deadline_s * 1e9) + 1  # never before the float deadline
        self._spec.it_value.tv_sec, self._spec.it_value.tv_nsec = divmod(ns, 1_000_000_000)
        self._spec.it_interval.tv_sec, self._spec.it_interval.tv_nsec = divmod(
            round(period_s * 1e9), 1_000_000_000
        )
        if self._libc.timerfd_settime(self._fd, TFD_TIMER_ABSTIME, ctypes.byref(self._spec), None):
            err = ctypes.get_errno()
            raise OSError(err, f"timerfd_settime: {os.strerror(err)}")

    def start(
        self, deadline_s: float, on_fire: Callable[[TimerFd], None], period_s: float = 0.0
    ) -> None:
        """Call on_fire(self) from the loop once the monotonic time deadline_s [s] is reached
        (at once when it has passed), then every period_s [s] (0: once); on_fire may re-arm
        with `arm` for another deadline."""
        self._on_fire = on_fire
        self._loop.add_reader(self._fd, self._fired)
        self.arm(deadline_s, period_s)

    def _fired(self) -> None:
        try:
            os.read(self._fd, 8)  # the expiry count; clears the readable state
        except BlockingIOError:
            return
        if self._on_fire is not None:
            self._on_fire(self)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._loop.remove_reader(self._fd)
        with contextlib.suppress(OSError):
            os.close(self._fd)
