"""Gate planner on the paper's maps and on hand-made corner cases (rule: docs/planner.md)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from genex_companion.core.gates import gate_final_direction
from genex_companion.core.geometry import Obstacle, direction_from_angles
from genex_companion.core.guidance import GuidanceParams, Waypoint
from genex_companion.core.planner import (
    ACCEPTED,
    NoRouteError,
    candidate_gates,
    plan,
    plan_route,
)
from genex_companion.core.simulator import fly

PARAMS = GuidanceParams()
STEP_M = 0.2  # the planner's default fly-out step


def heading(deg: float, pitch_deg: float | None = None) -> tuple[float, ...]:
    if pitch_deg is None:
        return direction_from_angles(2, math.radians(deg))
    return direction_from_angles(3, math.radians(deg), math.radians(pitch_deg))


TWO_2D = [Obstacle((20.0, 27.0), 5.0), Obstacle((10.0, 25.0), 4.0)]
FIVE_2D = [  # Table 3, numbered 1-5
    Obstacle((20.0, 27.0), 5.0),
    Obstacle((10.0, 25.0), 4.0),
    Obstacle((15.0, 10.0), 11.0),
    Obstacle((-7.0, 20.0), 7.0),
    Obstacle((30.0, 25.0), 5.0),
]
TWO_3D = [Obstacle((20.0, 30.0, 20.0), 7.0), Obstacle((5.0, 15.0, 10.0), 5.0)]
EIGHT_3D = [  # Table 4
    Obstacle((float(x), float(y), float(z)), float(r))
    for x, y, z, r in zip(
        (38, 0, 20, 12, 23, 22, 33, 44),
        (38, 20, 10, 28, 24, 23, 33, 44),
        (33, 15, 0, 20, 10, 28, 17, 20),
        (7, 7, 10, 8, 6, 7, 7, 5),
        strict=True,
    )
]


def fly_route(start, start_dir, speed, waypoints, obstacles, dt_s=None):
    dt = STEP_M / speed if dt_s is None else dt_s
    return fly(start, tuple(speed * d for d in start_dir), waypoints, obstacles, PARAMS, dt)


def pairs(waypoints: tuple[Waypoint, ...]) -> list[tuple[int, int]]:
    return [(w.gate.i, w.gate.j) for w in waypoints if w.gate is not None]


def test_two_obstacles_route_is_clear_and_lands_the_heading():
    # GIVEN the paper's two-obstacle map (start (0,0) heading 90 deg at 10 m/s, destination
    # (25,45) heading 0, 61 deg off the line of sight)
    start, sdir, dest, ddir = (0.0, 0.0), heading(90), (25.0, 45.0), heading(0)
    # WHEN the route is planned
    route = plan_route(start, sdir, dest, ddir, TWO_2D, PARAMS, speed_m_s=10.0)
    # THEN it ends with a straight approach along the destination's direction (the point 10 m
    # before it), every gate on it carries gate_final_direction, and the flight is clear by
    # the margin and lands within 0.5 deg of the heading
    assert route[-1] == Waypoint(dest, ddir)
    assert_allclose(route[-2].position_m, (15.0, 45.0), atol=1e-9)
    assert_allclose(route[-2].direction, ddir, atol=1e-12)
    points = [start, *(w.position_m for w in route)]
    for k, w in enumerate(route[:-1]):
        if w.gate is not None:
            expected = gate_final_direction(w.gate, points[k], points[k + 2])
            assert_allclose(w.direction, expected, atol=1e-12)
    flight = fly_route(start, sdir, 10.0, route, TWO_2D)
    assert flight.reached and flight.min_clearance_m > 0.2
    assert abs(math.degrees(flight.final_heading_error_rad)) <= 0.5


def test_five_obstacles_route_is_clear_where_straight_collides():
    # GIVEN the paper's five-obstacle map (Table 3)
    start, sdir, dest, ddir = (0.0, 0.0), heading(90), (35.0, 35.0), heading(0)
    # WHEN flying straight to the destination (no gate)
    straight = fly_route(start, sdir, 10.0, (Waypoint(dest, ddir),), FIVE_2D)
    # THEN the vehicle goes inside an obstacle
    assert straight.min_clearance_m < 0.0
    # WHEN the route is planned
    route = plan_route(start, sdir, dest, ddir, FIVE_2D, PARAMS, speed_m_s=10.0)
    # THEN its fly-out is clear by the margin and lands the heading within 0.5 deg
    flight = fly_route(start, sdir, 10.0, route, FIVE_2D)
    assert flight.reached and flight.min_clearance_m > 0.2
    assert abs(math.degrees(flight.final_heading_error_rad)) <= 0.5


def test_3d_two_obstacles_route_is_clear_and_lands_heading_and_pitch():
    # GIVEN the paper's 3D two-obstacle map (speed 10, heading 20 pitch 20; destination
    # (15,45,25) heading 45 pitch 45)
    start, sdir = (0.0, 0.0, 0.0), heading(20, 20)
    dest, ddir = (15.0, 45.0, 25.0), heading(45, 45)
    # WHEN the route is planned
    route = plan_route(start, sdir, dest, ddir, TWO_3D, PARAMS, speed_m_s=10.0)
    # THEN the fly-out is clear by the margin and lands heading and pitch within 0.5 deg
    assert route[-1] == Waypoint(dest, ddir)
    flight = fly_route(start, sdir, 10.0, route, TWO_3D)
    assert flight.reached and flight.min_clearance_m > 0.2
    assert abs(math.degrees(flight.final_heading_error_rad)) <= 0.5
    assert abs(math.degrees(flight.final_pitch_error_rad)) <= 0.5


def test_3d_eight_obstacles_route_keeps_clearance_at_a_fine_step_too():
    # GIVEN the paper's 3D eight-obstacle map (Table 4, speed 5)
    start, sdir = (0.0, 0.0, 0.0), heading(20, 20)
    dest, ddir = (47.0, 47.0, 33.0), heading(45, 45)
    # WHEN the route is planned
    report = plan(start, sdir, dest, ddir, EIGHT_3D, PARAMS, speed_m_s=5.0)
    # THEN it passes at least one gate and flying it, at the planner's step and at a 5x finer
    # one, reaches the destination outside every obstacle
    assert len(report.gates) >= 1
    assert report.candidates[-1].outcome == ACCEPTED
    for dt in (None, 0.01):
        flight = fly_route(start, sdir, 5.0, report.waypoints, EIGHT_3D, dt_s=dt)
        assert flight.reached and flight.min_clearance_m > 0.0
        assert abs(math.degrees(flight.final_pitch_error_rad)) < 1.0


def test_no_obstacle_or_clear_line_means_no_gate():
    # GIVEN a map whose obstacles are far from the line to the destination
    far = [Obstacle((50.0, -40.0), 3.0), Obstacle((60.0, -40.0), 3.0)]
    for obstacles in ([], far):
        # WHEN planned
        route = plan_route(
            (0.0, 0.0), (1.0, 0.0), (40.0, 0.0), (1.0, 0.0), obstacles, PARAMS, speed_m_s=8.0
        )
        # THEN only the destination is flown
        assert route == (Waypoint((40.0, 0.0), (1.0, 0.0)),)


def test_gate_narrower_than_the_vehicle_is_never_used():
    # GIVEN the two-obstacle map whose gap (1.198 m) is narrower than a 1.5 m wide vehicle
    start, sdir, dest, ddir = (0.0, 0.0), heading(90), (25.0, 45.0), heading(0)
    # WHEN planned for that vehicle
    try:
        route = plan_route(start, sdir, dest, ddir, TWO_2D, PARAMS, speed_m_s=10.0, min_gap_m=1.5)
    except NoRouteError as err:
        # THEN either there is no route, and the message names the narrow gap ...
        assert "1-2" in str(err)
        return
    # ... or the route goes around, not through the gap, and is clear
    assert (0, 1) not in pairs(route)
    assert fly_route(start, sdir, 10.0, route, TWO_2D).min_clearance_m > 0.0


def test_walled_off_destination_raises_no_route_naming_the_wall():
    # GIVEN a destination inside a ring of overlapping obstacles
    ring = [
        Obstacle((30.0 + 8.0 * math.cos(a), 30.0 + 8.0 * math.sin(a)), 2.5)
        for a in np.linspace(0.0, 2.0 * math.pi, 12, endpoint=False)
    ]
    # WHEN planned
    with pytest.raises(NoRouteError) as info:
        plan_route((0.0, 0.0), (1.0, 0.0), (30.0, 30.0), (1.0, 0.0), ring, PARAMS, speed_m_s=10.0)
    # THEN the message says so and names the ring's obstacles (the enclosure check's wall)
    message = str(info.value)
    assert message.startswith("no route to the destination")
    assert "wall it off" in message and "no passage wider than 1 m" in message
    assert info.value.report is not None and set(info.value.report.wall) <= set(range(12))
    assert len(info.value.report.wall) >= 6


def test_start_or_destination_inside_an_obstacle_is_a_no_route_error():
    # GIVEN an obstacle over the start, then over the destination
    ob = [Obstacle((0.0, 0.0), 2.0)]
    # WHEN planned / THEN a NoRouteError names which end and which obstacle
    with pytest.raises(NoRouteError, match=r"start .* inside obstacle 1"):
        plan_route((0.5, 0.0), (1.0, 0.0), (30.0, 0.0), (1.0, 0.0), ob, PARAMS, speed_m_s=5.0)
    with pytest.raises(NoRouteError, match=r"destination .* inside obstacle 1"):
        plan_route((-30.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 0.0), ob, PARAMS, speed_m_s=5.0)


@pytest.mark.parametrize(
    ("start", "destination", "obstacles", "speed", "match"),
    [
        ((0.0, math.nan), (10.0, 0.0), [], 5.0, "start_position_m must be finite"),
        ((0.0, 0.0), (10.0, 0.0, 1.0), [], 5.0, "destination_m must have 2 components"),
        ((0.0, 0.0), (10.0, 0.0), [Obstacle((5.0, 5.0, 5.0), 1.0)], 5.0, "obstacle 1 has 3"),
        ((0.0, 0.0), (10.0, 0.0), [], 0.0, "speed_m_s must be a positive"),
    ],
)
def test_malformed_input_is_a_plain_value_error(start, destination, obstacles, speed, match):
    # GIVEN malformed input / WHEN planned / THEN a ValueError that is not a NoRouteError
    with pytest.raises(ValueError, match=match) as info:
        plan_route(start, (1.0, 0.0), destination, (1.0, 0.0), obstacles, PARAMS, speed_m_s=speed)
    assert not isinstance(info.value, NoRouteError)


def test_lone_obstacle_is_passed_by_points_beside_it():
    # GIVEN one large obstacle across the line, heading straight at it (no pair, so no gate),
    # where flying straight goes inside it
    ob = [Obstacle((20.0, 0.0), 6.0)]
    dest = Waypoint((40.0, 0.0), (1.0, 0.0))
    assert fly_route((0.0, 0.0), (1.0, 0.0), 8.0, (dest,), ob).min_clearance_m < 0.0
    # WHEN planned
    report = plan((0.0, 0.0), (1.0, 0.0), (40.0, 0.0), (1.0, 0.0), ob, PARAMS, speed_m_s=8.0)
    route = report.waypoints
    # THEN points beside the obstacle (no gate) are flown first, and the fly-out is clear
    assert route[-1] == dest and report.gates == ()
    assert max(abs(w.position_m[1]) for w in route) > ob[0].radius_m
    flight = fly_route((0.0, 0.0), (1.0, 0.0), 8.0, route, ob)
    assert flight.reached and flight.min_clearance_m > 0.0


def test_candidate_gates_drop_pairs_with_an_obstacle_in_between():
    # GIVEN three obstacles in a row with 4 m gaps
    row = [Obstacle((0.0, 0.0), 1.0), Obstacle((6.0, 0.0), 1.0), Obstacle((12.0, 0.0), 1.0)]
    # WHEN the candidate gates are computed
    gates = candidate_gates(row)
    # THEN the neighbours are gates and the outer pair (with the middle one in its gap) is not
    assert sorted((g.i, g.j) for g in gates) == [(0, 1), (1, 2)]
    # and a gap too narrow for the vehicle is no gate
    assert sorted((g.i, g.j) for g in candidate_gates(row, min_gap_m=4.5)) == []


def test_report_lists_what_was_tried():
    # GIVEN the five-obstacle map / WHEN planned with the report
    report = plan(
        (0.0, 0.0), heading(90), (35.0, 35.0), heading(0), FIVE_2D, PARAMS, speed_m_s=10.0
    )
    # THEN the last candidate flown is the accepted one, with its clearance and arrival error
    outcomes = [c.outcome for c in report.candidates]
    assert outcomes[-1] == ACCEPTED and ACCEPTED not in outcomes[:-1]
    assert report.flyouts >= 1 and report.roadmap_nodes >= 1
    assert report.min_clearance_m > 0.2  # the default clearance margin
    assert report.candidates[-1].min_clearance_m == report.min_clearance_m
    assert 0.0 <= report.final_direction_error_deg <= 0.5


@pytest.mark.parametrize("reversal_deg", [0.0, 60.0, 120.0, 150.0, 165.0, 180.0])
def test_any_destination_direction_is_landed_within_half_a_degree(reversal_deg):
    """GIVEN a clear straight leg north whose destination direction is reversal_deg from the
    line of sight (GENEX alone lands 150 deg about 6 deg off, 180 deg not at all)
    WHEN the route is planned
    THEN it is accepted, with turn / approach points when the direction is far off the line of
    sight, and the flight at a 1 ms step arrives within 0.5 deg of the destination's heading."""
    start, dest = (0.0, 0.0), (0.0, 40.0)
    dest_dir = heading(90.0 + reversal_deg)
    report = plan(start, heading(90.0), dest, dest_dir, [], PARAMS, speed_m_s=10.0)
    assert report.candidates[-1].outcome == ACCEPTED
    if reversal_deg > 60.0:
        assert len(report.waypoints) >= 2
    flight = fly_route(start, heading(90.0), 10.0, report.waypoints, [], dt_s=0.001)
    assert flight.reached
    assert abs(math.degrees(flight.final_heading_error_rad)) <= 0.5


