"""The fly-out check: fly a route with the guidance law and judge it on the flown result.

A route passes when the kinematic flight (`simulator.fly`, the same GuidanceParams) reaches the
destination, keeps more than the clearance margin from every surface, and arrives within the
tolerance of the destination's heading (and pitch in 3D). Obstacles far from the route are left
out of the flight (the barrier acts only inside an obstacle's zone): if the flight then comes
into a left-out obstacle's zone it is flown again with all of them, so the answer is the same.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from genex_companion.core.geometry import Obstacle
from genex_companion.core.guidance import GuidanceParams, Waypoint
from genex_companion.core.planner.obstacle_index import ObstacleIndex
from genex_companion.core.simulator import fly

# Obstacles farther than this plus their barrier zone from the route's polyline are left out
# of the fly-out [m] (checked afterwards, see the module docstring).
CORRIDOR_M = 2.0


@dataclass(frozen=True, slots=True)
class FlyOut:
    """Result of one fly-out.

    ok: passed. reached: the destination was reached. min_clearance_m [m]. hit_leg / hit_obstacle:
    where the clearance was first lost (0-based), or None. end_error_rad: max(|heading error|,
    |pitch error|) at arrival [rad] (nan unless reached). path_m: the sampled positions flown.
    """

    ok: bool
    reached: bool
    min_clearance_m: float
    hit_leg: int | None
    hit_obstacle: int | None
    end_error_rad: float
    path_m: np.ndarray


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
        rs = params.barrier_safety_radius_m if params.barrier_enabled else 0.0
        self.zone_m = np.array(
            [(rs if ob.safety_radius_m is None else ob.safety_radius_m) * params.barrier_enabled
             + step_m for ob in obstacles], dtype=float,
        )  # fmt: skip
        self.flights = 0

    def near_leg(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        """Obstacles within the corridor of the segment p0 -> p1."""
        if not self.index.n:
            return np.zeros(0, dtype=int)
        length = float(np.linalg.norm(p1 - p0))
        m = max(1, math.ceil(length / CORRIDOR_M))
        reach = 0.5 * length / m + CORRIDOR_M + float(self.zone_m.max())
        points = p0 + np.linspace(0.0, 1.0, m + 1)[:, None] * (p1 - p0)
        # ObstacleIndex.near for every point in one k-d tree call
        found = self.index.tree.query_ball_point(points, reach + self.index.r_max)
        return np.array(sorted(set().union(*found)), dtype=int)

    def fly(self, wps: Sequence[Waypoint]) -> FlyOut:
        """Fly at the check's step and, when that passes, again at the verification step (a
        route whose flight changes with the step is not accepted: the daemon's tick and the
        vehicle are neither)."""
        coarse = self._fly(wps, self.dt)
        if not coarse.ok or self.verify_dt is None:
            return coarse
        return self._fly(wps, self.verify_dt)

    def _fly(self, wps: Sequence[Waypoint], dt: float) -> FlyOut:
        """One flight, a leg at a time (the same flight: the guidance's only state is the
        waypoint index), each leg against the obstacles near it."""
        self.flights += 1
        pos, vel = self.start, self.velocity
        positions, legs, clears, whiches = [], [], [], []
        flight = None
        for k, wp in enumerate(wps):
            subset = self.near_leg(np.asarray(pos), np.asarray(wp.position_m))
            while True:
                near = [self.obstacles[i] for i in subset.tolist()]
                flight = fly(pos, vel, (wp,), near, self.params, dt)
                clear_k, which_k = self.index.clearance(flight.position_m)
                left_out = np.ones(self.index.n, dtype=bool)
                left_out[subset] = False
                if self.index.n and left_out.any() and subset.size < self.index.n:
                    entered = left_out[which_k] & (clear_k <= self.zone_m[which_k])
                    if entered.any():
                        subset = np.arange(self.index.n)
                        continue
                break
            positions.append(flight.position_m)
            legs.append(np.full(len(flight.position_m), k))
            clears.append(clear_k)
            whiches.append(which_k)
            bad = np.nonzero(clear_k <= self.margin)[0]
            if bad.size or not flight.complete:
                break
            pos = tuple(float(x) for x in flight.position_m[-1])
            vel = tuple(float(x) for x in flight.velocity_m_s[-1])
        path = np.concatenate(positions)
        leg_of = np.concatenate(legs)
        # each leg's clearance was taken against every obstacle (the index), so the path's is
        # theirs joined
        clear, which = np.concatenate(clears), np.concatenate(whiches)
        bad = np.nonzero(clear <= self.margin)[0]
        min_clear = float(clear.min()) if len(clear) else math.inf
        if bad.size:
            k = int(bad[0])
            return FlyOut(False, False, min_clear, int(leg_of[k]), int(which[k]), math.nan, path)
        if int(leg_of[-1]) < len(wps) - 1 or not flight.reached:
            return FlyOut(False, False, min_clear, int(leg_of[-1]), None, math.nan, path)
        err = max(abs(flight.final_heading_error_rad), abs(flight.final_pitch_error_rad))
        return FlyOut(err <= self.tolerance, True, min_clear, None, None, err, path)
