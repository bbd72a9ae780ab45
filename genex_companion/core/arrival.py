"""How a flight arrived, from its positions alone: the pass and the track's direction there.

The daemon's completion check and tools/judge_tlog.py both use this, so a flight is judged the
same way in the air and afterwards. The direction is the track's, the displacement over the
`window_s` before the pass, never the reported velocity: an estimator can report a velocity
rotated from its own positions (PX4 SIH: up to 19 deg off, measured), and the positions are
what the vehicle drew. Pure: numpy, no I/O; math frame (x east, y north, z up), 2 or 3
components.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from genex_companion.core.geometry import heading_pitch_rad, wrap_angle_rad


@dataclass(frozen=True)
class Arrival:
    """miss_m: the closest approach to the destination, between samples [m]. pass_time_s: when
    (the samples' clock) [s]. pass_index: the segment (samples k, k+1) it lies on.
    heading_error_rad / pitch_error_rad: the track's direction over the window before the
    pass minus the destination's (pitch: 0 in 2D). window_m: the length of that displacement
    [m] (0: no motion before the pass, the direction is undefined and the errors are nan)."""

    miss_m: float
    pass_time_s: float
    pass_index: int
    heading_error_rad: float
    pitch_error_rad: float
    window_m: float

    @property
    def worst_error_deg(self) -> float:
        """max(|heading error|, |pitch error|) [deg] (nan when undefined)."""
        return math.degrees(max(abs(self.heading_error_rad), abs(self.pitch_error_rad)))


def track_arrival(
    t_s: Sequence[float],
    positions_m: Sequence[Sequence[float]] | np.ndarray,
    destination_m: Sequence[float],
    direction: Sequence[float],
    window_s: float = 0.5,
) -> Arrival:
    """The pass of the destination in a sampled track and the track's direction before it.

    t_s: increasing sample times [s]; positions_m: (n, dim) with n >= 2; destination_m,
    direction: dim components (direction: the destination's unit direction). The track's
    direction is the displacement from the sample at (pass time - window_s) to the pass point;
    after the pass the vehicle brakes, so nothing after it counts.
    """
    t = np.asarray(t_s, dtype=float)
    p = np.asarray(positions_m, dtype=float)
    dim = len(destination_m)
    if p.ndim != 2 or p.shape[0] < 2 or p.shape[0] != t.shape[0] or p.shape[1] < dim:
        raise ValueError("track_arrival: expected >= 2 samples of matching times and positions")
    p = p[:, :dim]
    dest = np.asarray(destination_m, dtype=float)
    a, b = p[:-1], p[1:]
    ab = b - a
    den = np.einsum("ij,ij->i", ab, ab)
    w = np.clip(np.einsum("ij,ij->i", dest - a, ab) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    d = np.linalg.norm(a + w[:, None] * ab - dest, axis=1)
    k = int(np.argmin(d))
    pass_m = a[k] + w[k] * ab[k]
    pass_t = float(t[k] + w[k] * (t[k + 1] - t[k]))
    lo = int(np.searchsorted(t, pass_t - window_s))
    lo = min(lo, k)
    disp = pass_m - p[lo]
    length = float(np.linalg.norm(disp))
    if length <= 1e-9:
        nan = math.nan
        return Arrival(float(d[k]), pass_t, k, nan, nan, 0.0)
    h, pch = heading_pitch_rad(disp)
    fh, fp = heading_pitch_rad(direction)
    return Arrival(
        miss_m=float(d[k]),
        pass_time_s=pass_t,
        pass_index=k,
        heading_error_rad=wrap_angle_rad(h - fh),
        pitch_error_rad=(pch - fp) if dim == 3 else 0.0,
        window_m=length,
    )


class ArrivalTrack:
    """The last seconds of a flight's position samples, for `track_arrival` at its end.

    add() every new trusted sample while flying (its own clock, seconds); arrived(t_s) when the
    destination is passed; samples more than `keep_s` older than the newest are dropped, and
    none is kept from `after_s` past the arrival on (the vehicle is braking by then).
    """

    def __init__(self, keep_s: float = 3.0, after_s: float = 1.0) -> None:
        self.keep_s = keep_s
        self.after_s = after_s
        self.arrived_s: float | None = None
        self._t: list[float] = []
        self._p: list[tuple[float, ...]] = []

    def add(self, t_s: float, position_m: Sequence[float]) -> None:
        if self._t and t_s <= self._t[-1]:
            return  # not a new sample
        if self.arrived_s is not None and t_s > self.arrived_s + self.after_s:
            return
        self._t.append(t_s)
        self._p.append(tuple(position_m))
        if self.arrived_s is None:
            k = 0
            while k < len(self._t) and self._t[-1] - self._t[k] > self.keep_s:
                k += 1
            if k:
                del self._t[:k], self._p[:k]

    def arrived(self, t_s: float) -> None:
        if self.arrived_s is None:
            self.arrived_s = t_s

    def arrival(
        self, destination_m: Sequence[float], direction: Sequence[float], window_s: float
    ) -> Arrival | None:
        """The arrival judged from the kept samples (None: fewer than two)."""
        if len(self._t) < 2:
            return None
        return track_arrival(self._t, self._p, destination_m, direction, window_s)
