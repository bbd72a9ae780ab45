"""Fault scenarios of the companion core, in memory against the built-in vehicle (no real time).

Each test pairs the sans-I/O core with genex_sitl's pure vehicle through the shared codec on an
injected clock (tests/runtime/pair.py): stale telemetry, a mode taken, a disarm, a landing,
a lost link, a refused command, an engagement timeout, a guidance exception, every signal in
every phase, a planner that never returns, lying telemetry and a tracked obstacle. What they
would wait for in real time (seconds of flight, timeouts) passes in simulated time.
"""

from __future__ import annotations

from dataclasses import replace

import pytest

from genex_companion.core.geometry import Obstacle
from genex_companion.mavlink.autopilot import POLICIES, Autopilot
from genex_companion.runtime.control import FlightController
from genex_companion.runtime.obstacles import TrackedObstacle
from genex_sitl.config import VehicleConfig
from tests.runtime.pair import CorePair, M, companion_config

FLAVORS = [Autopilot.PX4, Autopilot.ARDUPILOT]
ENGAGED = {"engaging", "taking_off", "accelerating", "guiding", "braking"}


def _hold(autopilot: Autopilot) -> str:
    return POLICIES[autopilot].hold_mode


def _position_msg(p: CorePair, north_m: float, east_m: float, down_m: float, boot_ms: int):
    """A LOCAL_POSITION_NED from the autopilot's ids (1/1), encoded by a vehicle-side codec."""
    msg = M.MAVLink_local_position_ned_message(boot_ms, north_m, east_m, down_m, 0.0, 0.0, 0.0)
    return p.v_tx.encode(msg)


@pytest.mark.parametrize("autopilot", FLAVORS)
def test_a_normal_flight_completes_and_ends_holding(autopilot):
    # GIVEN the core with engage auto and the built-in vehicle
    p = CorePair(autopilot)
    # WHEN the simulated time runs
    p.run(120.0)
    # THEN it flies the whole sequence, exits 0 with the destination reached, and the vehicle
    # holds in the flavor's hold mode, armed
    assert p.states() == [
        "planning",
        "waiting_engage",
        "engaging",
        "taking_off",
        "accelerating",
        "guiding",
        "braking",
        "complete",
    ]
    assert p.finished.exit_code == 0 and p.core.reached()
    assert p.vehicle.mode == _hold(autopilot) and p.vehicle.armed
    s = p.core.summary()
    assert s["saturated_ticks"] == 0 and s["telemetry_rejected"] == {}


@pytest.mark.parametrize("autopilot", FLAVORS)
def test_stale_telemetry_holds(autopilot):
    # GIVEN a flight in guidance  WHEN LOCAL_POSITION_NED stops reaching the core
    p = CorePair(autopilot)
    assert p.run_until_state("guiding", 60.0)
    p.drop_to_core.add("LOCAL_POSITION_NED")
    t = p.t
    p.run(3.0)
    # THEN after telemetry.stale_s it aborts with HOLD (exit 1) and the vehicle holds
    final = p.core.sup.final
    assert final.event.value == "telemetry_stale" and p.finished.exit_code == 1
    assert final.at_s - t <= p.cfg.telemetry.stale_s + 2 * p.period_s
    assert p.vehicle.mode == _hold(autopilot)
    assert p.setpoints_sent(since_s=final.at_s + 1e-9) == 0


@pytest.mark.parametrize("autopilot", FLAVORS)
def test_a_disarm_releases_the_vehicle(autopilot):
    # GIVEN a flight in guidance  WHEN the GCS force-disarms the vehicle
    p = CorePair(autopilot)
    assert p.run_until_state("guiding", 60.0)
    t = p.t
    p.gcs_command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 21196.0)
    p.run(3.0)
    # THEN the core stops commanding (exit 1): no mode command, no setpoint after it
    assert p.core.sup.final.event.value in ("disarmed", "mode_taken")
    assert p.finished.exit_code == 1
    assert p.commands_sent(since_s=t) == []


