"""Guidance.step: GENEX + barrier + sequencing, tie-breaks, saturation, bad input."""

from __future__ import annotations

import dataclasses
import math

import pytest
from numpy.testing import assert_allclose

from genex_companion.core.barrier import barrier_accel
from genex_companion.core.genex import gains, normal_command_2d, normal_part
from genex_companion.core.geometry import Obstacle
from genex_companion.core.guidance import Guidance, GuidanceParams, Waypoint

R_OVER_V = GuidanceParams(t_go_mode="range_over_speed", barrier_enabled=False)


def dot(a, b):
    return sum(x * y for x, y in zip(a, b, strict=True))


def test_step_is_the_2d_closed_form():
    # GIVEN a 2D state, a waypoint and no obstacles, T = R/V
    psi, speed = 0.4, 10.0
    wp = Waypoint((30.0, 40.0), (1.0, 0.0))
    g = Guidance((wp,), (), R_OVER_V)
    cmd = g.step(0.0, (0.0, 0.0), (speed * math.cos(psi), speed * math.sin(psi)))
    # THEN the command is u n̂ with u = K1 R sin(σ-ψ)/T² + K2 V sin(ψ_f-ψ)/T
    k1, k2 = gains(1)
    u = normal_command_2d(50.0, math.atan2(40, 30) - psi, speed, -psi, 5.0, k1, k2)
    assert_allclose(cmd.accel_m_s2, (-u * math.sin(psi), u * math.cos(psi)), atol=1e-12)
    assert cmd.t_go_s == pytest.approx(5.0)
    assert cmd.range_m == pytest.approx(50.0)
    assert not cmd.saturated and not cmd.tie_break


def test_on_course_command_is_zero():
    # GIVEN the vehicle flying straight at the waypoint with the final direction THEN no command
    g = Guidance((Waypoint((50.0, 0.0, 0.0), (1.0, 0.0, 0.0)),), (), GuidanceParams())
    cmd = g.step(0.0, (0.0, 0.0, 0.0), (10.0, 0.0, 0.0))
    assert cmd.accel_m_s2 == (0.0, 0.0, 0.0) and not cmd.tie_break


@pytest.mark.parametrize("dim", [2, 3])
def test_head_on_tie_break_turns_left(dim):
    # GIVEN LOS along v̂ and v̂_f = -v̂ (the note's degenerate case: zero normal command)
    pad = (0.0,) * (dim - 2)
    g = Guidance((Waypoint((50.0, 0.0, *pad), (-1.0, 0.0, *pad)),), (), GuidanceParams())
    cmd = g.step(0.0, (0.0, 0.0, *pad), (10.0, 0.0, *pad))
    # THEN the tie is broken explicitly: a left (+y) turn, normal to the velocity
    assert cmd.tie_break
    assert cmd.accel_m_s2[1] > 1.0
    assert dot(cmd.accel_m_s2, (1.0, 0.0, *pad)) == pytest.approx(0.0, abs=1e-12)


def test_saturation():
    # GIVEN a tight limit WHEN the law asks for more THEN |a| is clipped and flagged
    params = dataclasses.replace(R_OVER_V, accel_limit_m_s2=2.0)
    g = Guidance((Waypoint((5.0, 5.0), (0.0, -1.0)),), (), params)
    cmd = g.step(0.0, (0.0, 0.0), (10.0, 0.0))
    assert cmd.saturated
    assert math.hypot(*cmd.accel_m_s2) == pytest.approx(2.0)
    assert math.hypot(*cmd.genex_accel_m_s2) > 2.0


def test_t_go_floor_bounds_the_command():
    # GIVEN the vehicle 0.2 m off a waypoint at 10 m/s (R/V = 0.02 s < floor 0.05 s)
    g = Guidance((Waypoint((0.12, 0.16), (1.0, 0.0)),), (), R_OVER_V)
    cmd = g.step(0.0, (0.0, 0.0), (10.0, 0.0))
    # THEN T is the floor and the command finite
    assert cmd.t_go_s == pytest.approx(0.05)
    assert all(math.isfinite(x) for x in cmd.accel_m_s2)


