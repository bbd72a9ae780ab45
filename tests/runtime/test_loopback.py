"""End to end over loopback: `genex-companion run` and `genex-sitl` as real processes.

Missions are judged by the vehicle's ground truth CSV, not by what the daemon believes. Faults
are injected the way they happen: a relay drops the vehicle's telemetry or forges some, a
second MAVLink client (a GCS) changes the mode or disarms, the vehicle is killed and restarted,
the daemon gets SIGTERM. Every process is stopped in the fixture's finally.
"""

from __future__ import annotations

import math
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from genex_companion import flightlog, frames
from genex_companion.mavlink.autopilot import Autopilot, set_mode_params
from genex_companion.mavlink.codec import MavCodec
from genex_companion.mission import load_mission
from tests.runtime.harness import Flight, Gcs, states, tlog_messages
from tools.loopback import LOW_MISSION, wait_for

pytestmark = pytest.mark.loopback

MISSIONS = "config/missions"
# Tolerances (docs/daemon.md): the vehicle follows acceleration with a ~0.17 s lag and the
# daemon sees it through 50 Hz telemetry; GENEX corrects the lag until the last tick, so the
# pass distance is a few centimetres; 0.5 m is the bound that still proves "reached" against a
# gate that is 1.2 m wide. Heading: 5 deg (the lag acting on the last turn rate).
MISS_TOLERANCE_M = 0.5
HEADING_TOLERANCE_DEG = 5.0


@pytest.fixture
def flight_factory(tmp_path):
    made: list[Flight] = []

    def make(autopilot: str, mission: str | None = None, name: str = "f") -> Flight:
        d = tmp_path / name
        d.mkdir()
        if mission is None:
            path = d / "mission.yaml"
            path.write_text(LOW_MISSION)
        else:
            path = f"{MISSIONS}/{mission}"
        f = Flight(d, autopilot, path)
        made.append(f)
        return f

    try:
        yield make
    finally:
        for f in made:
            f.close()


def _closest_approach(log: flightlog.FlightLog, mission) -> tuple[float, float, float]:
    """(miss distance, heading error deg, pitch error deg) at the truth's closest approach."""
    dim = mission.dim
    p = frames.ned_to_enu(log.position_ned_m)
    v = frames.ned_to_enu(log.velocity_ned_m_s)
    dest = np.asarray(mission.destination.position_m)
    d = np.linalg.norm(p[:, :dim] - dest, axis=1)
    k = int(np.argmin(d))
    fd = mission.destination.direction
    h_err = math.degrees(math.atan2(v[k, 1], v[k, 0]) - math.atan2(fd[1], fd[0]))
    h_err = (h_err + 180.0) % 360.0 - 180.0
    p_err = 0.0
    if dim == 3:
        p_err = math.degrees(
            math.atan2(v[k, 2], math.hypot(v[k, 0], v[k, 1]))
            - math.atan2(fd[2], math.hypot(fd[0], fd[1]))
        )
    return float(d[k]), h_err, p_err


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
@pytest.mark.parametrize("mission_name", ["paper-2d-two.yaml", "paper-3d-two.yaml"])
def test_daemon_flies_the_paper_mission_to_the_destination(flight_factory, autopilot, mission_name):
    # GIVEN the built-in vehicle (multirotor dynamics) and the daemon with engage auto
    f = flight_factory(autopilot, mission_name)
    f.start_vehicle()
    f.start_daemon()
    # WHEN the daemon flies the mission
    code = f.wait_exit(150)
    # THEN it exits 0 through the whole sequence
    assert code == 0, states(f.log)
    assert states(f.log) == [
        "planning",
        "waiting_engage",
        "engaging",
        "taking_off",
        "accelerating",
        "guiding",
        "braking",
        "complete",
    ]
    # AND by the vehicle's ground truth it passed the destination within tolerance, with the
    # final heading (and pitch), and never entered an obstacle
    mission = load_mission(f.mission)
    log = f.truth_log()
    miss, h_err, p_err = _closest_approach(log, mission)
    assert miss < MISS_TOLERANCE_M
    assert abs(h_err) < HEADING_TOLERANCE_DEG and abs(p_err) < HEADING_TOLERANCE_DEG
    assert flightlog.min_clearance_m(log, mission.obstacles, mission.dim) > 0.0
    # AND it ended holding in the flavor's hold mode, armed, in the air
    hold = "AUTO.LOITER" if autopilot == "px4" else "BRAKE"
    assert wait_for(lambda: f.truth_log().mode[-1] == hold, 3.0)  # the CSV is flushed ~1 Hz
    assert f.truth_log().armed[-1]
    s = f.summary()
    assert s["reached"] and s["saturated_ticks"] == 0
    assert s["telemetry_rejected"] == {} and s["guidance_errors"] == 0