def test_a_silent_autopilot_is_a_lost_link_and_a_stream_link_is_reopened():
    # GIVEN the core waiting for the pilot  WHEN nothing arrives for longer than link_timeout_s
    p = CorePair(Autopilot.ARDUPILOT, cfg=companion_config("operator"))
    assert p.run_until_state("waiting_pilot", 20.0)
    t = p.t
    p.link_up = False
    assert p.run_until_state("link_lost", p.cfg.connection.link_timeout_s + 1.5)
    # THEN the link is declared lost after the timeout and the runner is asked to reopen it
    assert p.t - t >= p.cfg.connection.link_timeout_s
    assert p.reopen and "no HEARTBEAT" in p.reopen[0]


def test_a_landing_report_releases_the_vehicle():
    # GIVEN a PX4 flight in guidance  WHEN EXTENDED_SYS_STATE says the vehicle is on the ground
    p = CorePair(Autopilot.PX4)
    assert p.run_until_state("guiding", 60.0)
    t = p.t
    p.deliver(p.v_tx.encode(M.MAVLink_extended_sys_state_message(0, 1)))
    # THEN it aborts with RELEASE at once: nothing more is commanded
    assert p.core.sup.final.event.value == "landed" and p.finished.exit_code == 1
    p.run(1.0)
    assert p.commands_sent(since_s=t) == [] and p.setpoints_sent(since_s=t + 1e-9) == 0


@pytest.mark.parametrize("autopilot", FLAVORS)
def test_a_lost_link_reconnects_but_never_resumes(autopilot):
    # GIVEN a flight in guidance  WHEN the transport closes the link (TCP peer gone)
    p = CorePair(autopilot)
    assert p.run_until_state("guiding", 60.0)
    p.close_link()
    # THEN the core releases at once: nothing can be commanded over a lost link
    assert p.state == "link_lost" and p.core.sup.history[-1].action.value == "release"
    p.run(2.0)
    # WHEN the link comes back
    p.link_up = True
    p.run(15.0)
    # THEN the core re-plans and waits for a new engagement: never back into an engaged state
    after = p.states()[p.states().index("link_lost") :]
    assert after[:3] == ["link_lost", "connecting", "planning"]
    assert not ENGAGED & set(after) and p.finished is None
    assert p.state in ("waiting_engage", "waiting_pilot")


def test_refused_arming_ends_with_the_autopilot_reason():
    # GIVEN a PX4 vehicle whose position estimate never becomes ready
    vcfg = VehicleConfig()
    vcfg = replace(vcfg, px4=replace(vcfg.px4, ekf_ready_s=600.0, attitude_ready_s=0.5))
    cfg = companion_config(engage={"timeout_s": 5.0, "arm_retry_period_s": 1.0})
    p = CorePair(Autopilot.PX4, cfg=cfg, vehicle_cfg=vcfg)
    # WHEN the core tries to arm
    p.run(30.0)
    # THEN it stops (exit 1) with the refusal and the autopilot's text; never armed
    final = p.core.sup.final
    assert final.event.value == "command_rejected" and p.finished.exit_code == 1
    assert "arming refused" in final.reason and "position" in final.reason.lower()
    assert not p.vehicle.armed
    # AND each refusal already names the text the autopilot sent just after its ACK
    refusals = p.events("arm_refused")
    assert refusals and all("position" in r.fields["reason"].lower() for r in refusals)


def test_a_command_never_acknowledged_is_rejected_after_its_retries():
    # GIVEN an ArduPilot vehicle whose COMMAND_ACKs never reach the core
    p = CorePair(Autopilot.ARDUPILOT)
    p.drop_to_core.add("COMMAND_ACK")
    # WHEN the core engages
    p.run(30.0)
    # THEN the mode command is sent 1 + command_retries times, then the run stops (HOLD)
    final = p.core.sup.final
    assert final.event.value == "command_rejected"
    assert "no COMMAND_ACK after 4 attempts" in final.reason
    assert p.commands_sent().count(176) >= 4


