"""Property tests of the gate planner on random maps (hypothesis): a route whose fly-out keeps
clearance, or the "no route" error; never a NaN; commands within the saturation limit."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from genex_companion.core.geometry import Obstacle, direction_from_angles
from genex_companion.core.guidance import GuidanceParams
from genex_companion.core.planner import ACCEPTED, NoRouteError, plan
from genex_companion.core.simulator import fly

PARAMS = GuidanceParams()
STEP_M = 0.2  # the planner's default fly-out step
VERIFY_STEP_M = 0.05  # and its default verification step
SETTINGS = settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)

angle = st.floats(0.0, 2.0 * math.pi, allow_nan=False)
pitch = st.floats(-0.6, 0.6, allow_nan=False)
speed = st.floats(4.0, 15.0, allow_nan=False)


@st.composite
def obstacles_between(draw, start, dest, max_size, radius):
    """Obstacles near the line start -> destination (so that most maps need gates), none over
    the start or the destination."""
    p0, p1 = np.asarray(start), np.asarray(dest)
    out = []
    for _ in range(draw(st.integers(1, max_size))):
        t = draw(st.floats(0.1, 0.9))
        offset = np.array([draw(st.floats(-12.0, 12.0)) for _ in range(p0.size)])
        r = draw(st.floats(*radius))
        c = p0 + t * (p1 - p0) + offset
        if min(np.linalg.norm(c - p0), np.linalg.norm(c - p1)) > r + 1.0:
            out.append(Obstacle(tuple(float(x) for x in c), r))
    return out


def check_outcome(start, start_dir, dest, dest_dir, obstacles, speed_m_s):
    """THEN: a route whose fly-out keeps clearance with bounded finite commands and lands the
    destination's direction within 0.5 deg, or a NoRouteError the enclosure check (or the
    boxed-in start's kinematic proof) proves."""
    try:
        report = plan(start, start_dir, dest, dest_dir, obstacles, PARAMS, speed_m_s=speed_m_s)
    except NoRouteError as err:
        message = str(err)
        event("no route: " + message.split(" ", 4)[3] if message.startswith("no") else message[:16])
        assert message.startswith(("no route", "the start", "the destination")), message
        assert "nan" not in message.lower()
        if err.report is not None:
            assert all(c.outcome != ACCEPTED for c in err.report.candidates)
            # completeness: "no route" on a map only when the enclosure check proves it walled
            # off, or the kinematic proof the start boxed in (planner/boxedin.py)
            assert err.report.wall or err.report.boxed_in, message
        return None
    route = report.waypoints
    event(f"route with {len(report.gates)} gates")
    assert route[-1].position_m == tuple(dest) and route[-1].gate is None
    for wp in route:
        assert np.isfinite(wp.position_m).all() and np.isfinite(wp.direction).all()
        assert math.isclose(math.hypot(*wp.direction), 1.0, rel_tol=1e-9)
    velocity = tuple(speed_m_s * d for d in start_dir)
    for step_m in (STEP_M, VERIFY_STEP_M):
        flight = fly(start, velocity, route, obstacles, PARAMS, step_m / speed_m_s)
        assert flight.reached
        assert flight.min_clearance_m > 0.0
        # and it lands the destination's heading and pitch within 0.5 deg
        end_error_deg = math.degrees(
            max(abs(flight.final_heading_error_rad), abs(flight.final_pitch_error_rad))
        )
        assert end_error_deg <= 0.5 + 1e-6, end_error_deg
        for arr in (flight.position_m, flight.velocity_m_s, flight.accel_m_s2):
            assert np.isfinite(arr).all()
        assert flight.peak_accel_m_s2 <= PARAMS.accel_limit_m_s2 * (1.0 + 1e-9)
    assert report.min_clearance_m > 0.0  # (inf without obstacles, never nan)
    return report


@SETTINGS
@given(
    obstacles=obstacles_between((0.0, 0.0), (45.0, 45.0), 10, (1.0, 7.0)),
    start_heading=angle,
    dest_heading=angle,
    speed_m_s=speed,
)
def test_random_2d_maps_give_a_clear_route_or_no_route(
    obstacles, start_heading, dest_heading, speed_m_s
):
    # GIVEN a random 2D map around the line from the origin to (45, 45), any headings and speed
    start, dest = (0.0, 0.0), (45.0, 45.0)
    sdir = direction_from_angles(2, start_heading)
    ddir = direction_from_angles(2, dest_heading)
    # WHEN planned / THEN (check_outcome)
    check_outcome(start, sdir, dest, ddir, obstacles, speed_m_s)


@settings(SETTINGS, max_examples=15)
@given(
    obstacles=obstacles_between((0.0, 0.0, 0.0), (40.0, 40.0, 30.0), 8, (2.0, 7.0)),
    start_heading=angle,
    start_pitch=pitch,
    dest_heading=angle,
    dest_pitch=pitch,
    speed_m_s=speed,
)
def test_random_3d_maps_give_a_clear_route_or_no_route(
    obstacles, start_heading, start_pitch, dest_heading, dest_pitch, speed_m_s
):
    # GIVEN a random 3D map around the line from the origin to (40, 40, 30)
    start, dest = (0.0, 0.0, 0.0), (40.0, 40.0, 30.0)
    sdir = direction_from_angles(3, start_heading, start_pitch)
    ddir = direction_from_angles(3, dest_heading, dest_pitch)
    # WHEN planned / THEN (check_outcome)
    check_outcome(start, sdir, dest, ddir, obstacles, speed_m_s)


@settings(SETTINGS, max_examples=10)
@given(
    ring_radius=st.floats(6.0, 14.0),
    phase=angle,
    extra=st.lists(
        st.tuples(st.floats(-5.0, 60.0), st.floats(-5.0, 60.0), st.floats(1.0, 3.0)), max_size=4
    ),
    start_heading=angle,
)
def test_destination_walled_off_raises_no_route(ring_radius, phase, extra, start_heading):
    # GIVEN a destination at (40, 40) inside a closed ring of obstacles whose gaps are all too
    # narrow (they overlap), plus a few random obstacles outside the ring
    obstacle_r = 2.5
    count = math.ceil(2.0 * math.pi * ring_radius / (2.0 * obstacle_r - 0.5))
    ring = [
        Obstacle((40.0 + ring_radius * math.cos(a), 40.0 + ring_radius * math.sin(a)), obstacle_r)
        for a in phase + np.linspace(0.0, 2.0 * math.pi, count, endpoint=False)
    ]
    outside = [
        Obstacle((x, y), r)
        for x, y, r in extra
        if math.hypot(x - 40.0, y - 40.0) > ring_radius + obstacle_r + r + 1.0
        and math.hypot(x, y) > r + 1.0
    ]
    # WHEN planned from the origin
    try:
        plan(
            (0.0, 0.0), direction_from_angles(2, start_heading), (40.0, 40.0), (1.0, 0.0),
            ring + outside, PARAMS, speed_m_s=10.0,
        )  # fmt: skip
    except NoRouteError as err:
        # THEN no route, and the message names obstacles of the ring
        ring_numbers = {str(k + 1) for k in range(len(ring))}
        named = {w.strip(",;()") for w in str(err).split()}
        assert "obstacle" in str(err) and named & ring_numbers
        return
    raise AssertionError("a route into a closed ring was accepted")
