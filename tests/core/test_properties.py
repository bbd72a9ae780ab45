"""Property tests (hypothesis) on the guidance law: never NaN, saturation and the velocity
normal respected, on random states, waypoints, obstacles and parameters."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from genex_companion.core.geometry import Obstacle
from genex_companion.core.guidance import Guidance, GuidanceParams, Waypoint
from genex_companion.core.simulator import fly

coord = st.floats(-60.0, 60.0, allow_nan=False, allow_infinity=False)


@st.composite
def unit(draw, dim):
    h = draw(st.floats(-math.pi, math.pi))
    if dim == 2:
        return (math.cos(h), math.sin(h))
    g = draw(st.floats(-math.pi / 2, math.pi / 2))
    return (math.cos(g) * math.cos(h), math.cos(g) * math.sin(h), math.sin(g))


@st.composite
def scene(draw):
    dim = draw(st.sampled_from([2, 3]))
    pos = tuple(draw(coord) for _ in range(dim))
    speed = draw(st.floats(0.2, 30.0))
    vel = tuple(speed * x for x in draw(unit(dim)))
    wps = tuple(
        Waypoint(tuple(draw(coord) for _ in range(dim)), draw(unit(dim)))
        for _ in range(draw(st.integers(1, 3)))
    )
    obs = tuple(
        Obstacle(
            tuple(draw(coord) for _ in range(dim)),
            draw(st.floats(0.3, 12.0)),
            draw(st.one_of(st.none(), st.floats(0.0, 12.0))),
            draw(st.one_of(st.none(), st.floats(0.0, 10.0))),
        )
        for _ in range(draw(st.integers(0, 8)))
    )
    params = GuidanceParams(
        n=draw(st.floats(0.0, 4.0)),
        t_go_mode=draw(st.sampled_from(["range_over_speed", "path_corrected"])),
        accel_limit_m_s2=draw(st.floats(0.5, 100.0)),
        barrier_enabled=draw(st.booleans()),
        barrier_safety_radius_m=draw(st.floats(0.0, 10.0)),
        barrier_mu=draw(st.floats(0.0, 10.0)),
        literal_eq22=draw(st.booleans()),
        barrier_reference_speed_m_s=draw(st.sampled_from([None, 10.0])),
    )
    return pos, vel, wps, obs, params


@settings(max_examples=400, deadline=None)
@given(scene())
def test_command_is_finite_saturated_and_normal(sc):
    # GIVEN any state, route, obstacles and parameters
    pos, vel, wps, obs, params = sc
    cmd = Guidance(wps, obs, params).step(0.0, pos, vel)
    # THEN every output is finite, |a| <= the limit, and a is normal to the velocity
    vals = (*cmd.accel_m_s2, *cmd.genex_accel_m_s2, *cmd.barrier_accel_m_s2, cmd.range_m)
    assert all(math.isfinite(x) for x in vals)
    mag = math.hypot(*cmd.accel_m_s2)
    assert mag <= params.accel_limit_m_s2 * (1 + 1e-12)
    speed = math.hypot(*vel)
    along = sum(a * v for a, v in zip(cmd.accel_m_s2, vel, strict=True)) / speed
    assert abs(along) <= 1e-9 * max(1.0, mag)
    assert len(cmd.accel_m_s2) == len(pos)
    assert 0 <= cmd.waypoint_index <= len(wps)
    assert cmd.complete == (cmd.waypoint_index == len(wps))


@settings(max_examples=25, deadline=None)
@given(scene())
def test_short_random_flights_stay_finite_and_saturated(sc):
    # GIVEN a random scene WHEN flown for up to 4 s THEN no NaN anywhere and |a| <= limit
    pos, vel, wps, obs, params = sc
    speed = math.hypot(*vel)
    if speed < params.min_speed_m_s:
        return
    f = fly(pos, vel, wps, obs, params, dt_s=0.01, t_max_s=4.0)
    for arr in (f.position_m, f.velocity_m_s, f.accel_m_s2, f.heading_rad, f.pitch_rad):
        assert np.isfinite(arr).all()
    assert f.peak_accel_m_s2 <= params.accel_limit_m_s2 * (1 + 1e-12)
    assert np.allclose(np.linalg.norm(f.velocity_m_s, axis=1), speed)
