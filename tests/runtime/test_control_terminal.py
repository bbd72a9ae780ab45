"""The final stretch's cross-track law (runtime/control.py, tracking.terminal_*): across the
path the track's own velocity, from the reported positions, replaces the reported velocity."""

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

MISSION = "config/missions/paper-2d-five.yaml"  # its planned route ends on a straight line
DRIFT_M_S = 0.1  # the track's velocity across the path
REPORTED_FRACTION = 0.5  # PX4 SIH reported 0.4-0.8 of it (real tlogs, s15)
_DEFAULT = CompanionConfig()
BIAS = replace(_DEFAULT, tracking=replace(_DEFAULT.tracking, terminal_mode="bias"))


def _fly_across(cfg: CompanionConfig, metres_before_destination: float, mission_file=MISSION):
    """A vehicle on the path `metres_before_destination` before the destination, flying along
    it at the cruise speed while its positions drift to the left across it at DRIFT_M_S, its
    autopilot reporting only REPORTED_FRACTION of that drift. Returns (plan, the last tick's
    result, the path's unit tangent and left normal there, the controller)."""
    mission = load_mission(mission_file)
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
        at = ref.at(s0 + v * t)  # on a curved path: the drift and velocity turn with it
        base, tk = at.position_m, at.tangent
        nk = (-tk[1], tk[0])
        off = DRIFT_M_S * t
        p = (base[0] + off * nk[0], base[1] + off * nk[1], alt)
        across = REPORTED_FRACTION * DRIFT_M_S
        rep = (v * tk[0] + across * nk[0], v * tk[1] + across * nk[1], 0.0)
        res = ctrl.step(State.GUIDING, 100.0 + t, VehicleState(p, rep, 100.0 + t, 100_000 + k * 20))
        assert res.event is None
    return plan, res, t_hat, n_hat, ctrl


def _across_ned(vec_ned, n_hat) -> float:
    # NED (north, east): east is index 1, north index 0
    return vec_ned[1] * n_hat[0] + vec_ned[0] * n_hat[1]


def test_on_the_final_stretch_the_velocity_setpoint_carries_reported_minus_track_across():
    # GIVEN terminal_mode bias and a vehicle 3 m before the destination (inside the last
    # terminal_s x V), drifting across the path at 0.1 m/s while it reports 0.05 m/s of it
    cfg = BIAS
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


def _fly_across_3d(cfg: CompanionConfig, metres_before_destination: float):
    """paper-3d-two: a vehicle on its straight final approach, drifting across the path at
    DRIFT_M_S both horizontally (left) and vertically (the normal above the path), reporting
    REPORTED_FRACTION of each. Returns (plan, the last result, horizontal and upper normals)."""
    mission = load_mission("config/missions/paper-3d-two.yaml")
    plan = prepare_flight(mission, (*mission.start.position_m[:2], 0.0), cfg)
    ctrl = FlightController(mission, plan, cfg)
    ref, v = plan.reference, plan.cruise_speed_m_s
    s0 = ref.s_destination_m - metres_before_destination
    ctrl.monitor.s_m = s0
    t_hat = ref.at(s0).tangent
    h = math.hypot(t_hat[0], t_hat[1])
    n_h = (-t_hat[1] / h, t_hat[0] / h, 0.0)
    n_w = (t_hat[1] * n_h[2] - t_hat[2] * n_h[1], t_hat[2] * n_h[0] - t_hat[0] * n_h[2],
           t_hat[0] * n_h[1] - t_hat[1] * n_h[0])  # fmt: skip
    res = None
    for k in range(25):
        t = k * 0.02
        base = ref.at(s0 + v * t).position_m
        off = DRIFT_M_S * t
        p = tuple(base[i] + off * (n_h[i] + n_w[i]) for i in range(3))
        across = REPORTED_FRACTION * DRIFT_M_S
        rep = tuple(v * t_hat[i] + across * (n_h[i] + n_w[i]) for i in range(3))
        res = ctrl.step(State.GUIDING, 100.0 + t, VehicleState(p, rep, 100.0 + t, 100_000 + k * 20))
        assert res.event is None
    return plan, res, n_h, n_w


def _along_ned(vec_ned, n_enu) -> float:
    return vec_ned[1] * n_enu[0] + vec_ned[0] * n_enu[1] - vec_ned[2] * n_enu[2]