# The campaign's 2D map 189: the destination (heading west) has a 6.2 m obstacle 3.3 m behind
# it, so no straight approach fits.
MAP_189 = dict(
    obstacles=[Obstacle((-13.843395, -0.574321), 2.05), Obstacle((-17.286037, -36.818675), 6.22),
               Obstacle((-24.02772, -22.329142), 3.97)],
    start=(0.0, 0.0), sdir=(-0.6231769203018718, -0.7820808947948252),
    dest=(-26.750017, -35.557964), ddir=(-0.9958840474406955, -0.09063643888160282),
)  # fmt: skip


def test_a_tight_end_game_is_flown_at_full_speed_through_waypoints_on_an_arc():
    # GIVEN map 189, where GENEX's time-to-go floor (0.05 s, half a metre at 10 m/s) keeps
    # every roadmap route's single curved last leg more than 0.5 deg off at 10 m/s
    m = MAP_189
    # WHEN planned at 10 m/s without slower flights allowed
    report = plan(m["start"], m["sdir"], m["dest"], m["ddir"], m["obstacles"], PARAMS,
                  speed_m_s=10.0, min_gap_m=0.8)  # fmt: skip
    # THEN a route is accepted at 10 m/s, ending in waypoints on an arc (more than the one
    # approach point before the destination)
    assert report.flyout_speed_m_s == 10.0
    assert len(report.waypoints) >= 4
    # and flown at 10 m/s at a 2 ms step it keeps the margin and lands within 0.5 deg
    flight = fly(m["start"], tuple(10.0 * x for x in m["sdir"]), report.waypoints,
                 m["obstacles"], PARAMS, 0.002)  # fmt: skip
    assert flight.reached and flight.min_clearance_m > 0.2
    assert abs(math.degrees(flight.final_heading_error_rad)) <= 0.5


