"""The per-tick flight logic, flown in memory against a lagged point mass (no sockets)."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from genex_companion.core.geometry import clearance_m
from genex_companion.mission import load_mission
from genex_companion.runtime.config import CompanionConfig
from genex_companion.runtime.control import FlightController, Setpoint, saturate
from genex_companion.runtime.flightplan import prepare_flight
from genex_companion.runtime.statemachine import Event, State
from genex_companion.runtime.telemetry import VehicleState

MISSIONS = "config/missions"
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
    cfg = CompanionConfig()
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
    cfg = CompanionConfig()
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
    cfg = CompanionConfig()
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
