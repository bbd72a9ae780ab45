"""tracking.velocity_rotation (runtime/control.py `_rotated`): the setpoint turned into the frame
an autopilot with a heading-estimate error believes it flies in."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from genex_companion.mission import load_mission
from genex_companion.runtime.config import CompanionConfig
from genex_companion.runtime.control import FlightController
from genex_companion.runtime.flightplan import prepare_flight
from genex_companion.runtime.statemachine import State
from genex_companion.runtime.telemetry import VehicleState

_DEFAULT = CompanionConfig()
ROT = replace(_DEFAULT, tracking=replace(_DEFAULT.tracking, velocity_rotation=True))


def _fly_north(cfg: CompanionConfig, rotation_deg: float):
    """A vehicle flying north at 2 m/s along paper-2d-two's speed-up line, 0.1 m east of it,
    whose autopilot reports its velocity turned rotation_deg counter-clockwise (a heading
    estimate off by that much). Returns the controller and its last result."""
    mission = load_mission("config/missions/paper-2d-two.yaml")
    plan = prepare_flight(mission, (0.0, 0.0, 0.0), cfg)
    ctrl = FlightController(mission, plan, cfg)
    rot = math.radians(rotation_deg)
    reported = (-2.0 * math.sin(rot), 2.0 * math.cos(rot), 0.0)
    res = None
    for k in range(120):  # 2.4 s at 50 Hz, still on the speed-up line
        t = k * 0.02
        res = ctrl.step(State.ACCELERATING, t, VehicleState((0.1, 2.0 * t, 10.0), reported, t,
                                                            k * 20))  # fmt: skip
        assert res.event is None
    return ctrl, res


def _heading_deg(x_ned) -> float:
    return math.degrees(math.atan2(x_ned[0], x_ned[1]))  # math frame: from east, CCW


def test_the_rotation_of_the_reported_velocity_is_measured_and_the_setpoint_turned_by_it():
    # GIVEN a vehicle whose autopilot reports its velocity turned 10 deg counter-clockwise
    # from the track its positions draw (real PX4 SIH: up to 42 deg, GPS agreeing with the
    # track), with tracking.velocity_rotation on; and the same with the rotation reported 0
    ctrl, res = _fly_north(ROT, 10.0)
    ref_ctrl, ref = _fly_north(ROT, 0.0)
    # THEN the rotation is learned (0.3 s low-pass: within 1 deg after 2 s)
    assert math.degrees(ctrl.velocity_rotation_rad) == pytest.approx(10.0, abs=1.0)
    assert abs(ref_ctrl.velocity_rotation_rad) < 1e-6
    # AND the acceleration and velocity setpoints are those of the unrotated flight turned
    # by it, so that the autopilot, flying them in its turned frame, does what was wanted
    sp, sp0 = res.setpoint, ref.setpoint
    th = math.degrees(ctrl.velocity_rotation_rad)
    assert _heading_deg(sp.velocity_ned) - _heading_deg(sp0.velocity_ned) == pytest.approx(
        th, abs=0.5
    )
    a, a0 = sp.accel_ned, sp0.accel_ned
    assert math.hypot(a[0], a[1]) == pytest.approx(math.hypot(a0[0], a0[1]), rel=0.05)
    assert _heading_deg(a) - _heading_deg(a0) == pytest.approx(th, abs=1.0)
    # AND the position setpoint's offset from the vehicle is turned the same way (about it)
    d = (sp.value_ned[1] - 0.1, sp.value_ned[0] - 4.76)
    d0 = (sp0.value_ned[1] - 0.1, sp0.value_ned[0] - 4.76)
    assert math.hypot(*d) == pytest.approx(math.hypot(*d0), abs=1e-6)
    turn = (math.degrees(math.atan2(d[1], d[0]) - math.atan2(d0[1], d0[0])) + 180.0) % 360.0 - 180.0
    assert turn == pytest.approx(th, abs=0.5)


def test_off_by_default_the_rotation_is_not_measured():
    # GIVEN the default config and the same rotated report
    ctrl, _ = _fly_north(_DEFAULT, 10.0)
    # THEN nothing is turned: the additive bias carries the difference instead
    assert ctrl.velocity_rotation_rad == 0.0
    assert abs(ctrl.velocity_bias_m_s[0]) > 0.2
