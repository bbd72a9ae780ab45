"""Vehicle response models of the campaigns (core/response.py) and the seeded maps
(core/scenarios.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from genex_companion.core.response import (
    G_M_S2,
    Kinematic,
    PointMass,
    PointMassParams,
    Wind,
    WindParams,
    ardupilot_like,
    px4_like,
)
from genex_companion.core.scenarios import MapSpec, draw_scenario

DT = 0.005


def achieved_after(model: PointMass, demand, seconds: float) -> float:
    v0 = model.velocity_m_s[0]
    t = 0.0
    while t < seconds - 1e-12:
        model.step(DT, demand)
        t += DT
    return model.velocity_m_s[0] - v0


def test_px4_like_step_response_reaches_half_at_0_28_s():
    # GIVEN the PX4-like model hovering with no drag in play (speed ~0) and a 1 m/s² step
    m = PointMass(px4_like(), (0.0, 0.0, 10.0), (0.0, 0.0, 0.0))
    lag = []
    for _ in range(100):
        m.step(DT, (1.0, 0.0, 0.0))
        lag.append(m._lag[0])
    # THEN nothing moves during the 0.14 s dead time and the achieved demand is at 50 % at
    # 0.28 s (0.14 s + 0.2 s ln 2)
    assert lag[int(0.13 / DT)] == 0.0
    assert lag[round(0.28 / DT) - 1] == pytest.approx(0.5, abs=0.03)


def test_px4_like_drag_is_not_compensated_and_tilt_limits_the_thrust():
    # GIVEN the PX4-like model at 5 m/s with no demand / WHEN it coasts 0.5 s
    m = PointMass(px4_like(), (0.0, 0.0, 10.0), (5.0, 0.0, 0.0))
    dv = achieved_after(m, (0.0, 0.0, 0.0), 0.5)
    # THEN the linear drag (1 /s) slows it: about 5 (1 - e^-0.5) = 1.97 m/s lost
    assert dv == pytest.approx(-5.0 * (1.0 - math.exp(-0.5)), rel=0.03)
    # GIVEN a demand beyond the 45 deg tilt / THEN the horizontal thrust saturates at g tan 45
    m = PointMass(px4_like(), (0.0, 0.0, 10.0), (0.0, 0.0, 0.0))
    for _ in range(400):
        m.step(DT, (30.0, 0.0, 0.0))
    assert math.hypot(*m._thrust_h) == pytest.approx(G_M_S2, rel=1e-6)


def test_ardupilot_like_cancels_its_drag():
    # GIVEN the ArduPilot-like model at 5 m/s holding zero demand
    m = PointMass(ardupilot_like(), (0.0, 0.0, 10.0), (5.0, 0.0, 0.0))
    first = achieved_after(m, (0.0, 0.0, 0.0), 0.5)
    later = achieved_after(m, (0.0, 0.0, 0.0), 2.0)
    # THEN the drag slows it only until its loops have learnt it (0.1 s lag), then not at all
    assert -0.4 < first < 0.0
    assert abs(later) < 0.01


def test_point_mass_params_refuse_nonsense():
    with pytest.raises(ValueError, match="tilt_max_deg"):
        PointMassParams("x", 0.0, 0.1, 0.0, 0.0, False, 0.0, 95.0, None)
    with pytest.raises(ValueError, match="lag_s"):
        PointMassParams("x", 0.0, -0.1, 0.0, 0.0, False, 0.0, 30.0, None)


@pytest.mark.parametrize("dim", [2, 3])
def test_kinematic_keeps_its_speed_and_turns_with_the_normal_demand(dim):
    # GIVEN the kinematic model at 10 m/s east and a 10 m/s² demand to its left, plus a part
    # along the velocity that a constant-speed vehicle cannot follow
    m = Kinematic((0.0, 0.0, 5.0), (10.0, 0.0, 0.0), dim)
    for _ in range(200):
        vx, vy, _vz = m.velocity_m_s
        s = math.hypot(vx, vy)
        m.step(0.005, (-10.0 * vy / s + 3.0 * vx / s, 10.0 * vx / s + 3.0 * vy / s, 0.0))
    # THEN the speed stays 10 m/s and after 1 s it has turned by about a/V = 1 rad; 2D holds z
    v = m.velocity_m_s
    assert math.hypot(*v) == pytest.approx(10.0, rel=1e-9)
    assert math.atan2(v[1], v[0]) == pytest.approx(1.0, abs=0.05)
    if dim == 2:
        assert m.position_m[2] == 5.0


def test_wind_gusts_are_seeded_and_have_the_asked_spread():
    # GIVEN gusts of sigma 1.5 m/s over a 3 m/s steady wind, twice with the same seed
    def run(seed):
        w = Wind(WindParams((3.0, 0.0, 0.0), 1.5, 2.0), np.random.default_rng(seed))
        return np.array([w.sample(0.05) for _ in range(40_000)])

    a, b = run(1), run(1)
    # THEN the same seed gives the same wind, whose mean is the steady part and whose spread
    # is the gust sigma (a third of it vertically)
    assert (a == b).all()
    assert a[:, 0].mean() == pytest.approx(3.0, abs=0.3)
    assert a[:, 1].std() == pytest.approx(1.5, rel=0.15)
    assert a[:, 2].std() == pytest.approx(0.5, rel=0.15)


@pytest.mark.parametrize("dim", [2, 3])
def test_scenarios_are_seeded_and_keep_their_clearances(dim):
    # GIVEN the default spec / WHEN 30 maps are drawn twice
    spec = MapSpec(dim=dim)
    maps = [draw_scenario(spec, s) for s in range(30)]
    assert maps == [draw_scenario(spec, s) for s in range(30)]
    for sc in maps:
        # THEN the leg, the counts and the spacing are those asked for
        leg = math.dist(sc.start_m, sc.destination_m)
        assert 40.0 - 1e-6 <= leg <= 80.0 + 1e-6
        assert len(sc.obstacles) <= 8
        for k, a in enumerate(sc.obstacles):
            for end in (sc.start_m, sc.destination_m):
                assert math.dist(a.center_m, end) - a.radius_m >= spec.clear_m - 1e-9
            for b in sc.obstacles[k + 1 :]:
                gap = math.dist(a.center_m, b.center_m) - a.radius_m - b.radius_m
                assert gap >= spec.clear_m - 1e-9
        assert math.isclose(math.hypot(*sc.destination_dir), 1.0)