def test_daemon_reaches_the_destination_with_sensor_noise(flight_factory):
    # GIVEN the built-in vehicle reporting 5 cm / 5 cm/s of noise (seeded), ground truth exact
    f = flight_factory("px4", "paper-2d-two.yaml")
    text = Path("config/vehicle.yaml").read_text()
    for old, new in (
        ("seed: null", "seed: 7"),
        ("position_std_m: 0.0", "position_std_m: 0.05"),
        ("velocity_std_m_s: 0.0", "velocity_std_m_s: 0.05"),
    ):
        assert old in text
        text = text.replace(old, new)
    (f.tmp / "noisy.yaml").write_text(text)
    f.extra_sitl = ["--config", str(f.tmp / "noisy.yaml")]
    f.start_vehicle()
    f.start_daemon()
    # WHEN flown  THEN the same tolerances hold by the ground truth (the terminal fade keeps the
    # 1/t_go² gain from turning the noise into saturation)
    assert f.wait_exit(150) == 0, states(f.log)
    mission = load_mission(f.mission)
    log = f.truth_log()
    miss, h_err, _ = _closest_approach(log, mission)
    assert miss < MISS_TOLERANCE_M and abs(h_err) < HEADING_TOLERANCE_DEG
    assert flightlog.min_clearance_m(log, mission.obstacles, 2) > 0.0


def _setpoints_after(msgs, index: int) -> list:
    return [m for m in msgs[index + 1 :] if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]


def test_sigterm_holds_stops_streaming_and_exits_0(flight_factory):
    # GIVEN a PX4 flight in GENEX guidance
    f = flight_factory("px4")
    f.start_vehicle()
    d = f.start_daemon()
    assert f.wait_state("guiding", 60), states(f.log)
    # WHEN the daemon gets SIGTERM
    d.send_signal(signal.SIGTERM)
    # THEN it exits 0, having asked for the hold mode, and streams nothing after that
    assert f.wait_exit(10) == 0
    assert states(f.log)[-1] == "stopped"
    msgs = tlog_messages(f.tlog)
    k = max(
        i
        for i, m in enumerate(msgs)
        if m.get_type() == "COMMAND_LONG" and m.command == 176 and m.get_srcComponent() == 191
    )
    assert msgs[k].param2 == 4 and msgs[k].param3 == 3  # AUTO.LOITER
    assert _setpoints_after(msgs, k) == []
    assert wait_for(lambda: f.truth_log().mode[-1] == "AUTO.LOITER", 3.0)


def test_mode_change_by_someone_else_stops_commanding_at_once(flight_factory):
    # GIVEN a PX4 flight in guidance and a GCS on a second link
    f = flight_factory("px4")
    f.start_vehicle(gcs=True)
    f.start_daemon()
    assert f.wait_state("guiding", 60)
    gcs = Gcs("px4", f.gcs_port)
    try:
        # WHEN the GCS switches the vehicle to POSCTL
        result = gcs.command(176, *set_mode_params(Autopilot.PX4, "POSCTL", armed=True)[:3])
        assert result == 0
        # THEN the daemon stops (exit 1) with the reason, and never takes the vehicle back
        assert f.wait_exit(10) == 1
    finally:
        gcs.close()
    s = f.summary()
    assert "mode changed to POSCTL by someone else" in s["reason"]
    msgs = tlog_messages(f.tlog)
    first = next(
        i
        for i, m in enumerate(msgs)
        if m.get_type() == "HEARTBEAT"
        and m.get_srcComponent() == 1
        and (m.custom_mode >> 16) & 0xFF == 3
    )
    # not one setpoint and no mode command after the vehicle said POSCTL
    assert _setpoints_after(msgs, first) == []
    assert not [m for m in msgs[first:] if m.get_type() == "COMMAND_LONG"]
    time.sleep(1.0)
    assert wait_for(lambda: f.truth_log().mode[-1] == "POSCTL", 3.0)


