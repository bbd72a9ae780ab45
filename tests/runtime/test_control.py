"""The per-tick flight logic, flown in memory (no sockets): acceleration mode against a lagged
point mass; reference mode against the built-in vehicle's PX4 and ArduPilot models."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from genex_companion.core.geometry import Obstacle, clearance_m
from genex_companion.mission import load_mission
from genex_companion.runtime.config import CompanionConfig
from genex_companion.runtime.control import FlightController, Setpoint, saturate
from genex_companion.runtime.flightplan import prepare_flight
from genex_companion.runtime.statemachine import Event, State
from genex_companion.runtime.telemetry import VehicleState

MISSIONS = "config/missions"
_DEFAULT = CompanionConfig()
ACCEL = replace(_DEFAULT, tracking=replace(_DEFAULT.tracking, setpoint_mode="accel"))
NEXT = {
    Event.AIRBORNE: State.ACCELERATING,
    Event.AT_SPEED: State.GUIDING,
    Event.ARRIVED: State.BRAKING,
    Event.AT_REST: State.COMPLETE,
}


def test_setpoints_leave_in_ned_with_the_right_masks():
    # GIVEN an acceleration east 1, north 2, up 3 (math frame)
    sp = Setpoint.accel_enu((1.0, 2.0, 3.0))
    # THEN it is NED north 2, east 1, down -3, acceleration-only mask
    assert sp.value_ned == (2.0, 1.0, -3.0) and sp.type_mask == 3135
    assert Setpoint.velocity_enu((0.0, 0.0, 1.0)).type_mask == 3527


vec = st.floats(-50, 50, allow_nan=False)


@given(vec, vec, vec, vec, vec, vec)
def test_saturation_respects_limits_and_keeps_the_normal_part_first(nx, ny, nz, ex, ey, ez):
    # GIVEN any normal (steering) and extra (speed/altitude hold) commands
    a, _ = saturate((nx, ny, nz), (ex, ey, ez), 4.0, 2.5)
    # THEN the result is inside the horizontal and vertical limits
    assert math.hypot(a[0], a[1]) <= 4.0 + 1e-9 and abs(a[2]) <= 2.5 + 1e-9
    # AND a normal command inside the limits is never reduced by the extra term
    if math.hypot(nx, ny) <= 4.0 and abs(nz) <= 2.5:
        s_dir = (a[0] - nx, a[1] - ny, a[2] - nz)
        # what was added is a non-negative multiple (<= 1) of the extra term
        for d, e in zip(s_dir, (ex, ey, ez), strict=True):
            assert d * e >= -1e-9


class LaggedPointMass:
    """Acceleration setpoints followed with a first-order lag (the trace's ~0.17 s), velocity
    setpoints with a P loop; the accel limit a multirotor has."""

    def __init__(self, p, tau_s=0.17):
        self.p = list(p)
        self.v = [0.0, 0.0, 0.0]
        self.a = [0.0, 0.0, 0.0]
        self.tau = tau_s

    def step(self, sp: Setpoint, dt: float) -> None:
        n = sp.value_ned
        if sp.kind == "accel":
            want = [n[1], n[0], -n[2]]  # NED -> ENU
        else:
            want = [2.0 * (w - v) for w, v in zip((n[1], n[0], -n[2]), self.v, strict=True)]
        h = math.hypot(want[0], want[1])
        if h > 4.0:
            want[0], want[1] = want[0] * 4.0 / h, want[1] * 4.0 / h
        for i in range(3):
            self.a[i] += (want[i] - self.a[i]) * dt / self.tau
            self.v[i] += self.a[i] * dt
            self.p[i] += self.v[i] * dt

    def state(self, t: float, k: int) -> VehicleState:
        return VehicleState(tuple(self.p), tuple(self.v), t, k * 20)


def fly_in_memory(mission_file: str, rate_hz: float = 50.0):
    cfg = ACCEL
    mission = load_mission(f"{MISSIONS}/{mission_file}")
    plan = prepare_flight(mission, (0.0, 0.0, 0.0), cfg)
    ctrl = FlightController(mission, plan, cfg)
    veh = LaggedPointMass(plan.start_position_m)
    phase, t, dt = State.ACCELERATING, 0.0, 1.0 / rate_hz
    log = []
    for k in range(int(120 * rate_hz)):
        res = ctrl.step(phase, t, veh.state(t, k))
        log.append((t, phase, res, tuple(veh.p)))
        if res.event is not None:
            phase = NEXT[res.event]
            if phase is State.COMPLETE:
                break
        # substeps: the vehicle runs faster than the setpoint stream
        for _ in range(4):
            veh.step(res.setpoint, dt / 4)
        t += dt
    return mission, plan, ctrl, phase, log


@pytest.mark.parametrize("mission_file", ["paper-2d-two.yaml", "paper-3d-two.yaml"])
def test_in_memory_flight_reaches_the_destination_clear_of_obstacles(mission_file):
    # GIVEN a mission planned from hover at the origin and a lagged point-mass vehicle
    mission, plan, ctrl, phase, log = fly_in_memory(mission_file)
    rec = ctrl.record
    # THEN the flight goes through ACCELERATING, GUIDING, BRAKING to COMPLETE
    assert phase is State.COMPLETE
    assert [p for p in dict.fromkeys(x[1] for x in log)] == [
        State.ACCELERATING,
        State.GUIDING,
        State.BRAKING,
    ]
    # AND it passes the destination within 0.5 m, heading within 3 deg, never inside an obstacle
    assert rec.miss_distance_m < 0.5
    assert abs(rec.final_heading_error_deg) < 3.0
    dim = plan.dim
    assert min(clearance_m(p[:dim], mission.obstacles) for *_, p in log) > 0.0
    # AND every acceleration setpoint is finite and inside the vehicle's limits
    for _, _, res, _ in log:
        if res.setpoint.kind == "accel":
            a = res.accel_enu_m_s2
            assert all(math.isfinite(x) for x in a)
            assert math.hypot(a[0], a[1]) <= 4.0 + 1e-9 and abs(a[2]) <= 2.5 + 1e-9


def test_handover_to_genex_has_no_jump_in_the_command():
    # GIVEN the in-memory flight of the default mission
    _, _, _, _, log = fly_in_memory("paper-2d-two.yaml")
    accel = [(t, ph, res.accel_enu_m_s2) for t, ph, res, _ in log if res.accel_enu_m_s2]
    k = next(i for i, (_, ph, _) in enumerate(accel) if ph is State.GUIDING)
    # WHEN we look at the per-tick change of the command from 1 s before to 1 s after handover
    window = accel[k - 50 : k + 50]
    steps = [math.dist(a, b) for (_, _, a), (_, _, b) in itertools.pairwise(window)]
    # THEN no tick changes it by more than 0.15 m/s² (a 0.5 s blend; a jump would be the full
    # GENEX command at once)
    assert max(steps) < 0.15


def test_braking_uses_velocity_zero_setpoints():
    _, _, _, _, log = fly_in_memory("paper-2d-two.yaml")
    braking = [res.setpoint for _, ph, res, _ in log if ph is State.BRAKING]
    assert braking and all(
        sp.kind == "velocity" and sp.value_ned == (0.0, 0.0, 0.0) for sp in braking
    )


def test_guidance_never_returns_nan_for_a_nan_state():
    # GIVEN a controller in GUIDING WHEN a non-finite state reaches it (a filter bug)
    cfg = ACCEL
    mission = load_mission(f"{MISSIONS}/paper-2d-two.yaml")
    ctrl = FlightController(mission, prepare_flight(mission, (0, 0, 0), cfg), cfg)
    bad = VehicleState((0.0, math.nan, 10.0), (0.0, 3.0, 0.0), 0.0, 0)
    # THEN it raises (the daemon turns that into a hold) instead of producing a setpoint
    with pytest.raises(ValueError):
        ctrl.step(State.GUIDING, 0.0, bad)


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_a_non_finite_command_never_becomes_a_setpoint(monkeypatch):
    # GIVEN a controller in GUIDING whose guidance produces NaN from a finite state (a
    # singularity; saturate() passes NaN through, since NaN > limit is False)
    cfg = ACCEL
    mission = load_mission(f"{MISSIONS}/paper-2d-two.yaml")
    ctrl = FlightController(mission, prepare_flight(mission, (0, 0, 0), cfg), cfg)
    real = FlightController._guided_accel

    def nan_accel(self, now_s, state):
        _, clipped, cmd = real(self, now_s, state)
        return (math.nan, 0.0, 0.0), clipped, cmd

    monkeypatch.setattr(FlightController, "_guided_accel", nan_accel)
    ok = VehicleState((0.0, 5.0, 10.0), (0.0, 3.0, 0.0), 0.0, 0)
    # WHEN it steps THEN it raises (the daemon holds) instead of returning a NaN setpoint
    with pytest.raises(ValueError, match="non-finite"):
        ctrl.step(State.GUIDING, 0.0, ok)
    with pytest.raises(ValueError, match="non-finite"):
        Setpoint.accel_enu((0.0, math.inf, 0.0))


def test_terminal_fade_scales_the_last_half_second_of_the_final_leg():
    from genex_companion.core.guidance import GuidanceCommand
    from genex_companion.runtime.control import _faded

    def cmd(t_go):
        return GuidanceCommand((2.0, -4.0), (2.0, -4.0), (0.0, 0.0), 0, t_go, 1.0, False, False)

    # GIVEN a command at t_go 0.1 s and a 0.5 s fade  THEN it is scaled by 0.2
    assert _faded(cmd(0.1), 0.5) == (pytest.approx((0.4, -0.8)), True)
    # AND earlier, or with the fade off, it is untouched
    assert _faded(cmd(2.0), 0.5) == ((2.0, -4.0), False)
    assert _faded(cmd(0.1), 0.0) == ((2.0, -4.0), False)


# --- reference mode ------------------------------------------------------------------------

MISSION_FILES = sorted(p.name for p in Path(MISSIONS).glob("*.yaml"))
# Acceptance bounds, judged from the vehicle's ground truth.
MISS_M, CLEAR_M, ANGLE_DEG = 0.5, 0.1, 2.0


def test_reference_setpoints_carry_position_velocity_and_acceleration_in_ned():
    # GIVEN a position, velocity and acceleration in the math frame (x east, y north, z up)
    sp = Setpoint.pva_enu((1.0, 2.0, 3.0), (4.0, 5.0, 6.0), (0.1, 0.2, 0.3))
    # THEN all three leave in NED with the mask that uses them all and ignores yaw (3072)
    assert sp.kind == "pva" and sp.type_mask == 3072
    assert sp.value_ned == (2.0, 1.0, -3.0)
    assert sp.velocity_ned == (5.0, 4.0, -6.0) and sp.accel_ned == (0.2, 0.1, -0.3)
    # AND a non-finite part never becomes a setpoint
    with pytest.raises(ValueError, match="non-finite"):
        Setpoint.pva_enu((0.0, 0.0, 0.0), (math.nan, 0.0, 0.0), (0.0, 0.0, 0.0))


@pytest.mark.parametrize(
    "autopilot,drag",
    [("px4", None), ("px4", 0.0), ("ardupilot", None)],
    ids=["px4-default-drag", "px4-no-drag", "ardupilot"],
)
@pytest.mark.parametrize("mission_file", MISSION_FILES)
def test_reference_mode_flies_every_shipped_mission_on_the_built_in_vehicle(
    mission_file, autopilot, drag
):
    # GIVEN the built-in vehicle in memory (PX4: feed-forward acceleration, drag, lag and
    # PX4's position/velocity loops; ArduPilot: its shaped multirotor) and the default config
    from genex_companion.mavlink.autopilot import Autopilot
    from tools.track_compare import MISSIONS as DIR
    from tools.track_compare import fly, vehicle_config

    # WHEN the controller flies the mission from the ground (take-off, speed-up, GENEX, brake)
    r = fly(DIR / mission_file, Autopilot(autopilot), CompanionConfig(),
            vehicle_config(drag, None, True))  # fmt: skip
    # THEN it completes, and by the ground truth it passes the destination within 0.5 m with
    # the destination's heading (and pitch) within 2 deg, more than 0.1 m from every obstacle
    assert r["end"] == "complete", r["reason"]
    assert r["miss_m"] < MISS_M
    assert abs(r["heading_err_deg"]) < ANGLE_DEG and abs(r["pitch_err_deg"]) < ANGLE_DEG
    assert r["min_clearance_m"] > CLEAR_M
    # AND the monitor saw what the truth saw: no breach, the path held within its bound
    assert not r["summary"]["clearance_breached"] and r["summary"]["stop_reason"] is None
    assert r["max_track_m"] < CompanionConfig().monitor.max_path_distance_m


def test_a_vehicle_that_cannot_reach_the_cruise_speed_holds_within_the_speed_up_limits():
    # GIVEN the PX4 model with ten times the fitted drag: it cannot fly the cruise speed
    from genex_companion.mavlink.autopilot import Autopilot
    from tools.track_compare import MISSIONS as DIR
    from tools.track_compare import fly, vehicle_config

    cfg = CompanionConfig()
    r = fly(DIR / "paper-2d-two.yaml", Autopilot.PX4, cfg, vehicle_config(12.0, None, True))
    # THEN the flight ends aborted by the speed-up's limit, naming the reason
    assert r["end"] == "aborted"
    assert r["reason"].startswith("speed-up:") and "holding" in r["reason"]
    # AND never a fly-away: the vehicle stayed near the start, never reached the gate
    assert r["miss_m"] > 10.0
    assert r["min_clearance_m"] > 5.0


def test_accel_mode_on_the_px4_model_holds_instead_of_flying_away():
    # GIVEN acceleration-only setpoints on the fitted PX4 model: the speed-up balances the drag
    # below the handover speed (what real PX4 did: 284 s, 412 m north)
    from genex_companion.mavlink.autopilot import Autopilot
    from tools.track_compare import MISSIONS as DIR
    from tools.track_compare import fly, vehicle_config

    r = fly(DIR / "paper-2d-two.yaml", Autopilot.PX4, ACCEL, vehicle_config(None, None, True))
    # THEN a bound stops it a few metres on: it runs straight on past the handover point, so
    # it leaves the planned path (or the speed-up's distance limit) and holds
    assert r["end"] == "aborted"
    assert r["reason"].startswith(("speed-up:", "the vehicle is")), r["reason"]
    assert "holding" in r["reason"]
    # AND it never arrived anywhere near the destination (45 m north of the start)
    assert r["miss_m"] > 30.0 and math.isnan(r["flight_time_s"])


def test_a_flight_through_an_obstacle_margin_is_stopped_and_names_the_obstacle():
    # GIVEN a flight planned without an obstacle that sits on the path (a late keep-out zone)
    cfg = CompanionConfig()
    mission = load_mission(f"{MISSIONS}/paper-2d-two.yaml")
    plan = prepare_flight(mission, (0.0, 0.0, 0.0), cfg)
    on_path = plan.reference.at(plan.reference.s_handover_m + 3.0).position_m
    late = replace(mission, obstacles=(*mission.obstacles, Obstacle(on_path, 0.5)))
    ctrl = FlightController(late, plan, cfg)
    # WHEN the vehicle flies the planned path exactly (a perfect tracker)
    event = None
    for k in range(2000):
        s = k * 0.02 * plan.cruise_speed_m_s
        pt = plan.reference.at(s)
        v = tuple(plan.cruise_speed_m_s * x for x in pt.tangent)
        st = VehicleState((*pt.position_m, 10.0), (*v, 0.0), k * 0.02, k * 20)
        phase = State.ACCELERATING if s < plan.reference.s_handover_m else State.GUIDING
        res = ctrl.step(phase, k * 0.02, st)
        if res.event is not None and res.event is not Event.AT_SPEED:
            event = res
            break
    # THEN the monitor stops it before the obstacle (predicted clearance), naming obstacle 3
    assert event is not None and event.event is Event.CLEARANCE_BREACH
    assert "obstacle 3" in event.reason and event.setpoint.kind == "velocity"
    assert ctrl.summary_fields()["stop_reason"] == event.reason


def test_take_off_far_from_the_planned_start_is_a_phase_limit():
    # GIVEN a flight planned from the origin, and a vehicle whose position moved 3 m east while
    # climbing (an estimator settling after boot, wind)
    cfg = CompanionConfig()
    mission = load_mission(f"{MISSIONS}/paper-2d-two.yaml")
    ctrl = FlightController(mission, prepare_flight(mission, (0.0, 0.0, 0.0), cfg), cfg)
    ok = ctrl.step(State.TAKING_OFF, 0.0, VehicleState((0.5, 0.0, 4.0), (0.0, 0.0, 1.0), 0.0, 0))
    assert ok.event is None
    moved = VehicleState((3.0, 0.0, 5.0), (0.0, 0.0, 1.0), 1.0, 1000)
    res = ctrl.step(State.TAKING_OFF, 1.0, moved)
    # THEN the take-off stops at its distance limit with the reason, before any speed-up
    assert res.event is Event.PHASE_LIMIT and res.setpoint.kind == "velocity"
    assert res.reason.startswith("take-off: 3.00 m horizontally from the planned start")


def test_a_reported_velocity_inconsistent_with_the_positions_is_corrected():
    # GIVEN a vehicle flying north at 2 m/s along the speed-up line, whose autopilot reports
    # its velocity rotated 10 deg to the east (PX4 SIH's estimator did, against its own track)
    cfg = CompanionConfig()
    mission = load_mission(f"{MISSIONS}/paper-2d-two.yaml")
    plan = prepare_flight(mission, (0.0, 0.0, 0.0), cfg)
    ctrl = FlightController(mission, plan, cfg)
    rot = math.radians(10.0)
    reported = (2.0 * math.sin(rot), 2.0 * math.cos(rot), 0.0)
    res = None
    for k in range(120):  # 2.4 s at 50 Hz: 4.8 m, still on the 5.1 m speed-up line
        t = k * 0.02
        st = VehicleState((0.0, 2.0 * t, 10.0), reported, t, k * 20)
        res = ctrl.step(State.ACCELERATING, t, st)
        assert res.event is None
    # THEN the bias (reported - track), (0.35, -0.03) m/s east/north, is mostly learned (a
    # 1 s low-pass, 2 s after its first 0.4 s window)
    b = ctrl.velocity_bias_m_s
    assert 0.8 * 2.0 * math.sin(rot) < b[0] < 2.0 * math.sin(rot) + 0.01
    assert abs(b[1]) < 0.05
    # AND the velocity setpoint carries it back: the autopilot's estimate is asked for the
    # rotated velocity, so the true track stays on the line (NED: east is index 1)
    assert res.setpoint.kind == "pva"
    assert res.setpoint.velocity_ned[1] == pytest.approx(b[0], abs=0.05)
    assert ctrl.summary_fields()["max_velocity_bias_m_s"] > 0.3


def test_the_monitor_takes_every_one_of_its_bounds_from_the_config_file(tmp_path):
    # GIVEN a config file setting each of the flight monitor's bounds to an unusual value
    from dataclasses import fields

    from genex_companion.core.monitor import MonitorLimits
    from genex_companion.runtime.config import load_config

    values = {f.name: 0.25 + 0.125 * k for k, f in enumerate(fields(MonitorLimits))}
    f = tmp_path / "c.yaml"
    f.write_text("monitor:\n" + "".join(f"  {k}: {v}\n" for k, v in values.items()))
    cfg = load_config(f)
    # WHEN a controller is built from it
    plan = prepare_flight(load_mission(f"{MISSIONS}/paper-2d-two.yaml"), (0.0, 0.0, 0.0), cfg)
    ctrl = FlightController(load_mission(f"{MISSIONS}/paper-2d-two.yaml"), plan, cfg)
    # THEN the monitor holds exactly those bounds (no field copied by hand, none left behind)
    assert {k: getattr(ctrl.monitor.limits, k) for k in values} == values
    # AND the daemon's defaults stay its own (a path bound confirmed for 1.5 s)
    assert CompanionConfig().monitor.tracking_confirm_s == 1.5
    assert MonitorLimits().tracking_confirm_s == 0.0


def test_a_clearance_trip_in_reference_mode_stops_along_the_planned_path_then_holds():
    # GIVEN the flight of the late-obstacle test (an obstacle on the path the route was planned
    # without), in reference mode, and a vehicle that follows every setpoint exactly
    from genex_companion import frames

    cfg = CompanionConfig()
    assert cfg.tracking.setpoint_mode == "reference"
    mission = load_mission(f"{MISSIONS}/paper-2d-two.yaml")
    plan = prepare_flight(mission, (0.0, 0.0, 0.0), cfg)
    ref = plan.reference
    late = replace(mission, obstacles=(*mission.obstacles,
                                       Obstacle(ref.at(ref.s_handover_m + 3.0).position_m, 0.5)))
    ctrl = FlightController(late, plan, cfg)
    # the stop decelerates at most at the horizontal limit (harder than its usual 2.5 m/s² here:
    # the obstacle is on the path, the stop ends before it)
    decel = cfg.vehicle.max_accel_horizontal_m_s2
    dt, t = 0.02, 0.0
    state, stop, trip_speed, end = None, [], None, None
    for k in range(3000):
        t = k * dt
        if state is None or not stop:
            s = k * dt * plan.cruise_speed_m_s  # on the planned path at the cruise speed
            pt = ref.at(s)
            v = tuple(plan.cruise_speed_m_s * x for x in pt.tangent)
            state = VehicleState((*pt.position_m, 10.0), (*v, 0.0), t, k * 20)
        phase = State.ACCELERATING if ctrl.monitor.s_m < ref.s_handover_m else State.GUIDING
        res = ctrl.step(phase, t, state)
        if ctrl.record.stop_reason is not None and res.event is None:
            # WHEN the monitor has tripped: the vehicle flies the stop's setpoints exactly
            assert res.setpoint.kind == "pva"
            p_enu = frames.ned_to_enu_xyz(*res.setpoint.value_ned)
            v_enu = frames.ned_to_enu_xyz(*res.setpoint.velocity_ned)
            if not stop:
                trip_speed = state.speed_m_s
            stop.append((t, p_enu, math.hypot(*v_enu)))
            state = VehicleState(p_enu, v_enu, t, k * 20)
        elif res.event not in (None, Event.AT_SPEED):
            end = res
            break
    # THEN after the trip the setpoints lie on the planned path, clear of the obstacle ahead on
    # it, and slow down from the speed at the trip to rest
    assert stop and end is not None
    assert trip_speed == pytest.approx(plan.cruise_speed_m_s, rel=0.01)
    for _, p, _ in stop:
        assert ref.distance_m(p[:2]) < 1e-6
        assert clearance_m(p[:2], late.obstacles) > 0.0
    speeds = [v for _, _, v in stop]
    # (within the millimetres per second the velocity-bias observer adds back)
    assert all(b <= a + 1e-3 for a, b in itertools.pairwise(speeds))
    assert speeds[0] == pytest.approx(trip_speed, abs=decel * dt + 1e-6) and speeds[-1] < 0.01
    assert stop[-1][0] - stop[0][0] >= trip_speed / decel
    # AND the trip's event comes once at rest, with the velocity-zero hold and the obstacle
    assert end.event is Event.CLEARANCE_BREACH and end.setpoint.kind == "velocity"
    assert "obstacle 3" in end.reason and "stopped along the path" in end.reason
    assert ctrl.summary_fields()["stop_reason"] == end.reason
