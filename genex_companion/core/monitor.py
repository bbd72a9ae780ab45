"""The flight monitor: is the vehicle where the plan said, and will it stay clear? (pure)

Fed every trusted state (time passed in), it keeps:
- the distance of the vehicle from the planned path (core/reference.ReferencePath),
- the clearance now (and the nearest obstacle), and the clearance predicted `horizon_s` ahead:
  while the path is checked, along the planned path from the vehicle's foot point at its speed
  along it, with its present offset from the path and its velocity across it (the autopilot
  follows the path: a straight line p + v τ cuts through the curves GENEX flies around an
  obstacle, and the stop such a false trip starts goes straight on into it); otherwise from
  the measured position and velocity and the commanded acceleration,
- the achieved acceleration, from the telemetry's velocity over at least `accel_window_s`
  (a finite difference over one 50 Hz sample would turn centimetres per second of noise into
  metres per second squared).
`update` returns a Trip the first time a bound is left; the runtime then brakes and holds. A
flight whose measured path came closer than `min_clearance_m` to an obstacle (or inside one) is
recorded as such whatever happened next: it is never "complete".
Math frame (x east, y north, z up); 2D missions use the horizontal components.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from genex_companion.core.geometry import Obstacle, surface_distance_m
from genex_companion.core.reference import ReferencePath

TRACKING, CLEARANCE = "tracking", "clearance"
# the smallest ball the nearest-obstacle candidates are kept for [m] (see FlightMonitor._near)
NEAR_RADIUS_M = 4.0


@dataclass(frozen=True)
class MonitorLimits:
    """max_path_distance_m: the vehicle may be this far from the planned path [m].
    min_clearance_m: the flight's margin to every obstacle surface [m].
    min_predicted_clearance_m: bound on the clearance predicted horizon_s [s] ahead [m].
    accel_window_s: the achieved acceleration is a velocity difference over >= this [s].
    tracking_confirm_s: the path bound trips once left this long without a break [s] (a
    disarm or a pilot's take-over shows in the next 1 Hz HEARTBEAT and is the better reason;
    the clearance bounds trip at once)."""

    max_path_distance_m: float = 1.0
    min_clearance_m: float = 0.1
    min_predicted_clearance_m: float = 0.0
    horizon_s: float = 1.0
    accel_window_s: float = 0.2
    tracking_confirm_s: float = 0.0


@dataclass(frozen=True)
class Trip:
    """A bound left: kind is TRACKING or CLEARANCE; reason is one line for the operator."""

    kind: str
    reason: str
    t_s: float


@dataclass
class Closest:
    """The closest the measured path came to any obstacle: clearance_m (negative inside),
    obstacle (1-based, as in the mission file), where and when."""

    clearance_m: float = math.inf
    obstacle: int | None = None
    position_m: tuple[float, ...] | None = None
    t_s: float | None = None


class FlightMonitor:
    """One flight's monitor. `update` per trusted state; `tripped` once a bound was left."""

    def __init__(
        self,
        path: ReferencePath | None,
        obstacles: Sequence[Obstacle],
        dim: int,
        limits: MonitorLimits,
    ) -> None:
        self.path = path
        self.obstacles = tuple(obstacles)
        self.dim = dim
        self.limits = limits
        self.closest = Closest()
        self.min_predicted_clearance_m = math.inf
        self.max_path_distance_m = 0.0
        self.path_distance_m = math.nan
        self.s_m = 0.0  # the vehicle's foot point on the path (arc length)
        self.peak_achieved_accel_m_s2 = 0.0
        self.clearance_m = math.inf  # the clearance of the last update
        self.tripped: Trip | None = None
        # (1-based index, centre x, y, z or None (a circle), radius) of the candidates
        self._near_obstacles: list[tuple[int, float, float, float | None, float]] = []
        self._near_center: tuple[float, ...] | None = None
        self._near_radius_m = 0.0
        self._path_clear: list[float] | None = None  # the path's clearance per sample
        self._half_chord_m = 0.0
        self._velocities: deque[tuple[float, tuple[float, ...]]] = deque()
        self._last_sample_s: float | None = None
        self._off_path_since_s: float | None = None

    @property
    def breached(self) -> bool:
        """The measured path came within min_clearance_m of an obstacle (or went inside)."""
        return self.closest.clearance_m < self.limits.min_clearance_m

    def clearance_line(self) -> str:
        c = self.closest
        if c.obstacle is None:
            return "no obstacles"
        ob = self.obstacles[c.obstacle - 1]
        where = "inside" if c.clearance_m < 0.0 else "from"
        return (
            f"{abs(c.clearance_m):.2f} m {where} obstacle {c.obstacle} (centre "
            f"{_fmt(ob.center_m)}, radius {ob.radius_m:g} m) at {_fmt(c.position_m or ())}"
        )

    def update(
        self,
        t_s: float,
        position_m: Sequence[float],
        velocity_m_s: Sequence[float],
        accel_cmd_m_s2: Sequence[float] | None = None,
        *,
        sample_time_s: float | None = None,
        check_path: bool = True,
        track_velocity_m_s: Sequence[float] | None = None,
    ) -> Trip | None:
        """One trusted state at t_s [s]. sample_time_s: the autopilot's sample time (a repeated
        one, an extrapolated state, is not used for the achieved acceleration). check_path:
        hold the vehicle to the planned path (off while taking off and braking).
        track_velocity_m_s: the velocity of the track the reported positions draw [m/s] (the
        controller's estimate), which the prediction along the path drifts with; None: the
        reported velocity. Real PX4 SIH reports a velocity turned 10-14° from its own track
        for seconds (0.75 m/s across the path at 2.7 m/s): drifted a second with that, the
        prediction put paper-2d-two's vehicle into an obstacle it passed 0.55 m clear."""
        lim, d = self.limits, self.dim
        if d == 2:
            p = (float(position_m[0]), float(position_m[1]))
            v = (float(velocity_m_s[0]), float(velocity_m_s[1]))
        else:
            p = (float(position_m[0]), float(position_m[1]), float(position_m[2]))
            v = (float(velocity_m_s[0]), float(velocity_m_s[1]), float(velocity_m_s[2]))
        if sample_time_s is not None and sample_time_s != self._last_sample_s:
            self._last_sample_s = sample_time_s
            self._achieved(sample_time_s, v)
        trip: Trip | None = None
        a = tuple(accel_cmd_m_s2[:d]) if accel_cmd_m_s2 is not None else (0.0,) * d
        h = lim.horizon_s
        speed = math.hypot(*v)
        along = None
        if check_path and self.path is not None:
            pr = self.path.project(p, self.s_m, 1.0, 1.0 + 2.0 * speed)
            tv = track_velocity_m_s
            vt = v if tv is None else tuple(float(x) for x in tv[:d])
            along = self._path_motion(pr.s_m, p, vt)
            # the predicted points lie within (speed along + speed across) x tau of p
            reach = (along[1] + math.hypot(*along[3])) * h
        else:
            reach = speed * h + 0.5 * math.hypot(*a) * h * h
        self._near(p, reach)
        clear, k = self._clearance(p)
        self.clearance_m = clear
        if clear < self.closest.clearance_m:
            self.closest = Closest(clear, k, p, t_s)
        if clear < lim.min_clearance_m:
            trip = Trip(CLEARANCE, f"the vehicle is {self.clearance_line()}, inside the flight's "
                        f"margin of {lim.min_clearance_m:g} m", t_s)  # fmt: skip
        # Every predicted point lies within `reach` of p, so its clearance is at least
        # clear - reach: when that can neither trip nor lower the flight's minimum, the five
        # points need not be measured (most of a flight; same minimum, same trips).
        floor = max(self.min_predicted_clearance_m, lim.min_predicted_clearance_m)
        if clear - reach > floor + 1e-9:
            pred, kp, tau = math.inf, None, 0.0
        elif along is not None:
            if self._along_bound(*along) > floor + 1e-9:
                pred, kp, tau = math.inf, None, 0.0  # the same argument, from the path's side
            else:
                pred, kp, tau = self._predicted_along(*along)
        else:
            pred, kp, tau = self._predicted(p, v, a)
        self.min_predicted_clearance_m = min(self.min_predicted_clearance_m, pred)
        if trip is None and pred < lim.min_predicted_clearance_m:
            trip = Trip(CLEARANCE, f"clearance predicted {tau:.2f} s ahead is {pred:.2f} m from "
                        f"obstacle {kp} (bound {lim.min_predicted_clearance_m:g} m) at "
                        f"{speed:.2f} m/s", t_s)  # fmt: skip
        if along is not None:
            self.s_m, self.path_distance_m = pr.s_m, pr.distance_m
            self.max_path_distance_m = max(self.max_path_distance_m, pr.distance_m)
            off = pr.distance_m > lim.max_path_distance_m
            if not off:
                self._off_path_since_s = None
            elif self._off_path_since_s is None:
                self._off_path_since_s = t_s
            confirmed = off and t_s - self._off_path_since_s >= lim.tracking_confirm_s
            if trip is None and confirmed:
                trip = Trip(TRACKING, f"the vehicle is {pr.distance_m:.2f} m from the planned "
                            f"path (bound {lim.max_path_distance_m:g} m) at {_fmt(p)}, "
                            f"{pr.s_m:.1f} m along it", t_s)  # fmt: skip
        if trip is not None and self.tripped is None:
            self.tripped = trip
            return trip
        return None

    def _clearance(self, p: tuple[float, ...]) -> tuple[float, int | None]:
        """The nearest obstacle surface from p, among the candidates of `_near`: surface_distance_m
        written out for the few candidates (it runs six times per update)."""
        best, k = math.inf, None
        hypot = math.hypot
        x, y = p[0], p[1]
        z = p[2] if len(p) > 2 else None
        for i, cx, cy, cz, r in self._near_obstacles:
            if cz is None:
                c = hypot(x - cx, y - cy) - r
            else:
                c = hypot(x - cx, y - cy, (cz if z is None else z) - cz) - r
            if c < best:
                best, k = c, i
        return best, k

    def _near(self, p: tuple[float, ...], reach_m: float) -> None:
        """Keep the obstacles that can be the nearest one from any point within reach_m of p.

        Built at a centre c for a ball of radius R: with D the clearance at c, an obstacle
        further than D + 2R from c is, from any point of the ball, further than the obstacle
        nearest c (surface distance changes at most as fast as the point moves), so it cannot
        be the nearest. The set is rebuilt (one pass over all obstacles) only when the points
        asked for leave the ball: every update measures a few obstacles, not all of them.
        """
        c = self._near_center
        if c is not None and math.dist(p, c) + reach_m <= self._near_radius_m:
            return
        radius = max(NEAR_RADIUS_M, 2.0 * reach_m)
        dist = [surface_distance_m(p, ob) for ob in self.obstacles]
        bound = min(dist, default=math.inf) + 2.0 * radius
        self._near_obstacles = [
            (i + 1, ob.center_m[0], ob.center_m[1],
             ob.center_m[2] if len(ob.center_m) > 2 else None, ob.radius_m)
            for i, (ob, d) in enumerate(zip(self.obstacles, dist, strict=True))
            if d <= bound
        ]  # fmt: skip
        self._near_center, self._near_radius_m = p, radius

    def _predicted(self, p, v, a) -> tuple[float, int | None, float]:
        """Smallest clearance over the next horizon_s at p + v τ + a τ²/2 (5 points)."""
        best, k, when = math.inf, None, 0.0
        h = self.limits.horizon_s
        three = len(p) > 2
        for j in range(1, 6):
            tau = h * j / 5.0
            if three:
                q = (
                    p[0] + v[0] * tau + 0.5 * a[0] * tau * tau,
                    p[1] + v[1] * tau + 0.5 * a[1] * tau * tau,
                    p[2] + v[2] * tau + 0.5 * a[2] * tau * tau,
                )
            else:
                q = (
                    p[0] + v[0] * tau + 0.5 * a[0] * tau * tau,
                    p[1] + v[1] * tau + 0.5 * a[1] * tau * tau,
                )
            c, i = self._clearance(q)
            if c < best:
                best, k, when = c, i, tau
        return best, k, when

    def _path_motion(self, s_m: float, p, v) -> tuple:
        """(foot point s, speed along the path >= 0, offset from the path, velocity across it)."""
        path = self.path
        r, t = path.position_tangent_at(s_m)
        if len(t) == 2:
            u = v[0] * t[0] + v[1] * t[1]
            offset: tuple = (p[0] - r[0], p[1] - r[1])
            across: tuple = (v[0] - u * t[0], v[1] - u * t[1])
        else:
            u = v[0] * t[0] + v[1] * t[1] + v[2] * t[2]
            offset = (p[0] - r[0], p[1] - r[1], p[2] - r[2])
            across = (v[0] - u * t[0], v[1] - u * t[1], v[2] - u * t[2])
        return s_m, max(u, 0.0), offset, across

    def _along_bound(self, s_m: float, u: float, offset, across) -> float:
        """A lower bound of `_predicted_along`: the path's least clearance over the samples
        the predicted foot points fall between, less how far the predicted points can be from
        them (clearance changes at most as fast as the point moves)."""
        if self._path_clear is None:
            self._path_clear, self._half_chord_m = _path_clearance(self.path, self.obstacles)
        S = self.path._s
        h = self.limits.horizon_s
        lo = max(bisect_right(S, s_m) - 1, 0)
        hi = min(bisect_right(S, s_m + u * h) + 1, len(S))
        least = min(self._path_clear[lo:hi])
        return least - self._half_chord_m - math.hypot(*offset) - math.hypot(*across) * h

    def _predicted_along(self, s_m: float, u: float, offset, across) -> tuple:
        """Smallest clearance over the next horizon_s (5 points) at path(s + u τ) + offset +
        across · τ: the vehicle goes on along the path, keeping its offset and drifting off it
        at its present rate."""
        best, k, when = math.inf, None, 0.0
        h = self.limits.horizon_s
        at = self.path.position_at
        three = len(offset) > 2
        for j in range(1, 6):
            tau = h * j / 5.0
            r = at(s_m + u * tau)
            if three:
                q: tuple = (r[0] + offset[0] + across[0] * tau, r[1] + offset[1] + across[1] * tau,
                            r[2] + offset[2] + across[2] * tau)  # fmt: skip
            else:
                q = (r[0] + offset[0] + across[0] * tau, r[1] + offset[1] + across[1] * tau)
            c, i = self._clearance(q)
            if c < best:
                best, k, when = c, i, tau
        return best, k, when

    def _achieved(self, t_s: float, v: tuple[float, ...]) -> None:
        q = self._velocities
        q.append((t_s, v))
        w = self.limits.accel_window_s
        while len(q) > 2 and t_s - q[1][0] >= w:
            q.popleft()
        t0, v0 = q[0]
        if t_s - t0 >= w:
            a = math.dist(v, v0) / (t_s - t0)
            self.peak_achieved_accel_m_s2 = max(self.peak_achieved_accel_m_s2, a)


def _path_clearance(path: ReferencePath, obstacles) -> tuple[list[float], float]:
    """The clearance of every sample of the path (a 2D obstacle in 3D: a vertical cylinder),
    and half the longest segment between samples [m]."""
    pos = np.asarray(path.position_m, dtype=float)
    clear = np.full(len(pos), np.inf)
    for ob in obstacles:
        c = np.asarray(ob.center_m, dtype=float)
        d = np.linalg.norm(pos[:, : len(c)] - c, axis=1) - ob.radius_m
        np.minimum(clear, d, out=clear)
    half = float(np.linalg.norm(np.diff(pos, axis=0), axis=1).max()) / 2.0 if len(pos) > 1 else 0.0
    return clear.tolist(), half


def _fmt(p: Sequence[float]) -> str:
    return "(" + ", ".join(f"{x:.2f}" for x in p) + ")"
