"""How an acceleration step is measured, the same way on a recording and on the built-in vehicle.

`accel_response(samples, demand_m_s2, duration_s)` takes (t, v) samples of the velocity along the
demand (t = 0 at the first setpoint; 50 Hz like PX4's LOCAL_POSITION_NED stream) and returns the
smoothed acceleration's 50 % time, peak, peak time and the velocity gained over the demand. The
acceleration is the least-squares slope of v over ±`half_window_s`: a finite difference of PX4's
velocity is too noisy (SIH adds sensor noise) to read a peak from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class AccelResponse:
    t50_s: float  # first time the acceleration reaches 50 % of min(demand, its peak)
    peak_m_s2: float
    peak_t_s: float
    dv_m_s: float  # v(duration) - v(0)


def _slope(points: list[tuple[float, float]]) -> float:
    n = len(points)
    mt = sum(p[0] for p in points) / n
    mv = sum(p[1] for p in points) / n
    sxx = sum((p[0] - mt) ** 2 for p in points)
    return sum((p[0] - mt) * (p[1] - mv) for p in points) / sxx if sxx else math.nan


def accel_response(
    samples: list[tuple[float, float]],
    demand_m_s2: float,
    duration_s: float,
    *,
    half_window_s: float = 0.06,
    saturated: bool = False,
) -> AccelResponse:
    """Measure one acceleration step. `saturated`: 50 % of the peak (the demand is beyond the
    tilt limit) instead of 50 % of the demand."""
    acc = []
    for t, _ in samples:
        if -0.2 <= t <= duration_s:
            w = [p for p in samples if abs(p[0] - t) <= half_window_s]
            if len(w) >= 3:
                acc.append((t, _slope(w)))
    peak_t, peak = max(acc, key=lambda p: p[1])
    level = 0.5 * (peak if saturated else demand_m_s2)
    t50 = next((t for t, a in acc if a >= level), math.nan)

    def v_at(t_s: float) -> float:
        return min(samples, key=lambda p: abs(p[0] - t_s))[1]

    return AccelResponse(t50, peak, peak_t, v_at(duration_s) - v_at(0.0))