def test_speed_ladder_flies_a_tight_end_game_slower_and_says_so():
    # GIVEN the campaign's 2D map 189: the destination (heading west) has a 6.2 m obstacle
    # 3.3 m behind it, so no straight approach fits and GENEX's time-to-go floor (0.05 s, half
    # a metre at 10 m/s) keeps every roadmap route's 10 m/s end-game more than 0.5 deg off
    obs = [Obstacle((-13.843395, -0.574321), 2.05), Obstacle((-17.286037, -36.818675), 6.22),
           Obstacle((-24.02772, -22.329142), 3.97)]  # fmt: skip
    start, sdir = (0.0, 0.0), (-0.6231769203018718, -0.7820808947948252)
    dest, ddir = (-26.750017, -35.557964), (-0.9958840474406955, -0.09063643888160282)
    # WHEN planned at 10 m/s with slower flights allowed (as the daemon's prepare_flight does)
    report = plan(start, sdir, dest, ddir, obs, PARAMS, speed_m_s=10.0, min_gap_m=0.8,
                  slower_ok=True)  # fmt: skip
    # THEN the route is accepted at a lower speed of the ladder, which the report names, and
    # flown at that speed it keeps the margin and lands the heading within 0.5 deg
    speed = report.flyout_speed_m_s
    assert 1.0 <= speed < 10.0
    flight = fly(start, tuple(speed * x for x in sdir), report.waypoints, obs, PARAMS, 0.02 / speed)
    assert flight.reached and flight.min_clearance_m > 0.2
    assert abs(math.degrees(flight.final_heading_error_rad)) <= 0.5
    # and without slower flights allowed, a route is only ever claimed at 10 m/s
    try:
        fast = plan(start, sdir, dest, ddir, obs, PARAMS, speed_m_s=10.0, min_gap_m=0.8)
    except NoRouteError:
        return
    assert fast.flyout_speed_m_s == 10.0
    flight = fly(start, tuple(10.0 * x for x in sdir), fast.waypoints, obs, PARAMS, 0.002)
    assert flight.min_clearance_m > 0.0
    assert abs(math.degrees(flight.final_heading_error_rad)) <= 0.5


