"""The tick schedule and timing statistics (pure; the runtime passes the monotonic time in).

Deadlines are absolute: deadline_k = t0 + k·period. A late tick never shifts the ones after it
(no drift); a tick later than a whole period skips the deadlines it missed and counts them.

PhaseLock keeps the ticks a chosen fraction of a period (`offset`) after the telemetry
arrivals. Read on arrival, half a period: both run on the same event loop, and a tick that
falls just after a LOCAL_POSITION_NED callback waits for it (a cold callback costs ~0.5 ms of
CPU). Drained at the tick, a quarter: the tick then finds the sample that has just arrived. It
estimates the arrivals' phase (circular mean) and slews t0 by at most `max_slew_s` per tick, so
the period changes by at most that much.
"""

from __future__ import annotations

import math
from collections import deque


class TickSchedule:
    """Absolute deadlines t0 + k·period_s."""

    def __init__(self, period_s: float, t0_s: float) -> None:
        if not period_s > 0.0:
            raise ValueError("period_s must be > 0")
        self.period_s = period_s
        self.t0_s = t0_s
        self.index = 0
        self.missed = 0

    @property
    def deadline_s(self) -> float:
        return self.t0_s + self.index * self.period_s

    def shift(self, delta_s: float) -> None:
        """Move every future deadline by delta_s (a phase slew, not a reset)."""
        self.t0_s += delta_s

    def advance(self, now_s: float) -> float:
        """Move to the next deadline after a tick that ran at now_s; return it.

        Deadlines already in the past are skipped (counted in `missed`), not run in a burst.
        """
        self.index += 1
        behind = math.floor((now_s - self.deadline_s) / self.period_s)
        if behind >= 0:
            self.index += behind + 1
            self.missed += behind + 1
        return self.deadline_s


class PhaseLock:
    """Estimate the phase of periodic arrivals relative to a schedule; suggest a slew."""

    def __init__(
        self,
        period_s: float,
        max_slew_s: float = 5e-5,
        alpha: float = 0.05,
        deadband: float = 0.1,
        offset: float = 0.5,
    ) -> None:
        """offset: where the ticks go, as a fraction of the period after the arrivals;
        deadband: how far (fraction of a period) they may sit from there before a slew."""
        if not 0.0 <= offset < 1.0:
            raise ValueError("offset must be in [0, 1)")
        self.period_s = period_s
        self.offset = offset
        self.deadband = deadband
        self.max_slew_s = max_slew_s
        self.alpha = alpha
        self._c = 0.0
        self._s = 0.0
        self.samples = 0

    def arrival(self, t_s: float, schedule: TickSchedule) -> None:
        """Record an arrival at t_s (monotonic s)."""
        theta = 2.0 * math.pi * ((t_s - schedule.t0_s) % self.period_s) / self.period_s
        a = self.alpha
        self._c += a * (math.cos(theta) - self._c)
        self._s += a * (math.sin(theta) - self._s)
        self.samples += 1

    @property
    def locked(self) -> bool:
        """Arrivals have a stable phase (mean resultant length > 0.5, enough samples)."""
        return self.samples >= 20 and math.hypot(self._c, self._s) > 0.5

    def slew(self, schedule: TickSchedule) -> float:
        """Shift of t0 [s] (within ±max_slew_s) toward ticks `offset` periods after the
        arrivals; 0 when not locked. The caller applies it with schedule.shift()."""
        if not self.locked:
            return 0.0
        phase = math.atan2(self._s, self._c) / (2.0 * math.pi) * self.period_s
        # ticks sit at phase 0 of the schedule; we want them at arrival phase + offset
        err = (phase + self.offset * self.period_s) % self.period_s
        if err > 0.5 * self.period_s:
            err -= self.period_s
        if abs(err) < self.deadband * self.period_s:
            return 0.0  # far enough from the arrivals: leave the period alone
        step = max(-self.max_slew_s, min(self.max_slew_s, err))
        # moving t0 moves the arrivals' phase the other way: keep the estimate consistent
        rot = -2.0 * math.pi * step / self.period_s
        c, s = math.cos(rot), math.sin(rot)
        self._c, self._s = self._c * c - self._s * s, self._c * s + self._s * c
        return step


class Samples:
    """A bounded window of float samples with percentiles (most recent `size` kept)."""

    def __init__(self, size: int = 100_000) -> None:
        self._d: deque[float] = deque(maxlen=size)
        self.count = 0

    def add(self, x: float) -> None:
        self._d.append(x)
        self.count += 1

    def __len__(self) -> int:
        return len(self._d)

    def percentile(self, q: float) -> float:
        """q in [0, 100]; nan when empty (nearest-rank on the sorted window)."""
        if not self._d:
            return math.nan
        data = sorted(self._d)
        k = min(len(data) - 1, max(0, math.ceil(q / 100.0 * len(data)) - 1))
        return data[k]

    def summary(self, scale: float = 1.0, digits: int = 3) -> dict[str, float]:
        """{p50, p99, max, n} with values multiplied by `scale` (e.g. 1e3 for ms)."""
        if not self._d:
            return {"n": 0}
        return {
            "p50": round(self.percentile(50) * scale, digits),
            "p99": round(self.percentile(99) * scale, digits),
            "max": round(max(self._d) * scale, digits),
            "n": len(self._d),
        }
