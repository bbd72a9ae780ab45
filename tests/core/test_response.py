"""Vehicle response models of the campaigns (core/response.py, commands/campaign_vehicles.py)
and the seeded maps (core/scenarios.py)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from genex_companion.commands.campaign_vehicles import AutopilotVehicle
from genex_companion.core.response import Kinematic, Wind, WindParams
from genex_companion.core.scenarios import MapSpec, draw_scenario
from genex_companion.mavlink.autopilot import Autopilot, set_mode_params
from genex_companion.mavlink.codec import MavCodec
from genex_companion.runtime.control import Setpoint
from genex_sitl.config import VehicleConfig
from genex_sitl.vehicle import Vehicle


def _built_in_hovering(autopilot: Autopilot, alt_m: float) -> tuple[Vehicle, MavCodec, MavCodec]:
    """The built-in vehicle flown up to `alt_m` over its home through MAVLink (in memory) and
    left to settle in a position hold there, for 6000 physics steps."""
    cfg = VehicleConfig()
    cfg = dataclasses.replace(
        cfg,
        px4=dataclasses.replace(cfg.px4, ekf_ready_s=1.0, attitude_ready_s=0.5),
        ardupilot=dataclasses.replace(cfg.ardupilot, ekf_ready_s=1.0, attitude_ready_s=0.5),
    )
    veh = Vehicle(autopilot, cfg, now_s=0.0)
    me, rx = MavCodec(1, 191), MavCodec(1, 1)

    def send(msg, t):
        for m in rx.decode(me.encode(msg)):
            veh.handle(m, t, 0)

    hold = Setpoint.pva_enu((0.0, 0.0, alt_m), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    t = 0.0
    for k in range(1, 6001):
        t = k * veh.dt_s
        veh.tick(t)
        if k == 400:  # 2 s: the estimate is up
            offboard = "OFFBOARD" if autopilot is Autopilot.PX4 else "GUIDED"
            p = set_mode_params(autopilot, offboard, armed=False)
            send(me.command_long_encode(1, 1, 176, 0, *p[:3], 0, 0, 0, 0), t)
            send(me.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0), t)
            if autopilot is Autopilot.ARDUPILOT:
                send(me.command_long_encode(1, 1, 22, 0, 0, 0, 0, 0, 0, 0, alt_m), t)
        if k % 4 == 0 and (autopilot is Autopilot.PX4 or veh.body.down_m < -alt_m + 0.5):
            send(_encode(me, hold, t), t)
    return veh, me, rx


def _encode(me: MavCodec, sp: Setpoint, t: float):
    x = sp.value_ned
    vals = (*x, *sp.velocity_ned, *sp.accel_ned) if sp.kind == "pva" else (0,) * 6 + x
    return me.set_position_target_local_ned_encode(
        int(t * 1000), 1, 1, 1, sp.type_mask, *vals, 0.0, 0.0
    )


@pytest.mark.parametrize("autopilot", [Autopilot.PX4, Autopilot.ARDUPILOT])
def test_the_campaign_vehicle_flies_like_the_built_in_vehicle(autopilot):
    # GIVEN the built-in vehicle (genex_sitl.Vehicle, MAVLink in memory) hovering at 10 m and
    # the campaign's model of the same flavor started at its position
    veh, me, rx = _built_in_hovering(autopilot, 10.0)
    b = veh.body
    assert -b.down_m == pytest.approx(10.0, abs=0.05)
    model = AutopilotVehicle(autopilot, (b.east_m, b.north_m, -b.down_m))
    # WHEN both are sent the same stream of position + velocity + acceleration setpoints at
    # 50 Hz for 8 s (a curve eastward at 3 m/s), acceleration-only for the last 2 s
    t0 = 6000 * veh.dt_s
    gap, peak = [], 0.0
    for k in range(1, 2001):
        t = t0 + k * veh.dt_s
        if k % 4 == 1:
            tau = k * veh.dt_s
            e, n = 3.0 * tau, 0.2 * tau * tau
            sp = (
                Setpoint.pva_enu((e, n, 10.0), (3.0, 0.4 * tau, 0.0), (0.0, 0.4, 0.0))
                if tau < 6.0
                else Setpoint.accel_enu((-1.0, 0.5, 0.0))
            )
            for m in rx.decode(me.encode(_encode(me, sp, t))):
                veh.handle(m, t, 0)
            model.command(sp)
        veh.tick(t)
        model.step()
        gap.append(math.dist(model.position_m, (b.east_m, b.north_m, -b.down_m)))
        peak = max(peak, math.hypot(*model.velocity_m_s[:2]))
    # THEN the two trajectories agree to within a centimetre (the same loops and dynamics)
    assert max(gap) < 0.01
    v = model.velocity_m_s
    assert math.dist(v, (b.ve_m_s, b.vn_m_s, -b.vd_m_s)) < 0.01
    assert peak > 2.5  # and it did fly the curve


def test_px4_like_passes_an_acceleration_setpoint_on_and_nothing_cancels_the_drag():
    # GIVEN the PX4-like model hovering / WHEN sent a 1.2 m/s² acceleration-only setpoint east
    m = AutopilotVehicle(Autopilot.PX4, (0.0, 0.0, 10.0))
    m.command(Setpoint.accel_enu((1.2, 0.0, 0.0)))
    for _ in range(round(10.0 / m.dt_s)):
        m.step()
    # THEN it settles where the drag (1.2 m/s² per m/s, the SIH fit) balances it: 1 m/s
    assert m.velocity_m_s[0] == pytest.approx(1.0, abs=0.01)
    # GIVEN the ArduPilot-like model / THEN the same setpoint keeps accelerating it (GUIDED
    # delivers the acceleration: its loops cancel the drag)
    a = AutopilotVehicle(Autopilot.ARDUPILOT, (0.0, 0.0, 10.0))
    a.command(Setpoint.accel_enu((1.2, 0.0, 0.0)))
    for _ in range(round(3.0 / a.dt_s)):
        a.step()
    assert a.velocity_m_s[0] > 3.0


@pytest.mark.parametrize("autopilot", [Autopilot.PX4, Autopilot.ARDUPILOT])
def test_both_hold_a_position_setpoint_in_wind(autopilot):
    # GIVEN either model holding a position in 4 m/s of wind from the north-west
    m = AutopilotVehicle(autopilot, (5.0, 5.0, 20.0))
    m.command(Setpoint.pva_enu((5.0, 5.0, 20.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
    wind = (2.83, -2.83, 0.0)
    worst = 0.0
    for k in range(round(30.0 / m.dt_s)):
        m.step(wind)
        if k * m.dt_s > 20.0:
            worst = max(worst, math.dist(m.position_m, (5.0, 5.0, 20.0)))
    # THEN its loops (PX4: the velocity integrator; ArduPilot: the drag it learns) hold it there
    assert worst < 0.05
    # and it was blown off at first (the wind does act on it)
    assert m.demand_enu_m_s2 != (0.0, 0.0, 0.0)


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