@pytest.mark.parametrize("vertical", [False, True], ids=["horizontal-only", "terminal_vertical"])
def test_in_3d_the_final_stretch_law_acts_on_the_horizontal_normal_unless_told(vertical):
    # GIVEN paper-3d-two's straight final approach, the vehicle 3 m before the destination,
    # drifting across the path at 0.1 m/s horizontally and vertically, reporting half of each
    cfg = replace(BIAS, tracking=replace(BIAS.tracking, terminal_vertical=vertical))
    plan, res, n_h, n_w = _fly_across_3d(cfg, 3.0)
    assert cfg.tracking.terminal_s * plan.cruise_speed_m_s > 3.0
    vel = res.setpoint.velocity_ned
    want = (REPORTED_FRACTION - 1.0) * DRIFT_M_S
    # THEN horizontally across the path the velocity setpoint carries the bias of now
    assert _along_ned(vel, n_h) == pytest.approx(want, abs=0.01)
    # AND vertically too only with tracking.terminal_vertical; by default the low-passed bias
    # (nearly nothing yet): PX4's 4 1/s vertical loop swung the track on the bias of now
    if vertical:
        assert _along_ned(vel, n_w) == pytest.approx(want, abs=0.01)
    else:
        assert abs(_along_ned(vel, n_w)) < 0.02


def test_own_mode_takes_the_autopilot_loops_out_across_the_path_on_the_final_stretch():
    # GIVEN the default tracking.terminal_mode own, and the 2D vehicle 3 m before the
    # destination, 5 cm left of the path at the end and drifting left at 0.1 m/s, reporting
    # half of that
    cfg = CompanionConfig()
    assert cfg.tracking.terminal_mode == "own"
    plan, res, _, n_hat, _ = _fly_across(cfg, 3.0)
    sp = res.setpoint
    tr = cfg.tracking
    # THEN across the path the position setpoint is the vehicle's own (5 cm left of the path)
    # and the velocity setpoint its own reported 0.05 m/s: the autopilot's loops see no error
    # there ...
    foot = plan.reference.at(plan.reference.s_destination_m - 3.0 + 0.48 * plan.cruise_speed_m_s)
    rel = (sp.value_ned[1] - foot.position_m[0], sp.value_ned[0] - foot.position_m[1])
    assert rel[0] * n_hat[0] + rel[1] * n_hat[1] == pytest.approx(0.048, abs=0.005)
    assert _across_ned(sp.velocity_ned, n_hat) == pytest.approx(REPORTED_FRACTION * DRIFT_M_S,
                                                                abs=0.005)  # fmt: skip
    # ... and the daemon's acceleration closes the loop on the track alone: the P on the
    # offset and the damping on the track's 0.1 m/s, back toward the line
    want = -(tr.cross_track_kp_1_s2 + tr.terminal_own_kp_1_s2) * 0.048 - (
        tr.terminal_own_kd_1_s * DRIFT_M_S
    )
    assert _across_ned(sp.accel_ned, n_hat) == pytest.approx(want, abs=0.02)


def test_own_mode_flies_a_curved_end_with_the_bias_law():
    # GIVEN the default own mode and paper-2d-two, whose path turns until the destination (no
    # straight final approach fits), the vehicle 3 m before it, drifting as above; and the
    # same flight with the final stretch off (terminal_s 0)
    cfg = CompanionConfig()
    off = replace(cfg, tracking=replace(cfg.tracking, terminal_s=0.0))
    curved = "config/missions/paper-2d-two.yaml"
    _, res, _, _, ctrl = _fly_across(cfg, 3.0, curved)
    _, res_off, _, _, _ = _fly_across(off, 3.0, curved)
    # THEN the final stretch is flown with the bias law there: the position setpoint stays on
    # the path (the autopilot's position loop keeps tracking the turn), not the vehicle's own
    assert ctrl._terminal_law(ctrl.monitor.s_m) == "bias"
    sp, sp_off = res.setpoint, res_off.setpoint
    assert math.dist(sp.value_ned, sp_off.value_ned) < 1e-6
    # AND the velocity setpoint differs from the path-wide law's by the bias of now across the
    # path (-0.05 m/s, left normal of the start of the test's track) in place of the slow one
    t = ctrl.plan.reference.at(ctrl.monitor.s_m).tangent
    n = (-t[1], t[0])
    dv = [a - b for a, b in zip(sp.velocity_ned, sp_off.velocity_ned, strict=True)]
    assert _across_ned(dv, n) == pytest.approx((REPORTED_FRACTION - 1.0) * DRIFT_M_S, abs=0.015)
