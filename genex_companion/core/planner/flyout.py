"""The fly-out check: fly a route with the guidance law and judge it on the flown result.

A route passes when the kinematic flight (`simulator.fly`, the same GuidanceParams) reaches the
destination, keeps more than the clearance margin from every surface, and arrives within the
tolerance of the destination's heading (and pitch in 3D). The route is flown in one compiled
call against every obstacle, and its clearance taken against every obstacle (both compiled,
core/kernel.py).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from genex_companion.core import kernel
from genex_companion.core.geometry import Obstacle, heading_pitch_rad, wrap_angle_rad
from genex_companion.core.guidance import Guidance, GuidanceParams, Waypoint
from genex_companion.core.kernel import fly_loop, path_clearance
from genex_companion.core.planner.gridkernel import arrival_of
from genex_companion.core.planner.obstacle_index import ObstacleIndex
from genex_companion.core.simulator import DEFAULT_REACH_TOLERANCE_M, default_t_max_s


@dataclass(frozen=True, slots=True)
class FlyOut:
    """Result of one fly-out.

    ok: passed. reached: the destination was reached. min_clearance_m [m]. hit_leg / hit_obstacle:
    where the clearance was first lost (0-based), or None. end_error_rad: max(|heading error|,
    |pitch error|) at arrival [rad] (nan unless reached). path_m: the sampled positions flown.
    too_tight: reached clear, but the peak command exceeded the check's limit (hit_leg: the leg
    of the peak, hit_obstacle None).
    """

    ok: bool
    reached: bool
    min_clearance_m: float
    hit_leg: int | None
    hit_obstacle: int | None
    end_error_rad: float
    path_m: np.ndarray
    too_tight: bool = False


@dataclass(frozen=True, slots=True)
class _Flight:
    """What the check reads of a flight (points: positions with 3 components)."""

    points: np.ndarray
    position_m: np.ndarray
    waypoint_index: np.ndarray
    complete: bool
    reached: bool
    final_heading_error_rad: float
    final_pitch_error_rad: float
    accel_m_s2: np.ndarray
    peak_accel_m_s2: float


class FlyOutCheck:
    """Flies routes from one start state against one obstacle set."""

    def __init__(
        self,
        start: np.ndarray,
        start_dir: np.ndarray,
        obstacles: Sequence[Obstacle],
        index: ObstacleIndex,
        params: GuidanceParams,
        *,
        speed_m_s: float,
        step_m: float,
        verify_step_m: float | None,
        margin_m: float,
        tolerance_rad: float,
        max_accel_m_s2: float = math.inf,
    ) -> None:
        self.start = tuple(float(x) for x in start)
        self.velocity = tuple(float(speed_m_s * d) for d in start_dir)
        self.obstacles = obstacles
        self.index = index
        self.params = params
        self.speed = speed_m_s
        self.dt = step_m / speed_m_s
        self.verify_dt = None if verify_step_m is None else verify_step_m / speed_m_s
        self.margin = margin_m
        self.tolerance = tolerance_rad
        # the peak command a passing flight may have (a route the caller's speed fit can fly)
        self.max_accel = max_accel_m_s2
        self.flights = 0
        # the barrier table and parameters of core/kernel.fly_loop, built on the first flight
        self._bar = None
        self._prm = None
        # the index's obstacles as core/kernel.path_clearance reads them
        n, dim = index.n, index.dim
        self._table = np.zeros((n, 5))
        if n:
            self._table[:, :dim] = index.centres
            self._table[:, 3] = 1.0 if dim == 3 else 0.0
            self._table[:, 4] = index.radii

    def fly(self, wps: Sequence[Waypoint]) -> FlyOut:
        """Fly at the check's step and, when that passes, again at the verification step (a
        route whose flight changes with the step is not accepted: the daemon's tick and the
        vehicle are neither)."""
        coarse = self._fly(wps, self.dt)
        if not coarse.ok or self.verify_dt is None:
            return coarse
        return self._fly(wps, self.verify_dt)

    def _flight(self, wps: tuple[Waypoint, ...], dt: float, n_steps: int) -> _Flight:
        """simulator.fly's flight (the same compiled loop and tables: the same flight, bit for
        bit), with the barrier table built once per check instead of once per flight, and
        without its clearance summary (the caller takes the clearance itself)."""
        dim = len(self.start)
        if self._bar is None:
            # the parameter vector and the barrier table, as Guidance builds them, once
            _, self._bar, self._prm = Guidance(wps, self.obstacles, self.params).tables
        # the waypoint table of core/kernel (x, y, z, final direction x, y, z; the planner's
        # waypoints are finite with unit directions by construction)
        wp_table = np.zeros((len(wps), 6))
        for k, wp in enumerate(wps):
            wp_table[k, :dim] = wp.position_m
            wp_table[k, 3 : 3 + dim] = wp.direction
        prm = self._prm
        p = [*self.start, 0.0, 0.0][:3]
        u = [*(v / self.speed for v in self.velocity), 0.0, 0.0][:3]
        rows, idxs, _, complete = fly_loop(
            p[0], p[1], p[2], u[0], u[1], u[2], self.speed, dim, wp_table, self._bar, prm,
            float(dt), n_steps,
        )  # fmt: skip
        rows = np.asarray(rows)
        idxs = np.asarray(idxs)
        dest = [*wps[-1].position_m, 0.0, 0.0][:3]
        # core/kernel.flight_summary's last heading, pitch and miss (the same arithmetic)
        # without its per-row angles and command components
        heading, pitch, miss, peak = arrival_of(rows, idxs, len(wps), *dest)
        fh, fp = heading_pitch_rad(wps[-1].direction)
        return _Flight(
            points=rows[:, kernel.ROW_P : kernel.ROW_P + 3],
            # a copy: a view would keep all the rows' 16 columns alive with the path
            position_m=np.ascontiguousarray(rows[:, kernel.ROW_P : kernel.ROW_P + dim]),
            waypoint_index=idxs,
            complete=bool(complete),
            reached=bool(complete and miss <= DEFAULT_REACH_TOLERANCE_M),
            final_heading_error_rad=wrap_angle_rad(float(heading) - fh),
            final_pitch_error_rad=float(pitch) - fp if dim == 3 else 0.0,
            accel_m_s2=rows[:, kernel.ROW_A : kernel.ROW_A + 3],
            peak_accel_m_s2=float(peak),
        )

    def _fly(self, wps: Sequence[Waypoint], dt: float) -> FlyOut:
        """The route in one flight against every obstacle (the compiled fly-out keeps only the
        obstacles within reach in its barrier loop, exactly: core/kernel.fly_loop). A leg ends
        at the sample where the sequencer switched; the flight is judged up to the end of the
        first leg that loses the margin; the route has fly's default time limit."""
        self.flights += 1
        # fly's default time limit for the route, as the daemon's pre-flight check and the
        # tests fly it (a per-leg sum, 10 s more per leg, accepted a route with a loop that
        # flew away under the route's limit)
        t_max = default_t_max_s(self.start, wps, self.speed)
        flight = self._flight(tuple(wps), dt, math.ceil(t_max / dt))
        path = flight.position_m
        idx = flight.waypoint_index
        # the leg a sample ends: the waypoint flown to on the step that reached it
        leg_of = np.minimum(np.concatenate(([0], idx[:-1])), len(wps) - 1)
        clear, which = path_clearance(flight.points, self._table, self.speed * dt)
        bad = np.nonzero(clear <= self.margin)[0]
        if bad.size:
            k = int(bad[0])
            keep = leg_of <= leg_of[k]
            cut = clear[keep]
            min_clear = float(cut.min()) if len(cut) else math.inf
            return FlyOut(False, False, min_clear, int(leg_of[k]), int(which[k]), math.nan,
                          path[keep])  # fmt: skip
        min_clear = float(clear.min()) if len(clear) else math.inf
        if not flight.complete or not flight.reached:
            return FlyOut(False, False, min_clear, int(leg_of[-1]), None, math.nan, path)
        err = max(abs(flight.final_heading_error_rad), abs(flight.final_pitch_error_rad))
        if len(path) and flight.peak_accel_m_s2 > self.max_accel:
            a = np.einsum("ij,ij->i", flight.accel_m_s2, flight.accel_m_s2)
            k = int(np.argmax(a))
            if a[k] > self.max_accel**2:
                return FlyOut(False, True, min_clear, int(leg_of[k]), None, err, path, True)
        return FlyOut(err <= self.tolerance, True, min_clear, None, None, err, path)