# (the obstacle's centre y [m], speed [m/s]): 37.97 puts its surface 2.9 m behind the
# destination (the map hypothesis found first); 38.97, 2.3 m behind (the map the 2D property
# drew after the campaign test), landed only by the 1-1.25 m end-game arcs (before them:
# refused "too tight", 807 routes flown, the best 0.51 deg off)
BEHIND_THE_DESTINATION = [(37.96875, v) for v in (4.0, 7.0, 10.0, 15.0)] + [
    (38.96875, v) for v in (5.5, 7.0)
]


@pytest.mark.parametrize(("centre_y_m", "speed_m_s"), BEHIND_THE_DESTINATION)
def test_an_obstacle_just_behind_the_destination_is_no_reason_to_refuse(centre_y_m, speed_m_s):
    """GIVEN one 7 m obstacle 2.3-2.9 m behind the destination, the destination's heading
    12 deg off the way away from it
    WHEN planned at speed_m_s (accel limit 60 m/s²)
    THEN a route is accepted at that speed, and flown at 0.2 m and 5 cm steps it keeps the
    margin and lands within 0.5 deg (before the end-games: "too tight" at every speed)."""
    obstacles = [Obstacle((37.96875, centre_y_m), 7.0)]
    start, sdir = (0.0, 0.0), (1.0, 0.0)
    dest, ddir = (45.0, 45.0), (math.cos(1.0), math.sin(1.0))
    report = plan(start, sdir, dest, ddir, obstacles, PARAMS, speed_m_s=speed_m_s)
    assert report.flyout_speed_m_s == speed_m_s
    for step_m in (0.2, 0.05):
        flight = fly(start, (speed_m_s, 0.0), report.waypoints, obstacles, PARAMS,
                     step_m / speed_m_s)  # fmt: skip
        assert flight.reached and flight.min_clearance_m > 0.2
        assert abs(math.degrees(flight.final_heading_error_rad)) <= 0.5


