"""Kinematic models and RK4 against closed forms."""

from __future__ import annotations

import math

import pytest
from numpy.testing import assert_allclose

from genex_companion.core.kinematics import planar_rates, planar_step, rk4_step, spatial_step


def test_rk4_is_fourth_order_on_exponential():
    # GIVEN ẋ = x WHEN integrated to t = 1 with 100 steps THEN x = e to about 1e-10
    f = lambda t, x, u: (x[0],)  # noqa: E731
    x, t, dt = (1.0,), 0.0, 0.01
    for _ in range(100):
        x = rk4_step(f, t, x, (), dt)
        t += dt
    assert x[0] == pytest.approx(math.e, abs=1e-9)


def test_planar_constant_normal_accel_is_a_circle():
    # GIVEN speed V and a constant normal acceleration u THEN the path is a circle of radius V²/u
    speed, u, dt = 10.0, 20.0, 0.01
    pos, psi = (0.0, 0.0), 0.0
    accel = None
    for k in range(200):
        # the inertial command that has normal component u at the current heading
        accel = (-u * math.sin(psi), u * math.cos(psi))
        pos, psi = planar_step(pos, psi, speed, accel, dt, k * dt)
    t = 200 * dt
    rho, w = speed**2 / u, u / speed
    assert_allclose(pos, (rho * math.sin(w * t), rho * (1 - math.cos(w * t))), atol=1e-6)
    assert psi == pytest.approx(w * t, abs=1e-9)
    assert accel is not None


def test_planar_rates_are_eqs_24_to_26():
    assert planar_rates(0.0, (1.0, 2.0, math.pi / 2), (5.0, 10.0)) == pytest.approx((0.0, 5.0, 2.0))


def test_spatial_matches_planar_for_horizontal_flight():
    # GIVEN the 3D model flying level with a horizontal normal command
    speed, u, dt = 8.0, 6.0, 0.01
    p3, u3 = (0.0, 0.0, 5.0), (1.0, 0.0, 0.0)
    p2, psi = (0.0, 0.0), 0.0
    for k in range(300):
        h = math.atan2(u3[1], u3[0])
        p3, u3 = spatial_step(p3, u3, speed, (-u * math.sin(h), u * math.cos(h), 0.0), dt, k * dt)
        p2, psi = planar_step(p2, psi, speed, (-u * math.sin(psi), u * math.cos(psi)), dt)
    # THEN it flies the same horizontal circle at constant height (the 3D model holds the
    # inertial vector over a step, the 2D one the normal component: an O(dt²) difference)
    assert_allclose(p3[:2], p2, atol=1e-3)
    assert p3[2] == pytest.approx(5.0, abs=1e-12)


def test_spatial_loops_through_vertical_without_singularity():
    # GIVEN a vertical loop (pitch passes +90°, where eq. 29's ψ̇ = u_h/(V cos γ) is singular)
    speed, u, dt = 10.0, 10.0, 0.005
    p, uv = (0.0, 0.0, 0.0), (1.0, 0.0, 0.0)
    rho, w = speed**2 / u, u / speed
    for _ in range(round(math.pi / w / dt)):  # half a loop: up, over the top
        # normal command toward the loop centre, in the x-z plane
        a = (-u * uv[2], 0.0, u * uv[0])
        p, uv = spatial_step(p, uv, speed, a, dt)
    # THEN the state stays finite, û unit, and the vehicle is on top of the loop heading back
    assert all(math.isfinite(x) for x in (*p, *uv))
    assert math.hypot(*uv) == pytest.approx(1.0, abs=1e-12)
    assert_allclose(p, (0.0, 0.0, 2 * rho), atol=0.05)
    assert_allclose(uv, (-1.0, 0.0, 0.0), atol=0.01)


def test_deterministic():
    # GIVEN the same inputs WHEN stepped twice THEN the results are bit-identical
    args = ((1.0, 2.0, 3.0), (0.6, 0.8, 0.0), 7.0, (1.0, -2.0, 3.0), 0.01)
    assert spatial_step(*args) == spatial_step(*args)


def test_scalar_steps_equal_the_generic_rk4():
    # GIVEN the hand-written steps used by the simulator WHEN compared with rk4_step on the
    # model functions THEN they are the same arithmetic (to rounding)
    from genex_companion.core.kinematics import spatial_rates

    pos, psi = planar_step((1.0, 2.0), 0.3, 7.0, (3.0, -4.0), 0.01)
    u = -math.sin(0.3) * 3.0 + math.cos(0.3) * -4.0
    ref = rk4_step(planar_rates, 0.0, (1.0, 2.0, 0.3), (7.0, u), 0.01)
    assert (*pos, psi) == pytest.approx(ref, abs=1e-14)
    u0 = (0.6, 0.0, 0.8)
    p3, u3 = spatial_step((1.0, 2.0, 3.0), u0, 7.0, (1.0, -2.0, 3.0), 0.01)
    ref3 = rk4_step(spatial_rates, 0.0, (1.0, 2.0, 3.0, *u0), (7.0, 1.0, -2.0, 3.0), 0.01)
    n = math.hypot(*ref3[3:])
    assert p3 == pytest.approx(ref3[:3], abs=1e-14)
    assert u3 == pytest.approx(tuple(x / n for x in ref3[3:]), abs=1e-14)
