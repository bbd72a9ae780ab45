"""The planned path as a curve the vehicle is held to: speed-up line, GENEX fly-out, run-out (pure).

The planner checks the route by flying GENEX on the paper's constant-speed model
(core/simulator.fly). With t_go = R/V that path does not depend on the speed, so it is a curve
in space: the tracker sends the autopilot the point of that curve nearest the vehicle (position),
the tangent times the reference speed (velocity) and the curvature times the speed squared
(acceleration, feed-forward), and the autopilot's own position and velocity loops close the
tracking. Indexed by arc length, the reference never runs ahead of the vehicle.

The curve, in the mission's math frame (x east, y north, z up; 2 or 3 components):
    [0, s_handover]          straight speed-up from the start point along the start direction
    [s_handover, s_destination]  the fly-out, sampled about every `spacing_m`
    [s_destination, s_end]   straight on along the final direction (the vehicle passes the
                             destination on the curve, not at the end of it)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PathPoint:
    """The curve at arc length s_m: position_m, unit tangent, curvature vector [1/m] (normal
    acceleration per speed², a⊥ = V² κ), the waypoint index being flown to there."""

    s_m: float
    position_m: tuple[float, ...]
    tangent: tuple[float, ...]
    curvature_1_m: tuple[float, ...]
    waypoint_index: int


@dataclass(frozen=True)
class Projection:
    """The vehicle's foot point on the curve: arc length s_m and its distance distance_m [m]."""

    s_m: float
    distance_m: float


class ReferencePath:
    """A sampled curve with arc length. Build it with `build_reference`."""

    def __init__(
        self,
        s_m: np.ndarray,
        position_m: np.ndarray,
        tangent: np.ndarray,
        curvature_1_m: np.ndarray,
        waypoint_index: np.ndarray,
        s_handover_m: float,
        s_destination_m: float,
    ) -> None:
        if len(s_m) < 2 or np.any(np.diff(s_m) <= 0.0):
            raise ValueError("a reference path needs >= 2 samples with increasing arc length")
        self.s_m = s_m
        self.position_m = position_m
        self.tangent = tangent
        self.curvature_1_m = curvature_1_m
        self.waypoint_index = waypoint_index
        self.s_handover_m = s_handover_m
        self.s_destination_m = s_destination_m
        self.dim = position_m.shape[1]

    @property
    def s_end_m(self) -> float:
        return float(self.s_m[-1])

    def at(self, s_m: float) -> PathPoint:
        """The curve at arc length s_m (clamped to [0, s_end]), linearly interpolated."""
        s = min(max(s_m, 0.0), self.s_end_m)
        k = int(np.searchsorted(self.s_m, s, side="right")) - 1
        k = min(max(k, 0), len(self.s_m) - 2)
        w = (s - self.s_m[k]) / (self.s_m[k + 1] - self.s_m[k])
        p = (1.0 - w) * self.position_m[k] + w * self.position_m[k + 1]
        t = (1.0 - w) * self.tangent[k] + w * self.tangent[k + 1]
        t = t / max(float(np.linalg.norm(t)), 1e-12)
        c = (1.0 - w) * self.curvature_1_m[k] + w * self.curvature_1_m[k + 1]
        return PathPoint(
            s, tuple(map(float, p)), tuple(map(float, t)), tuple(map(float, c)),
            int(self.waypoint_index[k + (w >= 0.5)]),
        )  # fmt: skip

    def project(
        self, position_m: Sequence[float], s_hint_m: float, back_m: float, ahead_m: float
    ) -> Projection:
        """The nearest point of the curve to position_m within [s_hint - back, s_hint + ahead].

        The window keeps the foot point local (a curve that comes back near itself, as around a
        gate, must not make the reference jump to a later or earlier pass). Beyond the ends the
        foot point is the end point.
        """
        p = np.asarray(position_m[: self.dim], dtype=float)
        lo = int(np.searchsorted(self.s_m, s_hint_m - back_m, side="left")) - 1
        hi = int(np.searchsorted(self.s_m, s_hint_m + ahead_m, side="right")) + 1
        lo, hi = max(lo, 0), min(hi, len(self.s_m) - 1)
        if hi <= lo:
            lo, hi = max(0, hi - 1), max(hi, 1)
        a = self.position_m[lo:hi]
        b = self.position_m[lo + 1 : hi + 1]
        ab = b - a
        den = np.einsum("ij,ij->i", ab, ab)
        w = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.where(den > 0, den, 1.0), 0.0, 1.0)
        foot = a + w[:, None] * ab
        d = np.linalg.norm(foot - p, axis=1)
        j = int(np.argmin(d))
        s = float(self.s_m[lo + j] + w[j] * (self.s_m[lo + j + 1] - self.s_m[lo + j]))
        return Projection(s, float(d[j]))

    def distance_m(self, position_m: Sequence[float]) -> float:
        """Distance from position_m to the whole curve [m] (no window; for checks and tests)."""
        return self.project(position_m, 0.0, 0.0, self.s_end_m + 1.0).distance_m