def test_completion_gives_zero_command():
    g = Guidance((Waypoint((0.01, 0.0), (1.0, 0.0)),), (), GuidanceParams())
    cmd = g.step(0.0, (0.0, 0.0), (10.0, 0.0))
    assert cmd.complete and cmd.switched and cmd.accel_m_s2 == (0.0, 0.0)
    assert g.complete
    assert g.step(0.1, (1.0, 0.0), (10.0, 0.0)).complete


def test_low_speed_gives_zero_command():
    g = Guidance((Waypoint((10.0, 0.0), (1.0, 0.0)),), (), GuidanceParams())
    cmd = g.step(0.0, (0.0, 0.0), (0.01, 0.0))
    assert cmd.low_speed and cmd.accel_m_s2 == (0.0, 0.0) and not cmd.complete


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_input_is_refused(bad):
    # GIVEN NaN/inf in the state WHEN stepped THEN ValueError, never a NaN setpoint
    g = Guidance((Waypoint((10.0, 0.0), (1.0, 0.0)),), (), GuidanceParams())
    with pytest.raises(ValueError, match="non-finite"):
        g.step(0.0, (0.0, bad), (10.0, 0.0))
    with pytest.raises(ValueError, match="non-finite"):
        g.step(0.0, (0.0, 0.0), (bad, 0.0))


