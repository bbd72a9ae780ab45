"""How a flight arrived, from its positions alone: the pass and the track's direction there.

The daemon's completion check and tools/judge_tlog.py both use this, so a flight is judged the
same way in the air and afterwards. The direction is the track's mean direction over the
`window_s` before the pass, never the reported velocity: an estimator can report a velocity
rotated from its own positions (PX4 SIH: up to 19 deg off, measured), and the positions are
what the vehicle drew.

It is the displacement of a least-squares fit of the positions (`fit_track`), not of two
samples: a reported position with 5 cm of noise turns a two-sample 0.5 s displacement at
2.7 m/s by 3 deg (1 sigma) and a good arrival measured -3.5 deg. The fit is a cubic in time
before the pass joined at the pass, position and velocity continuous (a velocity cannot jump),
to a free acceleration after it (the braking begins there), over the shortest span of
FIT_EXTRA_S whose standard error (from the fit's residuals, white noise) is within the
caller's `max_se_deg`; on an autopilot's smooth estimate that is the first, the window
itself. Pure: numpy, no I/O; math frame (x east, y north, z up), 2 or 3 components.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from genex_companion.core.geometry import heading_pitch_rad, wrap_angle_rad

# The fit's span around the pass [s]: (before, after) = (window_s + extra before, extra after),
# tried in order. The first is the window itself; the longer ones are for noisy positions
# (measured: the real PX4 and ArduCopter tlogs, noise-free, all take the first; 5 cm of
# noise on the built-in vehicle at 2.7 m/s needs 1.5-2.5 s before and 1 s after).
FIT_EXTRA_S = ((0.0, 0.0), (0.1, 0.1), (0.2, 0.2), (0.3, 0.3), (0.5, 0.5), (0.75, 0.75),
               (1.0, 1.0), (1.5, 1.0), (2.0, 1.0))  # fmt: skip
FIT_MAX_BEFORE_S = max(b for b, _ in FIT_EXTRA_S)  # beyond the window
FIT_MAX_AFTER_S = max(a for _, a in FIT_EXTRA_S)
# the daemon's arrival (its foot point passing the destination) comes at or just after the pass
PASS_AFTER_ARRIVED_S = 0.2
MIN_AFTER_SAMPLES = 2  # fewer after the pass: the fit uses the samples before it only
MIN_DOF = 2  # samples beyond the fit's parameters, for its residual variance


@dataclass(frozen=True)
class Arrival:
    """miss_m: the closest approach to the destination, between samples [m]. pass_time_s: when
    (the samples' clock) [s]. pass_index: the segment (samples k, k+1) it lies on.
    heading_error_rad / pitch_error_rad: the track's direction over the window before the
    pass minus the destination's (pitch: 0 in 2D). window_m: the length of that displacement
    [m] (0: no motion before the pass, the direction is undefined and the errors are nan).
    error_se_rad: the standard error of the larger of the two errors (nan: too few samples for
    a fit, the two-sample displacement). fit_span_s: the fit's (before, after) the pass [s]."""

    miss_m: float
    pass_time_s: float
    pass_index: int
    heading_error_rad: float
    pitch_error_rad: float
    window_m: float
    error_se_rad: float = math.nan
    fit_span_s: tuple[float, float] = (0.0, 0.0)

    @property
    def worst_error_deg(self) -> float:
        """max(|heading error|, |pitch error|) [deg] (nan when undefined)."""
        return math.degrees(max(abs(self.heading_error_rad), abs(self.pitch_error_rad)))

    @property
    def error_se_deg(self) -> float:
        return math.degrees(self.error_se_rad)


@dataclass(frozen=True)
class TrackFit:
    """displacement_m: the fitted track's displacement over the window before the pass (dim
    components) [m]; se_m: its standard error per component [m]; span_s: (before, after)."""

    displacement_m: np.ndarray
    se_m: float
    span_s: tuple[float, float]


def fit_track(
    t_s: np.ndarray, p_m: np.ndarray, pass_t_s: float, window_s: float,
    before_s: float, after_s: float,
) -> TrackFit | None:  # fmt: skip
    """The least-squares track over [pass - before_s, pass + after_s] and its displacement
    over [pass - window_s, pass] (None: too few samples for the fit)."""
    m = (t_s >= pass_t_s - before_s) & (t_s <= pass_t_s + after_s)
    tau = (t_s[m] - pass_t_s) / window_s  # in windows: a well-conditioned design
    p = p_m[m]
    post = int(np.count_nonzero(tau > 0.0))
    if post < MIN_AFTER_SAMPLES:
        keep = tau <= 0.0
        tau, p, post = tau[keep], p[keep], 0
    neg = np.minimum(tau, 0.0)
    cols = [np.ones_like(tau), tau, neg * neg, neg * neg * neg]
    if post:
        pos = np.maximum(tau, 0.0)
        cols.append(pos * pos)
    x = np.stack(cols, axis=1)
    n, k = x.shape
    if n < k + MIN_DOF:
        return None
    xtx = x.T @ x
    if np.linalg.matrix_rank(xtx) < k:
        return None
    inv = np.linalg.inv(xtx)
    coef = inv @ (x.T @ p)
    r = p - x @ coef
    s2 = float(np.einsum("ij,ij->", r, r)) / (p.shape[1] * (n - k))
    # displacement = fit(0) - fit(-1 window): (0, 1, -1, 1, 0) . coef
    g = np.zeros(k)
    g[1], g[2], g[3] = 1.0, -1.0, 1.0
    se = math.sqrt(max(0.0, s2 * float(g @ inv @ g)))
    return TrackFit(g @ coef, se, (before_s, after_s))


def track_arrival(
    t_s: Sequence[float],
    positions_m: Sequence[Sequence[float]] | np.ndarray,
    destination_m: Sequence[float],
    direction: Sequence[float],
    window_s: float = 0.5,
    max_se_deg: float = 0.35,
    pass_by_s: float | None = None,
) -> Arrival:
    """The pass of the destination in a sampled track and the track's direction before it.

    t_s: increasing sample times [s]; positions_m: (n, dim) with n >= 2; destination_m,
    direction: dim components (direction: the destination's unit direction). The direction is
    the fitted track's displacement over the window_s before the pass, from the first span of
    FIT_EXTRA_S whose standard error is within max_se_deg (none: the span with the least);
    with too few samples for any fit, the displacement between two samples. pass_by_s: the pass
    is sought among the samples up to this time only (a braking that overshoots and comes back
    over the destination, or a hold returning to it, is not the pass).
    """
    t = np.asarray(t_s, dtype=float)
    p = np.asarray(positions_m, dtype=float)
    dim = len(destination_m)
    if p.ndim != 2 or p.shape[0] < 2 or p.shape[0] != t.shape[0] or p.shape[1] < dim:
        raise ValueError("track_arrival: expected >= 2 samples of matching times and positions")
    p = p[:, :dim]
    dest = np.asarray(destination_m, dtype=float)
    n_seek = len(t) if pass_by_s is None else max(2, int(np.searchsorted(t, pass_by_s, "right")))
    a, b = p[: n_seek - 1], p[1:n_seek]
    ab = b - a
    den = np.einsum("ij,ij->i", ab, ab)
    w = np.clip(np.einsum("ij,ij->i", dest - a, ab) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    d = np.linalg.norm(a + w[:, None] * ab - dest, axis=1)
    k = int(np.argmin(d))
    pass_m = a[k] + w[k] * ab[k]
    pass_t = float(t[k] + w[k] * (t[k + 1] - t[k]))
    fh, fp = heading_pitch_rad(direction)

    def errors(disp: np.ndarray, se_m: float) -> tuple[float, float, float, float]:
        length = float(np.linalg.norm(disp))
        h, pch = heading_pitch_rad(disp)
        se = se_m / max(float(np.linalg.norm(disp[:2])), 1e-12)
        if dim == 3:
            se = max(se, se_m / max(length, 1e-12))
        return wrap_angle_rad(h - fh), (pch - fp) if dim == 3 else 0.0, length, se

    best = None
    for extra_before, after in FIT_EXTRA_S:
        fit = fit_track(t, p, pass_t, window_s, window_s + extra_before, after)
        if fit is None or float(np.linalg.norm(fit.displacement_m)) <= 1e-9:
            continue
        e = errors(fit.displacement_m, fit.se_m)
        if best is None or e[3] < best[0][3]:
            best = (e, fit.span_s)
        if math.degrees(e[3]) <= max_se_deg:
            best = (e, fit.span_s)
            break
    if best is not None:
        (h_err, p_err, length, se), span = best
        return Arrival(float(d[k]), pass_t, k, h_err, p_err, length, se, span)
    lo = min(int(np.searchsorted(t, pass_t - window_s)), k)
    disp = pass_m - p[lo]
    length = float(np.linalg.norm(disp))
    if length <= 1e-9:
        nan = math.nan
        return Arrival(float(d[k]), pass_t, k, nan, nan, 0.0)
    h_err, p_err, length, _ = errors(disp, 0.0)
    return Arrival(float(d[k]), pass_t, k, h_err, p_err, length)


class ArrivalTrack:
    """The last seconds of a flight's position samples, for `track_arrival` at its end.

    add() every new trusted sample while flying (its own clock, seconds); arrived(t_s) when the
    destination is passed; samples more than `keep_s` older than the newest are dropped, and
    none is kept from `after_s` past the arrival on (the fit takes at most FIT_MAX_AFTER_S
    after the pass, and the braking ends the flight's track).
    """

    def __init__(self, keep_s: float = 3.0, after_s: float = 1.0) -> None:
        self.keep_s = keep_s
        self.after_s = after_s
        self.arrived_s: float | None = None
        self.closed = False  # a sample came after_s past the arrival: nothing more is kept
        self._t: list[float] = []
        self._p: list[tuple[float, ...]] = []

    def add(self, t_s: float, position_m: Sequence[float]) -> None:
        if self._t and t_s <= self._t[-1]:
            return  # not a new sample
        if self.arrived_s is not None and t_s > self.arrived_s + self.after_s:
            self.closed = True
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
        self,
        destination_m: Sequence[float],
        direction: Sequence[float],
        window_s: float,
        max_se_deg: float = 0.35,
    ) -> Arrival | None:
        """The arrival judged from the kept samples (None: fewer than two)."""
        if len(self._t) < 2:
            return None
        by = None if self.arrived_s is None else self.arrived_s + PASS_AFTER_ARRIVED_S
        return track_arrival(
            self._t, self._p, destination_m, direction, window_s, max_se_deg, pass_by_s=by
        )
