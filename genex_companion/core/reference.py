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
from bisect import bisect_right
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from genex_companion.core.kernel import _jit


@dataclass(frozen=True, slots=True)
class PathPoint:
    """The curve at arc length s_m: position_m, unit tangent, curvature vector [1/m] (normal
    acceleration per speed², a⊥ = V² κ), the waypoint index being flown to there."""

    s_m: float
    position_m: tuple[float, ...]
    tangent: tuple[float, ...]
    curvature_1_m: tuple[float, ...]
    waypoint_index: int


@dataclass(frozen=True, slots=True)
class Projection:
    """The vehicle's foot point on the curve: arc length s_m and its distance distance_m [m]."""

    s_m: float
    distance_m: float


class ReferencePath:
    """A sampled curve with arc length. Build it with `build_reference`.

    The arrays are kept for checks and plots; `at` and `project` run on every telemetry sample
    and read plain float lists instead (a numpy call on 2-3 components costs more than the
    arithmetic it does).
    """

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
        # tolist: the same values as Python floats and ints, converted in C
        self._s = np.asarray(s_m, dtype=float).tolist()
        self._p = [tuple(r) for r in np.asarray(position_m, dtype=float).tolist()]
        self._t = [tuple(r) for r in np.asarray(tangent, dtype=float).tolist()]
        self._c = [tuple(r) for r in np.asarray(curvature_1_m, dtype=float).tolist()]
        self._w = np.asarray(waypoint_index).astype(int).tolist()
        # 3D copies (z = 0 for a 2D path) and the polyline's cumulative chord length: a vertex
        # k is never further than chord[k] - chord[j] from vertex j, which bounds the search
        pad = (0.0,) * (3 - self.dim)
        self._xyz = [r + pad for r in self._p]
        chord = [0.0]
        for a, b in zip(self._xyz, self._xyz[1:], strict=False):
            chord.append(chord[-1] + math.dist(a, b))
        self._chord = chord
        # the same, as the contiguous arrays the compiled projection reads
        self._s_arr = np.ascontiguousarray(s_m, dtype=float)
        self._xyz_arr = np.zeros((len(self._s), 3))
        self._xyz_arr[:, : self.dim] = position_m
        self._chord_arr = np.array(chord, dtype=float)

    @property
    def s_end_m(self) -> float:
        return self._s[-1]

    def at(self, s_m: float) -> PathPoint:
        """The curve at arc length s_m (clamped to [0, s_end]), linearly interpolated."""
        S = self._s
        s = min(max(s_m, 0.0), S[-1])
        k = min(max(bisect_right(S, s) - 1, 0), len(S) - 2)
        w = (s - S[k]) / (S[k + 1] - S[k])
        u = 1.0 - w
        p0, p1 = self._p[k], self._p[k + 1]
        t0, t1 = self._t[k], self._t[k + 1]
        c0, c1 = self._c[k], self._c[k + 1]
        if self.dim == 2:
            tx, ty = u * t0[0] + w * t1[0], u * t0[1] + w * t1[1]
            n = max(math.sqrt(tx * tx + ty * ty), 1e-12)
            return PathPoint(
                s,
                (u * p0[0] + w * p1[0], u * p0[1] + w * p1[1]),
                (tx / n, ty / n),
                (u * c0[0] + w * c1[0], u * c0[1] + w * c1[1]),
                self._w[k + (w >= 0.5)],
            )
        tx, ty, tz = u * t0[0] + w * t1[0], u * t0[1] + w * t1[1], u * t0[2] + w * t1[2]
        n = max(math.sqrt(tx * tx + ty * ty + tz * tz), 1e-12)
        return PathPoint(
            s,
            (u * p0[0] + w * p1[0], u * p0[1] + w * p1[1], u * p0[2] + w * p1[2]),
            (tx / n, ty / n, tz / n),
            (u * c0[0] + w * c1[0], u * c0[1] + w * c1[1], u * c0[2] + w * c1[2]),
            self._w[k + (w >= 0.5)],
        )

    def _segment(self, s_m: float) -> tuple[int, float]:
        S = self._s
        s = min(max(s_m, 0.0), S[-1])
        k = min(max(bisect_right(S, s) - 1, 0), len(S) - 2)
        return k, (s - S[k]) / (S[k + 1] - S[k])

    def tangent_at(self, s_m: float) -> tuple[float, ...]:
        """`at(s_m).tangent` alone."""
        k, w = self._segment(s_m)
        u = 1.0 - w
        t0, t1 = self._t[k], self._t[k + 1]
        if self.dim == 2:
            tx, ty = u * t0[0] + w * t1[0], u * t0[1] + w * t1[1]
            n = max(math.sqrt(tx * tx + ty * ty), 1e-12)
            return (tx / n, ty / n)
        tx, ty, tz = u * t0[0] + w * t1[0], u * t0[1] + w * t1[1], u * t0[2] + w * t1[2]
        n = max(math.sqrt(tx * tx + ty * ty + tz * tz), 1e-12)
        return (tx / n, ty / n, tz / n)

    def position_tangent_at(self, s_m: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(`at(s_m).position_m`, `at(s_m).tangent`) from one segment search (the same
        arithmetic)."""
        k, w = self._segment(s_m)
        u = 1.0 - w
        p0, p1 = self._p[k], self._p[k + 1]
        t0, t1 = self._t[k], self._t[k + 1]
        if self.dim == 2:
            tx, ty = u * t0[0] + w * t1[0], u * t0[1] + w * t1[1]
            n = max(math.sqrt(tx * tx + ty * ty), 1e-12)
            return (u * p0[0] + w * p1[0], u * p0[1] + w * p1[1]), (tx / n, ty / n)
        tx, ty, tz = u * t0[0] + w * t1[0], u * t0[1] + w * t1[1], u * t0[2] + w * t1[2]
        n = max(math.sqrt(tx * tx + ty * ty + tz * tz), 1e-12)
        return (
            (u * p0[0] + w * p1[0], u * p0[1] + w * p1[1], u * p0[2] + w * p1[2]),
            (tx / n, ty / n, tz / n),
        )

    def position_at(self, s_m: float) -> tuple[float, ...]:
        """`at(s_m).position_m` alone (the same arithmetic)."""
        k, w = self._segment(s_m)
        u = 1.0 - w
        p0, p1 = self._p[k], self._p[k + 1]
        if self.dim == 2:
            return (u * p0[0] + w * p1[0], u * p0[1] + w * p1[1])
        return (u * p0[0] + w * p1[0], u * p0[1] + w * p1[1], u * p0[2] + w * p1[2])

    def curvature_at(self, s_m: float) -> tuple[float, ...]:
        """`at(s_m).curvature_1_m` alone."""
        k, w = self._segment(s_m)
        u = 1.0 - w
        c0, c1 = self._c[k], self._c[k + 1]
        if self.dim == 2:
            return (u * c0[0] + w * c1[0], u * c0[1] + w * c1[1])
        return (u * c0[0] + w * c1[0], u * c0[1] + w * c1[1], u * c0[2] + w * c1[2])

    def waypoint_index_at(self, s_m: float) -> int:
        """The waypoint index `at(s_m)` gives, without building the point."""
        S = self._s
        s = min(max(s_m, 0.0), S[-1])
        k = min(max(bisect_right(S, s) - 1, 0), len(S) - 2)
        return self._w[k + ((s - S[k]) / (S[k + 1] - S[k]) >= 0.5)]

    def project(
        self, position_m: Sequence[float], s_hint_m: float, back_m: float, ahead_m: float
    ) -> Projection:
        """The nearest point of the curve to position_m within [s_hint - back, s_hint + ahead].

        The window keeps the foot point local (a curve that comes back near itself, as around a
        gate, must not make the reference jump to a later or earlier pass). Beyond the ends the
        foot point is the end point.

        Exact, without measuring every segment of the window: the segment at the hint gives a
        first distance, and a segment whose chord-length bound from an already measured vertex
        is beyond the best distance so far is skipped (searched from the last foot point, a
        step costs a few segments, not the window's hundred).
        """
        s, d = _project(
            self._s_arr, self._xyz_arr, self._chord_arr,
            float(position_m[0]), float(position_m[1]),
            float(position_m[2]) if self.dim == 3 else 0.0,
            float(s_hint_m), float(back_m), float(ahead_m),
        )  # fmt: skip
        return Projection(s, d)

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



@_jit("UniTuple(float64, 2)(float64[:, ::1], int64, float64, float64, float64)")
def _segment_foot(P, k, px, py, pz):
    """(distance, fraction along) of the nearest point of segment P[k]-P[k+1] to p."""
    ax, ay, az = P[k, 0], P[k, 1], P[k, 2]
    abx, aby, abz = P[k + 1, 0] - ax, P[k + 1, 1] - ay, P[k + 1, 2] - az
    den = abx * abx + aby * aby + abz * abz
    w = ((px - ax) * abx + (py - ay) * aby + (pz - az) * abz) / (den if den > 0 else 1.0)
    w = 0.0 if w < 0.0 else (1.0 if w > 1.0 else w)
    dx, dy, dz = ax + w * abx - px, ay + w * aby - py, az + w * abz - pz
    return math.sqrt(dx * dx + dy * dy + dz * dz), w


@_jit("UniTuple(float64, 2)(float64[::1], float64[:, ::1], float64[::1], float64, float64, "
      "float64, float64, float64, float64)")  # fmt: skip
def _project(S, P, chord, px, py, pz, s_hint_m, back_m, ahead_m):
    """ReferencePath.project on the arrays: (arc length, distance) of the nearest point of the
    polyline P (rows x, y, z; arc lengths S, cumulative chord lengths `chord`) to (px, py, pz)
    within [s_hint - back, s_hint + ahead]. Compiled (core/kernel._jit): it runs on every
    telemetry sample, and as a Python loop it was most of the flight monitor's time."""
    n = len(S)
    lo = np.searchsorted(S, s_hint_m - back_m, side="left") - 1
    hi = np.searchsorted(S, s_hint_m + ahead_m, side="right") + 1
    lo, hi = max(lo, 0), min(hi, n - 1)
    if hi <= lo:
        lo, hi = max(0, hi - 1), max(hi, 1)
    k0 = min(max(np.searchsorted(S, s_hint_m, side="right") - 1, lo), hi - 1)
    best, bw = _segment_foot(P, k0, px, py, pz)
    bk = k0
    k = lo
    while k < hi:
        ax, ay, az = P[k, 0], P[k, 1], P[k, 2]
        dv = math.sqrt((px - ax) ** 2 + (py - ay) ** 2 + (pz - az) ** 2)
        # segments i >= k with chord[i + 1] < chord[k] + dv - best are all further than best
        skip_to = k + np.searchsorted(chord[k + 1 : hi + 1], chord[k] + dv - best, side="left")
        if skip_to > k:
            k = skip_to
            continue
        d, w = _segment_foot(P, k, px, py, pz)
        if d < best or (d == best and k < bk):
            best, bw, bk = d, w, k
        k += 1
    return S[bk] + bw * (S[bk + 1] - S[bk]), best