def test_a_climb_past_its_time_limit_is_an_engage_timeout():
    # GIVEN a take-off limit shorter than the climb
    cfg = companion_config(takeoff={"timeout_s": 1.0})
    p = CorePair(Autopilot.PX4, cfg=cfg)
    # WHEN it takes off  THEN it holds after takeoff.timeout_s (exit 1)
    p.run(30.0)
    final = p.core.sup.final
    assert final.event.value == "engage_timeout" and "taking_off" in final.reason
    assert p.finished.exit_code == 1 and p.vehicle.mode == "AUTO.LOITER"


def test_an_exception_in_guidance_holds_and_stops_streaming(monkeypatch):
    # GIVEN guidance that raises on its 25th GENEX tick
    calls = {"n": 0}
    real = FlightController._ref_guide  # the GENEX phase of the default reference mode

    def faulty(self, now_s, state):
        calls["n"] += 1
        if calls["n"] == 25:
            raise ZeroDivisionError("injected fault")
        return real(self, now_s, state)

    monkeypatch.setattr(FlightController, "_ref_guide", faulty)
    p = CorePair(Autopilot.PX4)
    # WHEN it flies
    p.run(60.0)
    # THEN it stops with exit 1, the exception logged with its traceback, the hold asked for
    final = p.core.sup.final
    assert final.event.value == "guidance_error" and "injected fault" in final.reason
    err = p.events("guidance_error")[0]
    assert "ZeroDivisionError" in err.fields["exception"] and err.level == "error"
    assert p.vehicle.mode == "AUTO.LOITER"
    assert p.setpoints_sent(since_s=final.at_s + 1e-9) == 0


SIGNALS = ["SIGTERM", "SIGINT", "SIGHUP", "SIGQUIT"]


def _pair_in(phase: str, autopilot: Autopilot) -> CorePair:
    engage = "operator" if phase in ("waiting_engage", "waiting_pilot") else "auto"
    p = CorePair(autopilot, cfg=companion_config(engage), hold_planning=phase == "planning")
    if phase == "connecting":
        p.link_up = False
        p.run(1.0)
    elif phase == "link_lost":
        assert p.run_until_state("guiding", 60.0)
        p.close_link()
    else:
        assert p.run_until_state(phase, 60.0), p.states()
    assert p.state == phase
    return p


@pytest.mark.parametrize("signal_name", SIGNALS)
@pytest.mark.parametrize(
    "phase",
    ["connecting", "planning", "waiting_engage", "engaging", "taking_off", "guiding", "link_lost"],
)
def test_every_signal_in_every_phase_ends_in_the_same_stop(phase, signal_name):
    # GIVEN the core in `phase`
    p = _pair_in(phase, Autopilot.PX4)
    # WHEN the signal arrives
    p.signal(signal_name)
    p.run(3.0)
    # THEN it stops (exit 0) with the signal as the reason; a commanded vehicle is held;
    # a running planning job is cancelled
    final = p.core.sup.final
    assert final.target.value == "stopped" and final.reason == f"{signal_name} received"
    assert p.finished is not None and p.finished.exit_code == 0
    if phase in ENGAGED:
        assert final.action.value == "hold" and p.vehicle.mode == "AUTO.LOITER"
    else:
        assert final.action.value == "release"
    if phase == "planning":
        assert p.cancelled == [p.held_jobs[0].job_id]


def test_a_planner_that_never_returns_ends_at_the_planning_deadline():
    # GIVEN a planning deadline of 2 s and a planner that never answers
    cfg = companion_config(planning={"timeout_s": 2.0})
    p = CorePair(Autopilot.PX4, cfg=cfg, hold_planning=True)
    assert p.run_until_state("planning", 10.0)
    t = p.t
    # WHEN the time passes
    p.run(5.0)
    # THEN the job is cancelled at the deadline and the run ends with exit 1 (may be retried:
    # not 2, the mission itself is fine), nothing armed
    final = p.core.sup.final
    assert final.event.value == "plan_timeout" and p.finished.exit_code == 1
    assert 2.0 <= final.at_s - t <= 2.0 + 2 * p.period_s
    assert p.cancelled == [p.held_jobs[0].job_id]
    assert not p.vehicle.armed
    # AND a late answer is ignored
    p.release_planning()
    assert p.core.sup.state.value == "aborted"


