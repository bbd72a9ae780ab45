"""Route planner: the waypoints GENEX flies from a start state to a destination (docs/planner.md).

A roadmap of the free space (points beside the obstacles, the GMPs of narrow gaps, lead-out and
approach points) is searched shortest first; the path is shortcut, gets the GMP of every gap it
passes through (the paper's gates), and is flown with the guidance law (the fly-out). A route is
accepted only on the flown result: clearance above the margin, the destination reached, and the
destination's heading (and pitch) within `final_direction_tolerance_deg`. GENEX lands a heading
far off the line of sight badly, so the last leg enters the destination within ENTRY_CONE_DEG of
its direction, through a straight approach when needed. "No route" comes only when the enclosure
check proves the destination walled off, or when no open passage is flyable (the message says
which). Modules: obstacle_index (k-d tree queries), gategraph (gates), roadmap (nodes and A*),
shaping (path to waypoints), flyout (the check), enclosure (the proof), search, report.
Pure: numpy, scipy and the standard library.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import genex_companion.core.planner.inputs as inputs
from genex_companion.core.gates import Gate
from genex_companion.core.geometry import Obstacle
from genex_companion.core.guidance import GuidanceParams, Waypoint
from genex_companion.core.planner.boxedin import destination_boxed_in, start_boxed_in
from genex_companion.core.planner.enclosure import enclosure
from genex_companion.core.planner.flyout import FlyOutCheck
from genex_companion.core.planner.gategraph import candidate_gates as _candidate_gates
from genex_companion.core.planner.obstacle_index import ObstacleIndex
from genex_companion.core.planner.report import (
    ACCEPTED,
    FLOWN_HIT,
    FLOWN_NOT_REACHED,
    FLOWN_TOO_TIGHT,
    FLOWN_WRONG_DIRECTION,
    Candidate,
    NoRouteError,
    PlanReport,
    inside_message,
    no_route_message,
)
from genex_companion.core.planner.roadmap import CANDIDATES
from genex_companion.core.planner.search import MAX_ROUNDS, SearchSettings, search

__all__ = [
    "ACCEPTED",
    "DEFAULT_MIN_GAP_M",
    "ENTRY_CONE_DEG",
    "FINAL_DIRECTION_TOLERANCE_DEG",
    "FLOWN_HIT",
    "FLOWN_NOT_REACHED",
    "FLOWN_TOO_TIGHT",
    "FLOWN_WRONG_DIRECTION",
    "Candidate",
    "NoRouteError",
    "PlanReport",
    "candidate_gates",
    "plan",
    "plan_route",
]  # fmt: skip

# Default passability threshold (vehicle width + margin) when the caller has none [m].
DEFAULT_MIN_GAP_M = 1.0
# The accepted fly-out arrives within this of the destination's heading and pitch [deg].
FINAL_DIRECTION_TOLERANCE_DEG = 0.5
# The last leg enters the destination (or its approach point) within this of its direction,
# and the first leaves the start within START_CONE_DEG of the start direction [deg]
# (docs/planner.md: GENEX lands a final direction up to ~60 deg off the line of sight within
# 0.15 deg, 150 deg off only within ~6-8 deg).
ENTRY_CONE_DEG = 60.0
START_CONE_DEG = 45.0
# Without the straight approach, the destination is entered only this close to its direction
# [deg]: then the end-game has nothing left to turn when a terminal fade (the daemon's
# control.terminal_fade_s) takes the command away.
DIRECT_CONE_DEG = 15.0
# Straight final approach: at least this long [m], and several tightest turn radii.
MIN_APPROACH_M = 10.0
# The speed ladder (see `plan`) halves the fly-out speed down to this [m/s].
MIN_LADDER_SPEED_M_S = 1.0


def plan_route(
    start_position_m: Sequence[float],
    start_velocity_dir: Sequence[float],
    destination_m: Sequence[float],
    destination_dir: Sequence[float],
    obstacles: Sequence[Obstacle],
    params: GuidanceParams,
    *,
    speed_m_s: float,
    **options: float,
) -> tuple[Waypoint, ...]:
    """The waypoints to fly (GMPs, turn and approach points, then the destination).

    Positions [m] and unit directions have 2 or 3 components (the obstacles' dimension).
    `options` are those of `plan`. Raises NoRouteError when there is no route, ValueError for
    malformed input.
    """
    return plan(start_position_m, start_velocity_dir, destination_m, destination_dir, obstacles,
                params, speed_m_s=speed_m_s, **options).waypoints  # fmt: skip


def plan(
    start_position_m: Sequence[float],
    start_velocity_dir: Sequence[float],
    destination_m: Sequence[float],
    destination_dir: Sequence[float],
    obstacles: Sequence[Obstacle],
    params: GuidanceParams,
    *,
    speed_m_s: float,
    min_gap_m: float = DEFAULT_MIN_GAP_M,
    clearance_margin_m: float = 0.2,
    flyout_step_m: float = 0.2,
    verify_step_m: float | None = 0.05,
    neighbours: int | None = None,
    final_direction_tolerance_deg: float = FINAL_DIRECTION_TOLERANCE_DEG,
    slower_ok: bool = False,
    min_turn_radius_m: float = 0.0,
) -> PlanReport:
    """Plan a route and report how (see the module docstring and docs/planner.md).

    speed_m_s: the vehicle's constant speed for the fly-out [m/s].
    min_gap_m: a passage must be wider than this: the vehicle width plus margin [m].
    clearance_margin_m: the accepted fly-out keeps more than this from every surface [m].
    flyout_step_m: distance flown per fly-out step [m] (with T = R/V the path does not depend
    on the speed, so a distance keeps the accuracy). verify_step_m: a route that passes is
    flown again at this step and must pass there too, else the search goes on [m] (None:
    no second flight; faster, and a route whose flight changes with the step may pass).
    neighbours: nearest roadmap nodes looked at when the search expands a node (default 32 in
    2D, 96 in 3D; the sector rule keeps at most one edge per direction sector among them).
    final_direction_tolerance_deg: the accepted fly-out's heading and pitch errors at arrival
    are within this [deg].
    slower_ok: a route may be accepted on a fly-out at half, a quarter ... of speed_m_s (down
    to MIN_LADDER_SPEED_M_S) when no route passes at speed_m_s (the speed ladder, see below);
    report.flyout_speed_m_s says which, and the caller must not fly it faster.
    min_turn_radius_m: the accepted fly-out's peak command stays within V² / this at its speed
    V [m] (0: no limit). Unsaturated, the command scales with V², so the route can be flown at
    any V' with V'² <= budget x this within a command budget [m/s²]: the daemon's speed fit
    passes min speed² / budget, and a route with a hairpin that only a crawl would fit is not
    accepted while the search has others.
    Raises NoRouteError (with .report) when there is no route.
    """
    start = inputs.vector("start_position_m", start_position_m)
    dim = start.size
    dest = inputs.vector("destination_m", destination_m, dim)
    start_dir = inputs.direction("start_velocity_dir", start_velocity_dir, dim)
    dest_dir = inputs.direction("destination_dir", destination_dir, dim)
    centres, radii = inputs.obstacle_arrays(obstacles, dim)
    inputs.positive("speed_m_s", speed_m_s)
    inputs.finite("min_gap_m", min_gap_m)
    inputs.finite("clearance_margin_m", clearance_margin_m)
    inputs.positive("flyout_step_m", flyout_step_m)
    inputs.positive("verify_step_m", verify_step_m, allow_none=True)
    inputs.positive("final_direction_tolerance_deg", final_direction_tolerance_deg)
    inputs.finite("min_turn_radius_m", min_turn_radius_m)
    index = ObstacleIndex(centres, radii)
    min_gap = max(float(min_gap_m), 0.0)
    margin = float(clearance_margin_m)
    for name, point in (("start", start), ("destination", dest)):
        clear, k = index.clearance(point[None])
        if clear[0] <= margin:
            raise NoRouteError(inside_message(name, point, int(k[0]), obstacles[int(k[0])], margin))

    zone = params.barrier_safety_radius_m if params.barrier_enabled else 0.0
    zones = [zone if ob.safety_radius_m is None else ob.safety_radius_m for ob in obstacles]
    zone_max = max(zones, default=zone) * params.barrier_enabled
    standoff = max(min_gap, zone_max + 0.5, 2.0 * margin)
    turn_radius = speed_m_s**2 / params.accel_limit_m_s2
    approach = max(MIN_APPROACH_M, 3.0 * turn_radius, 2.0 * standoff)
    settings = SearchSettings(
        min_gap_m=min_gap, margin_m=margin, standoff_m=standoff, approach_m=approach,
        start_cone_deg=START_CONE_DEG, entry_cone_deg=ENTRY_CONE_DEG,
        direct_cone_deg=DIRECT_CONE_DEG,
        neighbours=int(neighbours) if neighbours else CANDIDATES * (1 if dim == 2 else 3),
        max_gap_m=max(4.0 * standoff, 2.0 * min_gap), arcs=bool(slower_ok),
    )  # fmt: skip
    tolerance = math.radians(final_direction_tolerance_deg)
    # The speed ladder: GENEX's time-to-go floor (GuidanceParams.t_go_floor_s, seconds) is a
    # distance floor of V x that, so a tight end-game (an obstacle just behind the destination)
    # is flown exactly only slower. A route that arrives off the destination's direction is
    # flown again at half, a quarter ... of the speed; the daemon's speed fit flies such a route
    # slower anyway (its tight turn needs it), and its pre-flight check flies it at that speed.
    speeds = [float(speed_m_s)]
    while slower_ok and speeds[-1] / 2.0 >= MIN_LADDER_SPEED_M_S:
        speeds.append(speeds[-1] / 2.0)
    checks = [
        FlyOutCheck(start, start_dir, obstacles, index, params, speed_m_s=speed,
                    step_m=float(flyout_step_m), margin_m=margin,
                    verify_step_m=None if verify_step_m is None else float(verify_step_m),
                    tolerance_rad=tolerance,
                    max_accel_m_s2=(speed**2 / min_turn_radius_m if min_turn_radius_m > 0.0
                                    else math.inf))
        for speed in speeds
    ]  # fmt: skip
    result = search(start, start_dir, dest, dest_dir, obstacles, index, params, checks, settings)
    flights = sum(c.flights for c in checks)
    candidates = result.candidates
    expanded = result.roadmap_nodes
    speed = result.speed_m_s
    wall: tuple[int, ...] = ()
    boxed: tuple[int, ...] = ()
    boxed_at = ""
    if result.waypoints is None:
        wall = enclosure(index, start, dest, min_gap) or ()
        if not wall:
            # the slowest speed flown turns tightest: the proof must hold at every speed tried
            slowest = speeds[-1]
            radius = slowest**2 / params.accel_limit_m_s2
            boxed = start_boxed_in(index, start, start_dir, dest, radius, margin) or ()
            boxed_at = "start" if boxed else ""
            if not boxed:
                # (the coarse fly-out's step: every accepted route passes it)
                boxed = destination_boxed_in(index, start, dest, dest_dir, radius, margin,
                                             tolerance, float(flyout_step_m)) or ()  # fmt: skip
                boxed_at = "destination" if boxed else ""
    accepted = result.waypoints is not None
    report = PlanReport(
        waypoints=result.waypoints or (),
        gates=tuple(w.gate for w in result.waypoints or () if w.gate is not None),
        roadmap_nodes=expanded,
        candidates=tuple(candidates),
        flyouts=flights,
        min_gap_m=min_gap,
        min_clearance_m=result.flyout.min_clearance_m if accepted else math.nan,
        final_direction_error_deg=(
            math.degrees(result.flyout.end_error_rad) if accepted else math.nan
        ),
        wall=wall,
        flyout_speed_m_s=speed if accepted else math.nan,
        boxed_in=boxed,
        boxed_in_speed_m_s=speeds[-1] if boxed else math.nan,
        boxed_in_at=boxed_at,
    )  # fmt: skip
    if not accepted:
        message = no_route_message(report, obstacles)
        if result.exhausted and not (wall or boxed):
            message += (
                f"; the search stopped after {MAX_ROUNDS} rounds (a limit it should never reach)"
            )
        raise NoRouteError(message, report)
    return report


def candidate_gates(
    obstacles: Sequence[Obstacle],
    min_gap_m: float = DEFAULT_MIN_GAP_M,
    neighbours: int | None = None,
) -> tuple[Gate, ...]:
    """Every gate between an obstacle and one of its nearest (default 10 in 2D, 16 in 3D):
    gap wider than min_gap_m and no third obstacle in it (planner/gategraph.py). For `check`,
    plots and tests."""
    if not obstacles:
        return ()
    dim = len(obstacles[0].center_m)
    centres, radii = inputs.obstacle_arrays(obstacles, dim)
    k = int(neighbours) if neighbours else (10 if dim == 2 else 16)
    return tuple(_candidate_gates(obstacles, ObstacleIndex(centres, radii), float(min_gap_m), k))