def test_stale_telemetry_makes_the_vehicle_hold(flight_factory):
    # GIVEN a PX4 flight through a relay, in guidance
    f = flight_factory("px4")
    f.start_vehicle(relay=True)
    f.start_daemon()
    assert f.wait_state("guiding", 60)
    # WHEN the vehicle's LOCAL_POSITION_NED stops reaching the daemon (heartbeats still do)
    f.relay.drop_position = True
    # THEN the daemon tells the vehicle to hold and exits 1 with the reason
    assert f.wait_exit(10) == 1
    s = f.summary()
    assert s["reason"].startswith("telemetry stale") and s["final_event"] == "telemetry_stale"
    assert wait_for(lambda: f.truth_log().mode[-1] == "AUTO.LOITER", 3.0)
    assert f.truth_log().armed[-1]
    assert f.relay.dropped > 0


def test_forged_nan_and_foreign_telemetry_is_rejected_and_the_flight_goes_on(flight_factory):
    # GIVEN a PX4 flight through a relay
    f = flight_factory("px4")
    f.start_vehicle(relay=True)
    f.start_daemon()
    assert f.wait_state("guiding", 60)
    other = MavCodec(2, 1)
    same = MavCodec(1, 1)
    vehicle = MavCodec(255, 190)
    # WHEN, for 2 s, NaN samples, another system's samples, jumps and junk reach the daemon
    t_end = time.monotonic() + 2.0
    n = 0
    while time.monotonic() < t_end:
        real = vehicle.decode(f.relay.last_position or b"")
        ms = real[0].time_boot_ms + 1 if real else 0
        f.relay.inject(other.encode(other.local_position_ned_encode(ms, 5, 5, -3, 0, 0, 0)))
        f.relay.inject(same.encode(same.local_position_ned_encode(ms, math.nan, 0, -3, 0, 0, 0)))
        if real:
            r = real[0]
            f.relay.inject(
                same.encode(
                    same.local_position_ned_encode(ms, r.x + 10.0, r.y, r.z, r.vx, r.vy, r.vz)
                )
            )
        f.relay.inject(os.urandom(40))
        n += 1
        time.sleep(0.05)
    # THEN the flight still completes, and every forged sample was counted
    assert f.wait_exit(90) == 0, states(f.log)
    s = f.summary()
    rej = s["telemetry_rejected"]
    # (a junk datagram ending in a frame start may swallow the next forged frame: >= 80 %)
    assert rej.get("foreign_source", 0) >= 0.8 * n and rej.get("not_finite", 0) >= 0.8 * n
    assert rej.get("position_jump", 0) >= 0.5 * n
    assert s["codec"]["rx_bad_data"] > 0
    mission = load_mission(f.mission)
    log = f.truth_log()
    assert flightlog.min_clearance_m(log, mission.obstacles, 2) > 0.0
    assert _closest_approach(log, mission)[0] < MISS_TOLERANCE_M


def test_disarm_by_someone_else_is_a_clean_stop(flight_factory):
    # GIVEN an ArduPilot flight and a GCS on the same TCP server
    f = flight_factory("ardupilot")
    f.start_vehicle(gcs=True)
    f.start_daemon()
    assert f.wait_state("guiding", 60)
    gcs = Gcs("ardupilot", f.gcs_port)
    try:
        # WHEN the GCS force-disarms in flight
        assert gcs.command(400, 0.0, 21196.0) == 0
        # THEN the daemon stops with the reason, exit 1
        assert f.wait_exit(10) == 1
    finally:
        gcs.close()
    assert f.summary()["final_event"] in ("disarmed", "mode_taken")
    assert "disarmed" in f.summary()["reason"] or "mode changed" in f.summary()["reason"]


