"""The straight final approach added to routes that end in a curve (runtime/flightplan.py)."""

from __future__ import annotations

import math

import numpy as np

from genex_companion.mission import load_mission
from genex_companion.runtime.config import CompanionConfig
from genex_companion.runtime.flightplan import APPROACH_CONE_DEG, APPROACH_LENGTHS_M, prepare_flight

CFG = CompanionConfig()


def _plan(name: str):
    m = load_mission(f"config/missions/{name}.yaml")
    return m, prepare_flight(m, (m.start.position_m[0], m.start.position_m[1], 0.0), CFG)


def _turn_in_last_deg(plan, metres: float) -> float:
    ref = plan.reference
    a = np.asarray(ref.at(ref.s_destination_m - metres).tangent)
    b = np.asarray(ref.at(ref.s_destination_m).tangent)
    return math.degrees(math.acos(float(np.clip(a @ b, -1.0, 1.0))))


def test_a_planned_route_that_ends_in_a_curve_gets_a_straight_approach():
    # GIVEN paper-3d-eight, whose planned last leg leaves the gate of obstacles 1 and 8 62 deg
    # off the destination's direction (17 deg of turn in its last 3 m)
    # WHEN the flight is prepared
    m, plan = _plan("paper-3d-eight")
    # THEN the route ends with an approach point on the destination's line, one of the approach
    # lengths before it (the longest that fits the route the planner found) ...
    a, dest = plan.waypoints[-2], plan.waypoints[-1]
    u = np.asarray(m.destination.direction)
    off = np.asarray(dest.position_m) - np.asarray(a.position_m)
    length_m = float(np.linalg.norm(off))
    assert a.gate is None and np.allclose(a.direction, u)
    assert any(math.isclose(length_m, x) for x in APPROACH_LENGTHS_M)
    assert np.allclose(off / length_m, u)
    # ... entered within the cone from the gate before it
    chord = np.asarray(a.position_m) - np.asarray(plan.waypoints[-3].position_m)
    cos_in = float(chord @ u / np.linalg.norm(chord))
    assert cos_in >= math.cos(math.radians(APPROACH_CONE_DEG))
    # AND the path the vehicle is held to no longer turns in its last 4 m, still clear
    assert _turn_in_last_deg(plan, 4.0) < 0.1
    assert plan.predicted_min_clearance_m > CFG.control.clearance_margin_m


def test_a_route_that_ends_straight_is_left_alone():
    # GIVEN paper-3d-two, whose planner route already ends with its approach point
    m, plan = _plan("paper-3d-two")
    # THEN no second approach point: the last two waypoints share the destination's direction
    # and only one waypoint before the destination lies on its line
    u = np.asarray(m.destination.direction)
    assert np.allclose(plan.waypoints[-2].direction, u)
    on_line = [
        w for w in plan.waypoints[:-1]
        if np.allclose(np.cross(np.asarray(m.destination.position_m) - w.position_m, u), 0.0,
                       atol=1e-6)
    ]  # fmt: skip
    assert len(on_line) == 1


def test_no_approach_where_it_would_need_a_turn_outside_the_cone():
    # GIVEN paper-2d-two's fixed gate (1, 2): every approach point (10, 5, 2.5 m west of the
    # destination) would be entered 74-90 deg off the destination's direction, past the cone
    m, plan = _plan("paper-2d-two")
    # THEN the fixed route is flown as it is: the gate's GMP, then the destination
    assert len(plan.waypoints) == 2 and plan.waypoints[0].gate is not None
    assert plan.waypoints[-1].position_m == m.destination.position_m


def test_no_approach_where_none_is_clear():
    # GIVEN barrier-walls: the same gate, but its walls: the straight line from the gate to
    # every approach point (10, 5, 2.5 m) comes within the clearance margin of an obstacle
    m, plan = _plan("barrier-walls")
    # THEN the fixed route is flown as it is (the gate's GMP, then the destination), not
    # refused
    assert len(plan.waypoints) == 2 and plan.waypoints[0].gate is not None
    assert plan.waypoints[-1].position_m == m.destination.position_m
    assert _turn_in_last_deg(plan, 3.0) > 5.0