@pytest.mark.parametrize("speed_m_s", [4.0, 8.0])
def test_a_start_facing_an_obstacle_turns_away_through_a_wider_start_cone(speed_m_s):
    """GIVEN a start 1.4 m from a 5 m obstacle and heading 19 deg off its centre (no segment
    leaves the start within the 45 deg start cone: the map hypothesis found)
    WHEN planned at speed_m_s (tightest turn 0.3 / 1.1 m)
    THEN a route is accepted at that speed, and flown at a 5 cm step it keeps the margin and
    lands the destination's heading within 0.5 deg (before: "no route", 0 routes flown)."""
    obstacles = [Obstacle((-0.671875, 6.328125), 5.0)]
    start, sdir = (0.0, 0.0), direction_from_angles(2, 2.0)
    dest, ddir = (45.0, 45.0), (1.0, 0.0)
    report = plan(start, sdir, dest, ddir, obstacles, PARAMS, speed_m_s=speed_m_s)
    assert report.flyout_speed_m_s == speed_m_s
    first = np.asarray(report.waypoints[0].position_m) - np.asarray(start)
    assert math.degrees(math.acos(float(first @ sdir) / np.linalg.norm(first))) > 45.0
    flight = fly(start, tuple(speed_m_s * x for x in sdir), report.waypoints, obstacles, PARAMS,
                 0.05 / speed_m_s)  # fmt: skip
    assert flight.reached and flight.min_clearance_m > 0.2
    assert abs(math.degrees(flight.final_heading_error_rad)) <= 0.5


