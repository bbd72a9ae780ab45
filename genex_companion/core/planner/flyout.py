"""The fly-out check: fly a route with the guidance law and judge it on the flown result.

A route passes when the kinematic flight (`simulator.fly`, the same GuidanceParams) reaches the
destination, keeps more than the clearance margin from every surface, and arrives within the
tolerance of the destination's heading (and pitch in 3D). Obstacles far from the route are left
out of the flight (the barrier acts only inside an obstacle's zone): if the flight then comes
into a left-out obstacle's zone it is flown again with all of them, so the answer is the same.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from genex_companion.core.geometry import Obstacle
from genex_companion.core.guidance import GuidanceParams, Waypoint
from genex_companion.core.planner.obstacle_index import ObstacleIndex
from genex_companion.core.simulator import Flight, fly

# Obstacles farther than this plus their barrier zone from the route's polyline are left out
# of the fly-out [m] (checked afterwards, see the module docstring).
CORRIDOR_M = 2.0


@dataclass(frozen=True, slots=True)
class FlyOut:
    """Result of one fly-out.

    ok: passed. reached: the destination was reached. min_clearance_m [m]. hit_leg / hit_obstacle:
    where the clearance was first lost (0-based), or None. end_error_rad: max(|heading error|,
    |pitch error|) at arrival [rad] (nan unless reached). flight: the Flight flown.
    """

    ok: bool
    reached: bool
    min_clearance_m: float
    hit_leg: int | None
    hit_obstacle: int | None
    end_error_rad: float
    flight: Flight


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

    def near_route(self, wps: Sequence[Waypoint]) -> np.ndarray:
        """Obstacles within the corridor of the polyline start -> waypoints."""
        if not self.index.n:
            return np.zeros(0, dtype=int)
        pts = [np.asarray(self.start), *(np.asarray(w.position_m) for w in wps)]
        found: set[int] = set()
        for a, b in itertools.pairwise(pts):
            length = float(np.linalg.norm(b - a))
            m = max(1, math.ceil(length / CORRIDOR_M))
            for s in np.linspace(0.0, 1.0, m + 1):
                p = a + s * (b - a)
                reach = 0.5 * length / m + CORRIDOR_M + float(self.zone_m.max())
                found.update(self.index.near(p, reach).tolist())
        return np.array(sorted(found), dtype=int)

    def fly(self, wps: Sequence[Waypoint]) -> FlyOut:
        """Fly at the check's step and, when that passes, again at the verification step (a
        route whose flight changes with the step is not accepted: the daemon's tick and the
        vehicle are neither)."""
        coarse = self._fly(wps, self.dt)
        if not coarse.ok or self.verify_dt is None:
            return coarse
        return self._fly(wps, self.verify_dt)

    def _fly(self, wps: Sequence[Waypoint], dt: float) -> FlyOut:
        subset = self.near_route(wps)
        while True:
            self.flights += 1
            near = [self.obstacles[i] for i in subset.tolist()]
            flight = fly(self.start, self.velocity, tuple(wps), near, self.params, dt)
            clear, which = self.index.clearance(flight.position_m)
            left_out = np.ones(self.index.n, dtype=bool)
            left_out[subset] = False
            if self.index.n and left_out.any():
                entered = left_out[which] & (clear <= self.zone_m[which])
                if entered.any():
                    subset = np.arange(self.index.n)
                    continue
            break
        bad = np.nonzero(clear <= self.margin)[0]
        min_clear = float(clear.min()) if len(clear) else math.inf
        if bad.size:
            k = int(bad[0])
            return FlyOut(False, False, min_clear, int(flight.waypoint_index[k]), int(which[k]),
                          math.nan, flight)  # fmt: skip
        if not flight.reached:
            leg = int(flight.waypoint_index[-1])
            return FlyOut(False, False, min_clear, min(leg, len(wps) - 1), None, math.nan, flight)
        err = max(abs(flight.final_heading_error_rad), abs(flight.final_pitch_error_rad))
        return FlyOut(err <= self.tolerance, True, min_clear, None, None, err, flight)