def test_wrong_dimension_is_refused():
    g = Guidance((Waypoint((10.0, 0.0), (1.0, 0.0)),), (), GuidanceParams())
    with pytest.raises(ValueError, match="2-component"):
        g.step(0.0, (0.0, 0.0, 0.0), (10.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="unit vector"):
        Guidance((Waypoint((10.0, 0.0), (2.0, 0.0)),), (), GuidanceParams())
    with pytest.raises(ValueError, match="components"):
        Guidance((Waypoint((10.0, 0.0), (1.0, 0.0)),), (Obstacle((1.0, 2.0, 3.0), 1.0),),
                 GuidanceParams())  # fmt: skip
    with pytest.raises(ValueError):
        Guidance((), (), GuidanceParams())


@pytest.mark.parametrize(
    ("field", "value"),
    [("n", -1.0), ("t_go_mode", "bogus"), ("t_go_floor_s", 0.0), ("accel_limit_m_s2", -1.0),
     ("barrier_d_min_m", 0.0), ("barrier_tie_sin", 2.0), ("n", math.nan)],
)  # fmt: skip
def test_params_are_validated(field, value):
    with pytest.raises(ValueError, match=field):
        GuidanceParams(**{field: value})


# --- barrier --------------------------------------------------------------------------------


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_corrected_barrier_pushes_away_on_either_side(side):
    # GIVEN an obstacle ahead-left (side=1) or ahead-right (side=-1), within its safety radius
    ob = (Obstacle((3.0, 2.0 * side), 1.0, safety_radius_m=3.0, mu=1.0),)
    a = barrier_accel((0.0, 0.0), (10.0, 0.0), ob, 2.0, 1.0, 1.0, 0.05)
    # THEN the push points from the obstacle to the vehicle
    away = (-3.0, -2.0 * side)
    assert dot(a, away) / (math.hypot(*a) * math.hypot(*away)) == pytest.approx(1.0)
    # while the literal eq. 22 pushes toward +x, +y whichever side it is on (reference note §5)
    lit = barrier_accel((0.0, 0.0), (10.0, 0.0), ob, 2.0, 1.0, 1.0, 0.05, literal_eq22=True)
    assert lit[0] > 0.0 and lit[1] > 0.0


def test_barrier_zero_outside_safety_radius_or_moving_away_and_grows_inside():
    ob = (Obstacle((0.0, 5.0), 1.0, safety_radius_m=2.0, mu=1.0),)
    v = (0.0, 10.0)  # straight at it
    assert barrier_accel((0.0, 1.9), v, ob, 2.0, 1.0, 1.0, 0.05) == (0.0, 0.0)
    assert barrier_accel((0.0, 3.0), (0.0, -10.0), ob, 2.0, 1.0, 1.0, 0.05) == (0.0, 0.0)
    pushes = [-barrier_accel((0.0, y), v, ob, 2.0, 1.0, 1.0, 0.05)[1] for y in (2.5, 3.0, 3.5)]
    assert 0.0 < pushes[0] < pushes[1] < pushes[2]
    # inside the obstacle the push stays finite (d_min): mu rho ln(R_s/d_min)
    inside = barrier_accel((0.0, 4.5), v, ob, 2.0, 1.0, 1.0, 0.05)
    assert -inside[1] == pytest.approx(2.0 * math.log(2.0 / 0.05))


def test_guidance_barrier_is_the_projected_barrier_term():
    # GIVEN obstacles with the vehicle inside two safety zones, off their dead-ahead cones
    obs = (Obstacle((3.0, 3.5), 1.5, 3.0, 1.5), Obstacle((3.5, -2.2), 1.0),
           Obstacle((50.0, 50.0), 1.0))  # fmt: skip
    params = GuidanceParams(barrier_safety_radius_m=2.0)
    g = Guidance((Waypoint((40.0, 0.0), (1.0, 0.0)),), obs, params)
    p, v = (2.0, 0.0), (8.0, 1.0)
    cmd = g.step(0.0, p, v)
    # THEN Guidance's inlined barrier equals the velocity-normal part of barrier_accel(...),
    # scaled by (V / 10 m/s)² (the same path bend at any speed)
    b = barrier_accel(p, v, obs, params.barrier_rho, 2.0, params.barrier_mu,
                      params.barrier_d_min_m)  # fmt: skip
    speed = math.hypot(*v)
    vu = (v[0] / speed, v[1] / speed)
    assert math.hypot(*b) > 0.1
    assert not cmd.tie_break
    expected = [x * (speed / 10.0) ** 2 for x in normal_part(b, vu)]
    assert_allclose(cmd.barrier_accel_m_s2, expected, atol=1e-12)
    total = [a + c for a, c in zip(cmd.genex_accel_m_s2, cmd.barrier_accel_m_s2, strict=True)]
    assert_allclose(cmd.accel_m_s2, total)


def test_barrier_dead_ahead_tie_break_turns():
    # GIVEN an obstacle exactly dead ahead, within its safety radius, and GENEX silent
    obs = (Obstacle((4.0, 0.0), 1.0, safety_radius_m=5.0, mu=2.0),)
    g = Guidance((Waypoint((40.0, 0.0), (1.0, 0.0)),), obs, GuidanceParams())
    cmd = g.step(0.0, (0.0, 0.0), (10.0, 0.0))
    # THEN the barrier still turns the vehicle (left, as nothing else picks a side)
    assert cmd.tie_break
    assert cmd.barrier_accel_m_s2[1] > 0.5
    assert cmd.barrier_accel_m_s2[0] == pytest.approx(0.0, abs=1e-12)


def test_reset():
    g = Guidance((Waypoint((0.01, 0.0), (1.0, 0.0)),), (), GuidanceParams())
    g.step(0.0, (0.0, 0.0), (10.0, 0.0))
    assert g.complete
    g.reset()
    assert g.waypoint_index == 0 and not g.complete
    with pytest.raises(ValueError):
        g.reset(5)


def test_path_corrected_t_go_is_the_genex_module_formula():
    # GIVEN a 3D state and waypoint WHEN the guidance computes the path-corrected T (inlined)
    from genex_companion.core.genex import time_to_go_s

    wp = Waypoint((30.0, 40.0, 10.0), (0.0, 0.6, 0.8))
    for n in (0.0, 1.0, 2.5):
        g = Guidance((wp,), (), GuidanceParams(n=n, t_go_mode="path_corrected"))
        v = (6.0, -2.0, 3.0)
        cmd = g.step(0.0, (0.0, 0.0, 0.0), v)
        # THEN it equals genex.time_to_go_s(..., "path_corrected", ...)
        rng = math.dist(wp.position_m, (0.0, 0.0, 0.0))
        speed = math.hypot(*v)
        expected = time_to_go_s(rng, speed, "path_corrected", n,
                                tuple(x / rng for x in wp.position_m),
                                tuple(x / speed for x in v), wp.direction)  # fmt: skip
        assert cmd.t_go_s == pytest.approx(expected, rel=1e-12)