def test_an_accepted_route_arrives_within_the_default_time_limit():
    """GIVEN a random property-like map where the start heads away from the destination (a
    route that begins with a turn-around), at 12.7 m/s
    WHEN planned
    THEN the accepted route, flown by `fly` with its default time limit (as the daemon's
    pre-flight check flies it) at 0.2 m and 5 cm steps, arrives clear within 0.5 deg (the
    planner once judged each leg with its own limit and accepted a route whose loop flew away
    within that longer limit)."""
    obstacles = [Obstacle(c, r) for c, r in (
        ((31.787451, 35.909035), 6.152), ((-0.533967, 20.375549), 6.984978),
        ((42.13993, 50.94977), 5.107186), ((31.217722, 32.80706), 4.067452),
        ((14.914045, 22.105312), 1.769685), ((30.667269, 19.028361), 5.732968),
    )]  # fmt: skip
    speed = 12.696588464324382
    sdir, ddir = direction_from_angles(2, 3.1824973587913425), direction_from_angles(2, 0.2813127)
    report = plan((0.0, 0.0), sdir, (45.0, 45.0), ddir, obstacles, PARAMS, speed_m_s=speed)
    for step_m in (0.2, 0.05):
        flight = fly((0.0, 0.0), tuple(speed * x for x in sdir), report.waypoints, obstacles,
                     PARAMS, step_m / speed)  # fmt: skip
        assert flight.reached and flight.min_clearance_m > 0.2
        assert abs(math.degrees(flight.final_heading_error_rad)) <= 0.5


def test_a_start_boxed_in_is_refused_with_the_kinematic_proof():
    """GIVEN a start heading straight at a 5 m obstacle whose surface is 1.4 m ahead, at
    14 m/s (tightest turn 3.3 m with the 60 m/s² limit), the destination far beyond
    WHEN planned (without slower_ok)
    THEN no route, with the proof: the report names the obstacle as boxing the start in at
    14 m/s, the message says so, and no route was accepted."""
    obstacles = [Obstacle((6.4, 0.0), 5.0)]
    with pytest.raises(NoRouteError) as info:
        plan((0.0, 0.0), (1.0, 0.0), (45.0, 45.0), (1.0, 0.0), obstacles, PARAMS,
             speed_m_s=14.0)  # fmt: skip
    report = info.value.report
    assert report.boxed_in == (0,) and report.boxed_in_speed_m_s == 14.0
    assert not report.wall
    assert "the start is boxed in" in str(info.value) and "obstacle(s) 1 " in str(info.value)
    assert all(c.outcome != ACCEPTED for c in report.candidates)


def test_a_minimum_turn_radius_keeps_hairpins_out_of_the_accepted_route():
    """GIVEN campaign map 2D 429 as the daemon plans it (unsaturated, 10 m/s): the destination
    faces back the way the vehicle comes, and the shortest route turns round its approach point
    in a hairpin (peak command 102-123 m/s² at 10 m/s: the daemon's 2 m/s² budget only at
    1.4 m/s; from the next handover point the route's hairpin fitted 0.34 m/s, refused)
    WHEN planned with min_turn_radius_m = 1.5 m
    THEN the accepted fly-out's peak command is within V² / 1.5 m, flown again at 5 cm and
    2 cm steps it stays there (within 10 %) and lands within 0.5 deg; without the option the
    same map is accepted with a peak above it (the limit is what changed the route)."""
    from genex_companion.commands.campaign import START_ALTITUDE_M, mission_text
    from genex_companion.core.scenarios import MapSpec, draw_scenario
    from genex_companion.mission import parse_mission_text

    m = parse_mission_text(mission_text(draw_scenario(MapSpec(dim=2), 429), START_ALTITUDE_M),
                           "<seed 429>")  # fmt: skip
    unsat = dataclasses.replace(m.guidance, accel_limit_m_s2=math.inf)
    v, radius = 10.0, 1.5
    args = (m.start.position_m, m.start.direction, m.destination.position_m,
            m.destination.direction, m.obstacles, unsat)  # fmt: skip
    velocity = tuple(v * d for d in m.start.direction)

    def peak(report, step_m):
        f = fly(m.start.position_m, velocity, report.waypoints, m.obstacles, unsat, step_m / v)
        return f, f.peak_accel_m_s2

    loose = plan(*args, speed_m_s=v, slower_ok=True)
    assert peak(loose, 0.05)[1] > v * v / radius
    report = plan(*args, speed_m_s=v, slower_ok=True, min_turn_radius_m=radius)
    assert report.flyout_speed_m_s == v
    for step_m in (0.05, 0.02):
        flight, top = peak(report, step_m)
        assert top <= 1.1 * v * v / radius
        assert flight.reached and flight.min_clearance_m > 0.2
        assert abs(math.degrees(flight.final_heading_error_rad)) <= 0.5
