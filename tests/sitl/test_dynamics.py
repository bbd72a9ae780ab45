"""The built-in vehicle's dynamics against closed-form answers."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from genex_companion.mavlink.autopilot import Autopilot
from genex_sitl.config import Noise
from genex_sitl.dynamics import G_M_S2, BodyState, ConstantSpeed, Multirotor, MultirotorParams
from tests.sitl.harness import Pair, config

DT = 0.005
NO_DRAG = MultirotorParams(drag_linear_per_s=0.0, drag_quadratic_per_m=0.0)


def _flying(params: MultirotorParams = NO_DRAG) -> Multirotor:
    return Multirotor(params, BodyState(down_m=-10.0, on_ground=False))


def _run(m: Multirotor, seconds: float, demand, tilt_deg: float = 30.0, **kw) -> list:
    out = []
    for _ in range(round(seconds / DT)):
        m.step(DT, demand, 0.0, motors_on=True, tilt_max_rad=math.radians(tilt_deg), **kw)
        out.append((m.s.vn_m_s, m.s.ve_m_s, m.s.vd_m_s))
    return out


def test_zero_demand_hovers():
    # GIVEN a flying point mass  WHEN the demand is 0 for 10 s  THEN it does not move
    m = _flying(MultirotorParams())
    _run(m, 10.0, (0.0, 0.0, 0.0))
    assert_allclose((m.s.north_m, m.s.east_m, m.s.down_m), (0.0, 0.0, -10.0), atol=1e-9)


def test_constant_demand_follows_a_first_order_lag():
    # GIVEN no drag  WHEN a = 1.5 m/s^2 north (below the tilt limit)
    m = _flying()
    v = np.array(_run(m, 3.0, (1.5, 0.0, 0.0)))[:, 0]
    # THEN v(t) = a (t - tau (1 - exp(-t/tau))), the step response of the lag
    tau = NO_DRAG.accel_lag_s
    t = DT * np.arange(1, len(v) + 1)
    assert_allclose(v, 1.5 * (t - tau * (1 - np.exp(-t / tau))), atol=0.01)


@pytest.mark.parametrize("tilt_deg", [30.0, 45.0])
def test_demand_beyond_the_tilt_limit_saturates_at_g_tan_tilt(tilt_deg):
    # GIVEN no drag  WHEN 20 m/s^2 is asked
    m = _flying()
    v = np.array(_run(m, 3.0, (20.0, 0.0, 0.0), tilt_deg=tilt_deg))[:, 0]
    # THEN after the tilt ramp the acceleration is g tan(tilt), and the pitch sits at the limit
    slope = (v[-1] - v[len(v) // 2]) / (DT * (len(v) - 1 - len(v) // 2))
    assert slope == pytest.approx(G_M_S2 * math.tan(math.radians(tilt_deg)), rel=1e-3)
    assert math.degrees(-m.s.pitch_rad) == pytest.approx(tilt_deg, abs=0.01)


def test_linear_drag_gives_the_terminal_speed_at_the_tilt_limit():
    # GIVEN linear drag k  WHEN the tilt limit is held for long
    k = 0.5
    m = _flying(MultirotorParams(drag_linear_per_s=k, drag_quadratic_per_m=0.0))
    _run(m, 30.0, (50.0, 0.0, 0.0))
    # THEN the speed settles where drag equals g tan(tilt)
    assert m.s.vn_m_s == pytest.approx(G_M_S2 * math.tan(math.radians(30.0)) / k, rel=1e-3)


def test_disarmed_in_the_air_falls_and_stops_on_the_ground():
    # GIVEN no drag, 10 m up, motors off
    m = _flying()
    t = 0.0
    while not m.s.on_ground:
        m.step(DT, (0.0, 0.0, 0.0), 0.0, motors_on=False, tilt_max_rad=0.5)
        t += DT
    # THEN it hits the ground after sqrt(2 h / g) with speed g t, and then rests
    assert t == pytest.approx(math.sqrt(2 * 10.0 / G_M_S2), abs=2 * DT)
    assert m.s.touchdown_speed_m_s == pytest.approx(G_M_S2 * t, rel=0.02)
    _run(m, 1.0, (0.0, 0.0, 0.0))
    assert (m.s.down_m, m.s.vd_m_s) == (0.0, 0.0)


def test_on_the_ground_a_downward_or_zero_demand_does_not_move_it():
    m = Multirotor(MultirotorParams())
    _run(m, 1.0, (1.0, 1.0, 2.0))
    assert (m.s.north_m, m.s.east_m, m.s.down_m) == (0.0, 0.0, 0.0)
    _run(m, 1.0, (0.0, 0.0, -1.0))
    assert not m.s.on_ground and m.s.down_m < 0.0


def test_wind_is_held_off_by_the_autopilot_but_drifts_an_uncompensated_vehicle():
    # GIVEN 5 m/s wind from the west
    wind = (0.0, 5.0, 0.0)
    held = _flying(MultirotorParams(drag_linear_per_s=0.3))
    _run(held, 10.0, (0.0, 0.0, 0.0), wind_ned_m_s=wind)
    loose = _flying(MultirotorParams(drag_linear_per_s=0.3, drag_comp_lag_s=1e6))
    _run(loose, 10.0, (0.0, 0.0, 0.0), wind_ned_m_s=wind)
    # THEN the autopilot's drag compensation leaves only the gust transient (< 0.5 m/s);
    # without it the vehicle drifts downwind towards the wind speed
    assert abs(held.s.ve_m_s) < 0.5 and abs(held.s.east_m) < 3.0
    assert loose.s.east_m > 10.0 and loose.s.ve_m_s > 2.0


def test_constant_speed_2d_keeps_its_speed_and_turns_on_a_circle_of_radius_v2_over_a():
    # GIVEN V = 5 m/s heading north  WHEN a constant 2.5 m/s^2 normal accel (east)
    s = BodyState(down_m=-10.0, on_ground=False, vn_m_s=5.0)
    cs = ConstantSpeed(s, 5.0, dims=2)
    cs.start()
    period = 2 * math.pi * 5.0 / 2.5
    positions = []
    for _ in range(round(period / 0.01)):
        psi = math.atan2(s.ve_m_s, s.vn_m_s)
        cs.step(0.01, (-2.5 * math.sin(psi), 2.5 * math.cos(psi), 0.0))
        positions.append((s.north_m, s.east_m))
        assert math.hypot(s.vn_m_s, s.ve_m_s) == pytest.approx(5.0, abs=1e-9)
    # THEN a circle of radius V^2/a = 10 m centred 10 m east, back at the start after one turn
    pts = np.array(positions)
    assert_allclose(np.hypot(pts[:, 0], pts[:, 1] - 10.0), 10.0, atol=1e-3)
    assert_allclose(pts[-1], (0.0, 0.0), atol=0.05)
    assert s.down_m == -10.0


def test_constant_speed_3d_ignores_the_tangential_part():
    s = BodyState(down_m=-10.0, on_ground=False, vn_m_s=4.0)
    cs = ConstantSpeed(s, 4.0, dims=3)
    cs.start()
    for _ in range(200):
        cs.step(0.01, (3.0, 0.0, -1.0))  # mostly along the velocity
    assert math.sqrt(s.vn_m_s**2 + s.ve_m_s**2 + s.vd_m_s**2) == pytest.approx(4.0, abs=1e-9)
    assert s.vd_m_s < 0.0  # climbs: the normal part of -1 m/s^2 down acts


def test_constant_speed_model_is_selectable_and_flies_at_v():
    # GIVEN the vehicle configured with the paper's 2D model, V = 4 m/s
    p = Pair(Autopilot.PX4, replace(config(), model="constant-speed-2d", constant_speed_m_s=4.0))
    p.airborne(5.0)
    p.stream(1.2)
    assert p.set_mode("OFFBOARD").result == 0
    # WHEN a 1 m/s^2 east accel streams for 2 s (normal to the velocity, nose north)
    p.stream(2.0, acc=(0.0, 1.0, 0.0))
    # THEN the speed is V, the height is held, and it has turned east by about a t / V rad
    assert math.hypot(p.body.vn_m_s, p.body.ve_m_s) == pytest.approx(4.0, abs=1e-6)
    assert -p.body.down_m == pytest.approx(5.0, abs=0.05)
    heading = math.atan2(p.body.ve_m_s, p.body.vn_m_s)
    assert heading == pytest.approx(1.0 * 1.85 / 4.0, abs=0.06)
    # WHEN the stream stops  THEN the failsafe (POSCTL, as real PX4) brakes it like a multirotor
    p.run(6.0)
    assert p.mode == "POSCTL"
    assert math.hypot(p.body.vn_m_s, p.body.ve_m_s) < 0.2


def test_sensor_noise_is_seeded_and_never_touches_the_truth():
    noisy = replace(config(), noise=Noise(seed=7, position_std_m=0.5))
    a, b = Pair(Autopilot.PX4, noisy), Pair(Autopilot.PX4, noisy)
    a.run(2.0)
    b.run(2.0)
    xa = [m.x for m in a.received("LOCAL_POSITION_NED")]
    xb = [m.x for m in b.received("LOCAL_POSITION_NED")]
    assert xa == xb  # same seed, same noise
    assert 0.3 < float(np.std(xa)) < 0.7
    assert a.body.north_m == 0.0