def build_reference(
    start_m: Sequence[float],
    handover_m: Sequence[float],
    flyout_position_m: np.ndarray,
    flyout_velocity_m_s: np.ndarray,
    flyout_accel_m_s2: np.ndarray,
    flyout_waypoint_index: np.ndarray,
    destination_m: Sequence[float],
    runout_m: float,
    spacing_m: float = 0.05,
) -> ReferencePath:
    """The curve from the start point through the fly-out (rows of a simulator.Flight, which
    starts at handover_m) and `runout_m` beyond the destination. Fly-out samples are thinned
    to about one per `spacing_m` [m]."""
    start = np.asarray(start_m, dtype=float)
    hand = np.asarray(handover_m, dtype=float)
    fp = np.asarray(flyout_position_m, dtype=float)
    fv = np.asarray(flyout_velocity_m_s, dtype=float)
    fa = np.asarray(flyout_accel_m_s2, dtype=float)
    speed = np.linalg.norm(fv, axis=1)
    if len(fp) < 2 or not np.all(speed > 0.0):
        raise ValueError("the fly-out needs >= 2 samples with a non-zero speed")
    tang = fv / speed[:, None]
    along = np.einsum("ij,ij->i", fa, tang)
    curv = (fa - along[:, None] * tang) / (speed * speed)[:, None]
    # thin the fly-out to ~spacing_m, always keeping the last sample
    seg = np.linalg.norm(np.diff(fp, axis=0), axis=1)
    s_f = np.concatenate([[0.0], np.cumsum(seg)])
    keep = np.unique(np.concatenate([np.searchsorted(s_f, np.arange(0.0, s_f[-1], spacing_m)),
                                     [len(fp) - 1]]))  # fmt: skip
    fp, tang, curv, s_f = fp[keep], tang[keep], curv[keep], s_f[keep]
    widx = np.asarray(flyout_waypoint_index, dtype=int)[keep]
    dim = fp.shape[1]
    d0 = hand - start
    line = float(np.linalg.norm(d0))
    u0 = d0 / line if line > 1e-9 else tang[0]
    n_line = max(math.ceil(line / spacing_m), 1)
    s_line = np.linspace(0.0, line, n_line + 1)[:-1]
    p_line = start + s_line[:, None] * u0
    last_t = tang[-1]
    s_run = np.linspace(0.0, runout_m, max(math.ceil(runout_m / spacing_m), 1) + 1)[1:]
    p_run = fp[-1] + s_run[:, None] * last_t
    s_all = np.concatenate([s_line, line + s_f, line + s_f[-1] + s_run])
    keep_inc = np.concatenate([[True], np.diff(s_all) > 1e-9])
    pos = np.concatenate([p_line, fp, p_run])[keep_inc]
    tan = np.concatenate([np.tile(u0, (len(s_line), 1)), tang, np.tile(last_t, (len(s_run), 1))])
    cur = np.concatenate([np.zeros((len(s_line), dim)), curv, np.zeros((len(s_run), dim))])
    wi = np.concatenate([np.full(len(s_line), widx[0]), widx, np.full(len(s_run), widx[-1])])
    s_all = s_all[keep_inc]
    # the destination's arc length: the closest approach of the fly-out's last part
    dest = np.asarray(destination_m, dtype=float)
    tail = s_all >= line + 0.5 * s_f[-1]
    k = int(np.argmin(np.where(tail, np.linalg.norm(pos - dest, axis=1), np.inf)))
    return ReferencePath(
        s_all, pos, tan[keep_inc], cur[keep_inc], wi[keep_inc], line, float(s_all[k])
    )
