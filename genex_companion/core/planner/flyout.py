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

from genex_companion.core.geometry import Obstacle
from genex_companion.core.guidance import GuidanceParams, Waypoint
from genex_companion.core.kernel import path_clearance
from genex_companion.core.planner.obstacle_index import ObstacleIndex
from genex_companion.core.simulator import default_t_max_s, fly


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
        self.flights = 0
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

    def _fly(self, wps: Sequence[Waypoint], dt: float) -> FlyOut:
        """The route in one flight against every obstacle (the compiled fly-out keeps only the
        obstacles within reach in its barrier loop, exactly: core/kernel.fly_loop). A leg ends
        at the sample where the sequencer switched; the flight is judged up to the end of the
        first leg that loses the margin; each leg has fly's default time limit (summed)."""
        self.flights += 1
        t_max = 0.0
        prev = self.start
        for wp in wps:
            t_max += default_t_max_s(prev, (wp,), self.speed)
            prev = wp.position_m
        flight = fly(self.start, self.velocity, tuple(wps), self.obstacles, self.params, dt,
                     t_max_s=t_max)  # fmt: skip
        path = flight.position_m
        idx = flight.waypoint_index
        # the leg a sample ends: the waypoint flown to on the step that reached it
        leg_of = np.minimum(np.concatenate(([0], idx[:-1])), len(wps) - 1)
        points = np.zeros((len(path), 3))
        points[:, : path.shape[1]] = path
        clear, which = path_clearance(points, self._table, self.speed * dt)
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
        return FlyOut(err <= self.tolerance, True, min_clear, None, None, err, path)
