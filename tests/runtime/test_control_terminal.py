"""The final stretch's cross-track law (runtime/control.py, tracking.terminal_*): across the
path the track's own velocity, from the reported positions, replaces the reported velocity."""

from __future__ import annotations

from dataclasses import replace

import pytest

from genex_companion.mission import load_mission
from genex_companion.runtime.config import CompanionConfig
from genex_companion.runtime.control import FlightController
from genex_companion.runtime.flightplan import prepare_flight
from genex_companion.runtime.statemachine import State
from genex_companion.runtime.telemetry import VehicleState

MISSION = "config/missions/paper-2d-five.yaml"  # its planned route ends on a straight line
DRIFT_M_S = 0.1  # the track's velocity across the path
REPORTED_FRACTION = 0.5  # PX4 SIH reported 0.4-0.8 of it (real tlogs, s15)


def _fly_across(cfg: CompanionConfig, metres_before_destination: float):
    """A vehicle on the path `metres_before_destination` before the destination, flying along
    it at the cruise speed while its positions drift to the left across it at DRIFT_M_S, its
    autopilot reporting only REPORTED_FRACTION of that drift. Returns (plan, the last tick's
    result, the path's unit tangent and left normal there, the controller)."""
    mission = load_mission(MISSION)
    plan = prepare_flight(mission, (*mission.start.position_m[:2], 0.0), cfg)
    ctrl = FlightController(mission, plan, cfg)
    ref, v = plan.reference, plan.cruise_speed_m_s
    s0 = ref.s_destination_m - metres_before_destination
    ctrl.monitor.s_m = s0  # the foot point's search starts there (a vehicle already there)
    t_hat = ref.at(s0).tangent
    n_hat = (-t_hat[1], t_hat[0])
    alt = plan.altitude_m
    res = None
    for k in range(25):  # 0.5 s at 50 Hz, every tick a new sample
        t = k * 0.02
        base = ref.at(s0 + v * t).position_m
        off = DRIFT_M_S * t
        p = (base[0] + off * n_hat[0], base[1] + off * n_hat[1], alt)
        across = REPORTED_FRACTION * DRIFT_M_S
        rep = (v * t_hat[0] + across * n_hat[0], v * t_hat[1] + across * n_hat[1], 0.0)
        res = ctrl.step(State.GUIDING, 100.0 + t, VehicleState(p, rep, 100.0 + t, 100_000 + k * 20))
        assert res.event is None
    return plan, res, t_hat, n_hat, ctrl


def _across_ned(vec_ned, n_hat) -> float:
    # NED (north, east): east is index 1, north index 0
    return vec_ned[1] * n_hat[0] + vec_ned[0] * n_hat[1]


def test_on_the_final_stretch_the_velocity_setpoint_carries_reported_minus_track_across():
    # GIVEN the default config and a vehicle 3 m before the destination (inside the last
    # terminal_s x V), drifting across the path at 0.1 m/s while it reports 0.05 m/s of it
    cfg = CompanionConfig()
    plan, res, _, n_hat, _ = _fly_across(cfg, 3.0)
    assert cfg.tracking.terminal_s * plan.cruise_speed_m_s > 3.0
    # WHEN the controller sends its reference setpoint
    sp = res.setpoint
    assert sp.kind == "pva"
    # THEN across the path the velocity setpoint is the reported minus the track's velocity
    # (-0.05 m/s): the autopilot's velocity loop, closed on its reported 0.05 m/s, sees the
    # whole 0.1 m/s of the track as its error
    want = (REPORTED_FRACTION - 1.0) * DRIFT_M_S
    assert _across_ned(sp.velocity_ned, n_hat) == pytest.approx(want, abs=0.01)
    # AND the acceleration across is the cross-track P on the 5 cm offset plus the damping on
    # the track's velocity, both back toward the line: -(kp 0.05 + kd 0.1) (+ a faded integral)
    tr = cfg.tracking
    damping = -(tr.cross_track_kp_1_s2 * 0.05 + tr.terminal_kd_1_s * DRIFT_M_S)
    assert _across_ned(sp.accel_ned, n_hat) == pytest.approx(damping, abs=0.02)


@pytest.mark.parametrize("terminal_s", [0.2, 0.0], ids=["3m-is-before-the-stretch", "off"])
def test_before_the_final_stretch_or_with_it_off_the_path_wide_law_flies(terminal_s):
    # GIVEN the same vehicle 3 m before the destination, with the final stretch only the last
    # 0.2 s x V of the path (< 1 m; the vehicle ends 1.2 m before the destination), or
    # switched off (tracking.terminal_s: 0)
    base = CompanionConfig()
    cfg = replace(base, tracking=replace(base.tracking, terminal_s=terminal_s))
    plan, res, _, n_hat, _ = _fly_across(cfg, 3.0)
    assert 3.0 - 0.5 * plan.cruise_speed_m_s > terminal_s * plan.cruise_speed_m_s
    sp = res.setpoint
    # THEN the velocity setpoint across the path carries the low-passed bias only (its first
    # 0.4 s window has just closed: nearly nothing yet), not the instantaneous -0.05 m/s
    assert abs(_across_ned(sp.velocity_ned, n_hat)) < 0.02
    # AND the acceleration across has no damping on the track: the P on the 5 cm offset and
    # the integral it grew (ki 0.5: about 0.6 mm/s^2), nothing near -(0.05 + kd 0.1)
    tr = cfg.tracking
    assert _across_ned(sp.accel_ned, n_hat) == pytest.approx(
        -tr.cross_track_kp_1_s2 * 0.05, abs=0.005
    )