def test_link_loss_reconnects_but_never_resumes_by_itself(flight_factory):
    # GIVEN an ArduPilot flight over TCP, in guidance
    f = flight_factory("ardupilot")
    f.start_vehicle()
    d = f.start_daemon()
    assert f.wait_state("guiding", 60)
    # WHEN the vehicle dies and a new one starts on the same port
    f.procs.procs["sitl"].kill()
    f.procs.procs["sitl"].wait()
    assert f.wait_state("link_lost", 10)
    time.sleep(1.5)
    f.start_vehicle(truth_name="truth2.csv")
    # THEN the daemon reconnects and waits for a new engagement (auto engages once per
    # process: the new vehicle, disarmed, waits for its pilot) ...
    lost = states(f.log).index("link_lost")
    assert wait_for(lambda: states(f.log)[lost:][-1:] == ["waiting_pilot"], 30), states(f.log)
    assert states(f.log)[lost:] == [
        "link_lost", "connecting", "planning", "waiting_engage", "waiting_pilot"
    ]  # fmt: skip
    time.sleep(4.0)
    # ... without arming, taking off or switching the new vehicle
    log2 = flightlog.read_truth_csv(f.tmp / "truth2.csv")
    assert not log2.armed.any() and set(log2.mode) == {"STABILIZE"}
    assert states(f.log)[-1] == "waiting_pilot"
    # AND SIGTERM still ends it cleanly
    d.send_signal(signal.SIGTERM)
    assert f.wait_exit(10) == 0


def test_refused_arming_is_a_clean_stop_with_the_autopilot_reason(flight_factory, tmp_path):
    # GIVEN a PX4 vehicle whose position estimate never becomes ready
    f = flight_factory("px4")
    f.extra_sitl = ["--ekf-ready", "600"]
    f.start_vehicle()
    cfg = tmp_path / "short.yaml"
    cfg.write_text("engage: {timeout_s: 3.0, arm_retry_period_s: 1.0}\n")
    f.start_daemon(extra=("--config", str(cfg)))
    # WHEN the daemon tries to arm  THEN it stops (exit 1) with the refusal and its text
    assert f.wait_exit(40) == 1
    s = f.summary()
    assert s["final_event"] == "command_rejected"
    assert "arming refused" in s["reason"] and "position" in s["reason"]
    assert not f.truth_log().armed.any()


def test_operator_engagement_waits_for_the_pilot_then_flies(flight_factory):
    # GIVEN the daemon in operator mode with a PX4 vehicle and a GCS
    f = flight_factory("px4")
    f.start_vehicle(gcs=True)
    d = f.start_daemon(engage="operator")
    assert f.wait_state("waiting_engage", 30)
    time.sleep(2.0)
    # THEN it neither arms nor switches by itself
    assert not f.truth_log().armed.any()
    gcs = Gcs("px4", f.gcs_port)
    try:
        # WHEN the pilot switches to OFFBOARD (accepted: the daemon streams a hold) and arms
        assert gcs.command(176, *set_mode_params(Autopilot.PX4, "OFFBOARD", armed=False)[:3]) == 0
        assert gcs.command(400, 1.0) == 0
        # THEN the daemon takes off and flies
        assert f.wait_state("accelerating", 30), states(f.log)
    finally:
        gcs.close()
    d.send_signal(signal.SIGTERM)
    assert f.wait_exit(10) == 0


def test_refuse_policy_exits_2_with_the_speed_that_fits_before_arming(flight_factory, tmp_path):
    # GIVEN the paper's 10 m/s mission and speed.policy: refuse
    f = flight_factory("px4")
    f.start_vehicle()
    cfg = tmp_path / "refuse.yaml"
    cfg.write_text("speed: {policy: refuse}\n")
    f.start_daemon(extra=("--config", str(cfg)))
    # WHEN the daemon plans from the vehicle's position  THEN it refuses (exit 2) with the number
    assert f.wait_exit(30) == 2
    s = f.summary()
    assert s["final_event"] == "plan_failed" and "does not fit" in s["reason"]
    assert "m/s" in s["reason"] and not f.truth_log().armed.any()
