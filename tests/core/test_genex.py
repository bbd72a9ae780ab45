"""The GENEX law against closed forms (gains, exact arrival, t_go correction)."""

from __future__ import annotations

import math

import pytest
from numpy.testing import assert_allclose

from genex_companion.core.gates import gate_final_direction, make_gate
from genex_companion.core.genex import (
    gains,
    genex_accel,
    los_angles,
    normal_command_2d,
    normal_part,
    path_length_factor,
    time_to_go_s,
)
from genex_companion.core.geometry import Obstacle

PAPER_OBS = (Obstacle((20.0, 27.0), 5.0), Obstacle((10.0, 25.0), 4.0))


@pytest.mark.parametrize(
    ("n", "k1", "k2"), [(0, 6.0, -2.0), (1, 12.0, -6.0), (2, 20.0, -12.0), (3, 30.0, -20.0)]
)
def test_gains_closed_form(n, k1, k2):
    # GIVEN the weighting exponent n THEN K1 = (n+2)(n+3), K2 = -(n+1)(n+2)
    assert gains(n) == (k1, k2)


@pytest.mark.parametrize("n", [0, 1, 2])
def test_law_meets_both_terminal_constraints_on_a_double_integrator(n):
    # GIVEN a double integrator (no speed constraint) and a target position and velocity
    r, v = [0.0, 0.0, 0.0], [10.0, 0.0, 2.0]
    r_f, v_f = (30.0, 20.0, -5.0), (0.0, 8.0, 0.0)
    t_f, dt = 3.0, 1e-4
    k1, k2 = gains(n)
    # WHEN the full (unprojected) law of eq. 1 is flown with T = t_f - t
    steps = round(t_f / dt)
    for k in range(steps - 1):
        t_go = t_f - k * dt
        a = genex_accel([rf - x for rf, x in zip(r_f, r, strict=True)], v, v_f, t_go, k1, k2)
        r = [x + vx * dt + 0.5 * ax * dt * dt for x, vx, ax in zip(r, v, a, strict=True)]
        v = [vx + ax * dt for vx, ax in zip(v, a, strict=True)]
    r = [x + vx * dt for x, vx in zip(r, v, strict=True)]
    # THEN it arrives at r_f with v_f (to the step's accuracy)
    assert_allclose(r, r_f, atol=5e-3)
    assert_allclose(v, v_f, atol=2e-2 if n == 0 else 5e-3)


def test_normal_projection_matches_the_2d_closed_form():
    # GIVEN a 2D state, LOS and final heading
    psi, speed, sigma, psi_f, rng, t_go = 0.3, 7.0, 1.1, -0.4, 25.0, 3.2
    k1, k2 = gains(1)
    v = (speed * math.cos(psi), speed * math.sin(psi))
    rel = (rng * math.cos(sigma), rng * math.sin(sigma))
    vf = (speed * math.cos(psi_f), speed * math.sin(psi_f))
    # WHEN the vector law is projected on the velocity normal
    a_perp = normal_part(genex_accel(rel, v, vf, t_go, k1, k2), (math.cos(psi), math.sin(psi)))
    n_hat = (-math.sin(psi), math.cos(psi))
    u = a_perp[0] * n_hat[0] + a_perp[1] * n_hat[1]
    # THEN u = K1 R sin(σ-ψ)/T² + K2 V sin(ψ_f-ψ)/T (reference note §2), all of it normal
    assert u == pytest.approx(normal_command_2d(rng, sigma - psi, speed, psi_f - psi, t_go, k1, k2))
    assert a_perp[0] * math.cos(psi) + a_perp[1] * math.sin(psi) == pytest.approx(0.0, abs=1e-12)


def test_path_factor_is_the_circular_arc_for_n0():
    # GIVEN n = 0 and a symmetric arc (θf = -θ0) THEN the factor is θ/sin θ ≈ 1 + θ²/6
    for theta in (0.05, 0.1, 0.2):
        assert path_length_factor(0, theta, theta, -1.0) == pytest.approx(1 + theta**2 / 6)
    assert path_length_factor(1, 0.0, 0.0, 0.0) == 1.0


def test_los_angles_2d_signs():
    # GIVEN v̂ 30° left of the LOS and v̂_f 30° right THEN θ0 = θf = 30°, cos φ = -1
    los = (1.0, 0.0)
    a = math.radians(30)
    th0, thf, cphi = los_angles(los, (math.cos(a), math.sin(a)), (math.cos(a), -math.sin(a)))
    assert (th0, thf, cphi) == pytest.approx((a, a, -1.0))


@pytest.mark.parametrize("mode", ["range_over_speed", "path_corrected"])
def test_path_corrected_t_go_predicts_the_paper_first_leg(mode):
    # GIVEN the paper's first leg (start -> GMP at 10 m/s, n = 1), flown with either t_go
    from genex_companion.core.guidance import GuidanceParams, waypoints_through_gates
    from genex_companion.core.simulator import fly

    gate = make_gate(PAPER_OBS, 0, 1, 0.8)
    wps = waypoints_through_gates((0.0, 0.0), [gate], (25.0, 45.0), (1.0, 0.0))
    flown_s = fly((0.0, 0.0), (0.0, 10.0), wps, PAPER_OBS, GuidanceParams(t_go_mode=mode),
                  dt_s=0.002).reached_at_s[0]  # fmt: skip
    gmp = wps[0].position_m
    rng = math.hypot(*gmp)
    los = tuple(g / rng for g in gmp)
    # WHEN the time-to-go is estimated at the start
    plain = time_to_go_s(rng, 10.0)
    corrected = time_to_go_s(rng, 10.0, "path_corrected", 1.0, los, (0.0, 1.0), wps[0].direction)
    # THEN R/V is 3-10 % short and the path-corrected estimate is within about 2 % (note §1)
    assert 0.03 < 1 - plain / flown_s < 0.10
    assert abs(corrected / flown_s - 1) < 0.025


def test_time_to_go_rejects_unknown_mode():
    with pytest.raises(ValueError, match="unknown t_go mode"):
        time_to_go_s(1.0, 1.0, "bogus")


def test_paper_timing_with_n1_at_5_m_s():
    # GIVEN the paper's two-obstacle scenario flown at 5 m/s (what its 6.31 s fits)
    from genex_companion.core.guidance import GuidanceParams, waypoints_through_gates
    from genex_companion.core.simulator import fly

    gate = make_gate(PAPER_OBS, 0, 1, 0.8)
    wps = waypoints_through_gates((0.0, 0.0), [gate], (25.0, 45.0), (1.0, 0.0))
    assert wps[0].direction == pytest.approx(gate_final_direction(gate, (0, 0), (25, 45)))
    # WHEN flown with the default n = 1 and T = R/V
    params = GuidanceParams(t_go_mode="range_over_speed")
    f = fly((0.0, 0.0), (0.0, 5.0), wps, PAPER_OBS, params, dt_s=0.002)
    # THEN the GMP is passed at the paper's 6.31 s (within 0.05 s)
    assert f.reached_at_s[0] == pytest.approx(6.31, abs=0.05)