@pytest.mark.parametrize(
    ("north_m", "why"),
    [(1e30, "outside the mission's area"), (300.0, "outside the mission's area")],
)
def test_implausible_first_samples_never_start_a_plan(north_m, why):
    # GIVEN the vehicle's own telemetry replaced by samples far outside the mission's area
    # (a forged 1e30, or 300 m off)
    cfg = companion_config(telemetry={"trust_timeout_s": 3.0})
    p = CorePair(Autopilot.PX4, cfg=cfg)
    p.drop_to_core.add("LOCAL_POSITION_NED")
    # WHEN they keep arriving at 50 Hz
    for k in range(400):
        p.deliver(_position_msg(p, north_m + 0.01 * k, 0.0, -1.0, 1000 + 20 * k))
        if p.run(0.02):
            break
    # THEN no plan is ever started; the operator is told why at once, and after
    # trust_timeout_s the run ends with exit 1
    assert "planning" not in p.states()
    (said,) = p.events("telemetry_untrusted")
    assert why in said.fields["reason"] and said.level == "warning"
    final = p.core.sup.final
    assert final.event.value == "telemetry_implausible" and p.finished.exit_code == 1
    assert why in final.reason
    assert p.core.filter.rejected["outside_area"] > 100


def test_first_samples_that_disagree_are_never_trusted():
    # GIVEN samples alternating between two places 5 m apart (two sources, or a lie)
    p = CorePair(Autopilot.PX4)
    p.drop_to_core.add("LOCAL_POSITION_NED")
    for k in range(100):
        p.deliver(_position_msg(p, 5.0 * (k % 2), 0.0, 0.0, 1000 + 20 * k))
        p.run(0.02)
    # THEN nothing is trusted and no plan starts
    assert p.core.filter.last is None and p.state == "connecting"
    assert p.core.filter.rejected["inconsistent_start"] >= 90


def test_a_sample_dated_an_hour_later_cannot_stretch_the_jump_bound():
    # GIVEN a flight in guidance
    p = CorePair(Autopilot.PX4)
    assert p.run_until_state("guiding", 60.0)
    last = p.core.filter.last
    north, east, up = last.position_m[1], last.position_m[0], last.position_m[2]
    # WHEN a sample 30 m off (inside the area), dated one hour after the last, arrives: by the
    # sender's clock an hour explains any jump
    p.deliver(_position_msg(p, north + 30.0, east, -up, last.time_boot_ms + 3_600_000))
    # THEN it is rejected as a jump (judged on its arrival time) and the flight goes on to
    # complete on the real samples
    assert p.core.filter.rejected["position_jump"] == 1
    p.run(60.0)
    assert p.finished is not None and p.finished.exit_code == 0, p.core.sup.final


def test_a_tracked_obstacle_within_the_margin_holds():
    # GIVEN a flight in guidance
    p = CorePair(Autopilot.PX4)
    assert p.run_until_state("guiding", 60.0)
    src = p.core.obstacles
    x, y, _ = p.core.filter.last.position_m
    # WHEN a stale track (older than max_age_s) sits on the vehicle  THEN it is dropped
    src.update(TrackedObstacle("adsb:old", Obstacle((x, y), 1.0), (0.0, 0.0), p.t - 5.0))
    p.run(0.1)
    assert p.state == "guiding" and src.dropped_stale == 1
    # WHEN a fresh track (1 m radius) sits 1.5 m ahead of the vehicle
    vx, vy, _ = p.core.filter.last.velocity_m_s
    speed = (vx * vx + vy * vy) ** 0.5
    ahead = (x + 1.5 * vx / speed, y + 1.5 * vy / speed)
    src.update(TrackedObstacle("adsb:1", Obstacle(ahead, 1.0), (0.0, 0.0), p.t))
    p.run(0.5)
    # THEN the core holds (exit 1) naming the obstacle's distance
    final = p.core.sup.final
    assert final.event.value == "obstacle_near" and "tracked obstacle" in final.reason
    assert p.vehicle.mode == "AUTO.LOITER"
