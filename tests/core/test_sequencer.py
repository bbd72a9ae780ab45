"""Waypoint switching: the Algorithm 1 rule that cannot hang on an overshoot."""

from __future__ import annotations

import dataclasses
import math

from hypothesis import given, settings
from hypothesis import strategies as st

from genex_companion.core.guidance import Guidance, GuidanceParams, Waypoint
from genex_companion.core.sequencer import overshoot_radius_m, switch_reason
from genex_companion.core.simulator import fly

P = GuidanceParams()
ARGS = (P.capture_radius_m, P.t_switch_s, P.switch_radius_m)


def test_switch_reasons():
    # GIVEN range, closing speed, t_go and plane distance THEN the reason (or None)
    assert switch_reason(0.01, 10.0, 0.001, -0.01, *ARGS) == "capture"
    assert switch_reason(0.08, 10.0, 0.008, -0.08, *ARGS) == "t_go"
    assert switch_reason(1.0, -0.1, 0.1, -0.5, *ARGS) == "overshoot"
    assert switch_reason(1.0, 3.0, 0.1, 0.2, *ARGS) == "plane"
    assert switch_reason(1.0, 3.0, 0.1, -0.2, *ARGS) is None
    # far away, moving away, behind the plane: keep flying to it (not skipped)
    assert switch_reason(30.0, -10.0, 3.0, 10.0, *ARGS) is None


def test_overshoot_does_not_hang():
    # GIVEN a waypoint at the origin and a vehicle flying straight past it 1 m to the side
    # (the paper's `while tgo > 0.01` would never end: R/V grows again after the pass)
    wps = (Waypoint((0.0, 0.0), (1.0, 0.0)), Waypoint((60.0, 0.0), (1.0, 0.0)))
    g = Guidance(wps, (), P)
    indices = []
    # WHEN it is stepped along the straight line
    for k in range(200):
        x = -10.0 + 0.1 * k
        indices.append(g.step(0.01 * k, (x, 1.0), (10.0, 0.0)).waypoint_index)
    # THEN it switches to the next waypoint at the closest approach, and never goes back
    first = indices.index(1)
    assert -0.15 <= -10.0 + 0.1 * first <= 0.15
    assert all(i == 1 for i in indices[first:])


def test_waypoint_behind_at_leg_start_is_flown_to():
    # GIVEN a waypoint 20 m behind the vehicle WHEN stepped THEN it is not skipped
    g = Guidance((Waypoint((-20.0, 0.0), (-1.0, 0.0)),), (), P)
    cmd = g.step(0.0, (0.0, 0.0), (10.0, 0.0))
    assert cmd.waypoint_index == 0 and not cmd.complete and not cmd.switched


def test_several_waypoints_passed_in_one_step():
    # GIVEN two waypoints within the capture radius of the vehicle (a slow daemon tick)
    wps = (Waypoint((0.01, 0.0), (1.0, 0.0)), Waypoint((0.02, 0.0), (1.0, 0.0)),
           Waypoint((50.0, 0.0), (1.0, 0.0)))  # fmt: skip
    cmd = Guidance(wps, (), P).step(0.0, (0.0, 0.0), (10.0, 0.0))
    # THEN both are passed in one step
    assert cmd.waypoint_index == 2 and cmd.switched and not cmd.complete


coord = st.floats(-30.0, 30.0, allow_nan=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(wx=coord, wy=coord, fa=angle, va=angle, speed=st.floats(0.5, 20.0))
def test_guidance_uses_the_documented_rule(wx, wy, fa, va, speed):
    # GIVEN any state and waypoint WHEN Guidance decides whether to switch (inlined for speed)
    # THEN it decides exactly as sequencer.switch_reason
    f = (math.cos(fa), math.sin(fa))
    v = (speed * math.cos(va), speed * math.sin(va))
    wps = (Waypoint((wx, wy), f), Waypoint((1e4, 1e4), (1.0, 0.0)))
    cmd = Guidance(wps, (), P).step(0.0, (0.0, 0.0), v)
    rng = math.hypot(wx, wy)
    closing = (wx * v[0] + wy * v[1]) / rng if rng > 0 else 0.0
    past = -(wx * f[0] + wy * f[1])
    ov = overshoot_radius_m(P.switch_radius_m, speed, P.accel_limit_m_s2)
    expected = switch_reason(rng, closing, rng / speed, past, *ARGS, ov) is not None
    assert (cmd.waypoint_index == 1) == expected


def test_saturated_miss_wider_than_the_switch_radius_does_not_orbit():
    """GIVEN a waypoint 8.5 m off the start, to be passed heading east, and an accel limit
    (4 m/s² at 10 m/s: 25 m turn radius) too low to hit it: the vehicle misses by more than
    switch_radius_m, and looping back misses again
    WHEN flown THEN it gives the waypoint up at the closest approach and completes the route."""
    params = dataclasses.replace(P, accel_limit_m_s2=4.0)
    wps = [Waypoint((6.0, 6.0), (1.0, 0.0)), Waypoint((60.0, 20.0), (1.0, 0.0))]
    flight = fly((0.0, 0.0), (10.0, 0.0), wps, (), params, dt_s=0.001, t_max_s=60.0)
    assert flight.complete
    assert flight.reached_at_s[0] is not None and flight.reached_at_s[0] < 3.0
    # the switch was the overshoot rule: outside switch_radius_m, within the turn radius
    k = round(flight.reached_at_s[0] / 0.001)
    miss_m = math.dist(flight.position_m[k], wps[0].position_m)
    assert P.switch_radius_m < miss_m < 25.0
