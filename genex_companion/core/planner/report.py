"""What the planner did, and why it found no route: PlanReport, Candidate, NoRouteError.

Obstacles are numbered from 1 in messages (their order in the mission), from 0 in the data.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from genex_companion.core.gates import Gate
from genex_companion.core.geometry import Obstacle
from genex_companion.core.guidance import Waypoint

# Outcomes of a candidate route, as recorded in PlanReport.candidates.
ACCEPTED = "accepted"
FLOWN_HIT = "fly-out comes within the clearance margin of an obstacle"
FLOWN_NOT_REACHED = "fly-out did not reach the destination"
FLOWN_WRONG_DIRECTION = "fly-out reaches the destination off the destination's direction"
FLOWN_TOO_TIGHT = "fly-out reaches the destination clear but turns tighter than min_turn_radius_m"


class NoRouteError(ValueError):
    """No route gets the vehicle to the destination clear of the obstacles.

    `report` holds the PlanReport of the failed search (None for a start or destination inside
    an obstacle, where nothing was searched).
    """

    def __init__(self, message: str, report: PlanReport | None = None) -> None:
        super().__init__(message)
        self.report = report


@dataclass(frozen=True, slots=True)
class Candidate:
    """One route the planner flew.

    obstacle_pairs: the gates as (i, j) obstacle indices (0-based), in flying order; (k, k) is a
    turn point beside obstacle k, (-1, -1) a turn or approach point in the open.
    length_m: path length through the waypoints [m]. outcome: one of the outcome strings.
    hit_obstacle: 0-based obstacle the fly-out came too close to (None when accepted).
    hit_leg: 0-based leg (0 = start to first waypoint) where that happened, or None.
    min_clearance_m: smallest clearance of the fly-out [m].
    final_direction_error_deg: angle between the fly-out's final velocity and the destination's
    direction [deg] (None unless the fly-out reached the destination).
    """

    obstacle_pairs: tuple[tuple[int, int], ...]
    length_m: float
    outcome: str
    hit_obstacle: int | None = None
    hit_leg: int | None = None
    min_clearance_m: float | None = None
    final_direction_error_deg: float | None = None


@dataclass(frozen=True, slots=True)
class PlanReport:
    """What the planner did.

    waypoints: the accepted route (GMPs and turn points, then the destination); empty on failure.
    gates: the Gate of each GMP waypoint. roadmap_nodes: nodes of the free-space roadmap that
    the search visited. candidates: every route flown, in order. flyouts: legs flown.
    min_gap_m: the passability threshold used [m]. min_clearance_m: clearance of the accepted
    fly-out [m] (nan when it failed). final_direction_error_deg: its arrival error [deg].
    wall: when the enclosure check proves the start and the destination separated (no passage
    wider than min_gap_m), the obstacles that separate them (0-based); else empty.
    flyout_speed_m_s: the speed the accepted route was flown at [m/s]: the requested one, or a
    lower one of the speed ladder (docs/planner.md) when the route's end-game is exact only
    slower; nan on failure.
    boxed_in: when the kinematic proof (planner/boxedin.py) shows that every turn from the
    start within the acceleration limit at boxed_in_speed_m_s (the slowest speed tried) loses
    the margin, the obstacles it meets (0-based); else empty. boxed_in_at: "start", or
    "destination" when the proof flown backwards shows that every arrival does.
    """

    waypoints: tuple[Waypoint, ...]
    gates: tuple[Gate, ...]
    roadmap_nodes: int
    candidates: tuple[Candidate, ...]
    flyouts: int
    min_gap_m: float
    min_clearance_m: float
    final_direction_error_deg: float = float("nan")
    wall: tuple[int, ...] = ()
    flyout_speed_m_s: float = float("nan")
    boxed_in: tuple[int, ...] = ()
    boxed_in_speed_m_s: float = float("nan")
    boxed_in_at: str = ""


def fmt_point(point: Sequence[float]) -> str:
    return "(" + ", ".join(f"{float(x):.2f}" for x in point) + ")"


def describe(ob: Obstacle) -> str:
    return f"(centre {fmt_point(ob.center_m)}, radius {ob.radius_m:g} m)"


def inside_message(name: str, point: Sequence[float], k: int, ob: Obstacle, margin_m: float) -> str:
    return (
        f"the {name} {fmt_point(point)} is inside obstacle {k + 1} {describe(ob)} "
        f"(or within the {margin_m:g} m margin)"
    )


def no_route_message(report: PlanReport, obstacles: Sequence[Obstacle]) -> str:
    """One line: why there is no route, naming the wall or the obstacles that stopped it."""
    tried = f"{len(report.candidates)} routes flown"
    narrow = f"{report.min_gap_m:g} m (the vehicle width + margin)"
    if report.wall:
        shown = ", ".join(str(k + 1) for k in report.wall[:12])
        more = f" and {len(report.wall) - 12} more" if len(report.wall) > 12 else ""
        return (
            f"no route to the destination: obstacles {shown}{more} wall it off from the start, "
            f"with no passage wider than {narrow} ({tried})"
        )
    if report.boxed_in:
        shown = ", ".join(str(k + 1) for k in report.boxed_in[:12])
        more = f" and {len(report.boxed_in) - 12} more" if len(report.boxed_in) > 12 else ""
        if report.boxed_in_at == "destination":
            return (
                f"no route to the destination: it is boxed in: every arrival along its "
                f"direction within the acceleration limit at {report.boxed_in_speed_m_s:.2f} "
                f"m/s comes out of obstacle(s) {shown}{more} (within the clearance margin) in "
                f"its last tightest turn radius ({tried})"
            )
        return (
            f"no route to the destination: the start is boxed in: every turn within the "
            f"acceleration limit at {report.boxed_in_speed_m_s:.2f} m/s meets obstacle(s) "
            f"{shown}{more} (within the clearance margin) before it has come one tightest "
            f"turn radius ahead ({tried})"
        )
    hits: dict[int, int] = {}
    for c in report.candidates:
        if c.hit_obstacle is not None:
            hits[c.hit_obstacle] = hits.get(c.hit_obstacle, 0) + 1
    wrong = [
        c.final_direction_error_deg
        for c in report.candidates
        if c.outcome == FLOWN_WRONG_DIRECTION and c.final_direction_error_deg is not None
    ]
    if hits:
        blockers = sorted(hits, key=lambda k: (-hits[k], k))
        shown = ", ".join(f"{k + 1} {describe(obstacles[k])}" for k in blockers[:5])
        more = f" and {len(blockers) - 5} more" if len(blockers) > 5 else ""
        why = (
            f"the passages between the obstacles are open (wider than {narrow}) but too tight "
            f"for the guidance to fly clear: the fly-outs came too close to obstacle(s) "
            f"{shown}{more}"
        )
    elif wrong:
        why = f"the fly-out arrives {min(wrong):.2f} deg off the destination's direction"
    elif any(c.outcome == FLOWN_TOO_TIGHT for c in report.candidates):
        why = "every fly-out that reaches the destination clear turns tighter than asked"
    else:
        why = "the fly-out does not reach the destination"
    return f"no route to the destination: {why} ({tried})"
