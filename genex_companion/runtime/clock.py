"""The tick schedule and timing statistics (pure; the runtime passes the monotonic time in).

Deadlines are absolute: deadline_k = t0 + k·period. A late tick never shifts the ones after it
(no drift); a tick later than a whole period skips the deadlines it missed and counts them.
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
