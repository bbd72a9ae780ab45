"""The built-in vehicle's MAVLink protocol, codec pair in memory with an injected clock."""

from __future__ import annotations

import math
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from genex_companion.mavlink.autopilot import TYPE_MASK_ACCEL_ONLY, Autopilot, custom_mode_for
from genex_companion.mavlink.codec import MavCodec
from tests.sitl.harness import Pair

M = mavlink2
PX4, AP = Autopilot.PX4, Autopilot.ARDUPILOT


@pytest.mark.parametrize("ap", [PX4, AP])
def test_heartbeat_is_1hz_from_1_1_with_flavor_fields(ap):
    # GIVEN a vehicle  WHEN 5 s pass
    p = Pair(ap)
    p.run(5.0)
    hbs = p.received("HEARTBEAT")
    # THEN about 5 heartbeats, all from 1/1, quadrotor, the flavor's autopilot and mode
    assert 4 <= len(hbs) <= 6
    for hb in hbs:
        assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
        assert hb.type == M.MAV_TYPE_QUADROTOR
        assert hb.autopilot == ap.mav_autopilot
        assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert hb.mavlink_version == 3
    boot_mode = "AUTO.LOITER" if ap is PX4 else "STABILIZE"
    assert hbs[-1].custom_mode == custom_mode_for(ap, boot_mode)


def test_ardupilot_heartbeat_fields_per_state_match_the_trace():
    # GIVEN an ArduPilot vehicle booting  THEN BOOT with 89, then STANDBY with 81
    p = Pair(AP)
    p.run(1.05)
    first = p.last("HEARTBEAT")
    assert (first.custom_mode, first.base_mode, first.system_status) == (0, 89, M.MAV_STATE_BOOT)
    p.run(2.0)
    hb = p.last("HEARTBEAT")
    assert (hb.custom_mode, hb.base_mode, hb.system_status) == (0, 81, M.MAV_STATE_STANDBY)
    # WHEN switched to GUIDED  THEN an extra heartbeat at once: custom_mode 4, base_mode 89
    back = p.set_mode("GUIDED")
    assert back.result == M.MAV_RESULT_ACCEPTED
    extra = [m for m in p.received("HEARTBEAT", since=p.t) if m.custom_mode == 4]
    assert extra and extra[0].base_mode == 89
    # WHEN armed  THEN base_mode 217 at the next 1 Hz heartbeat (no extra one for arming)
    n = len(p.received("HEARTBEAT"))
    assert p.arm().result == M.MAV_RESULT_ACCEPTED
    assert len(p.received("HEARTBEAT")) == n
    p.run(1.0)
    assert p.last("HEARTBEAT").base_mode == 217


def test_px4_heartbeat_encodes_main_and_sub_mode():
    # GIVEN a PX4 vehicle in AUTO.LOITER  THEN custom_mode = (4 << 16) | (3 << 24)
    p = Pair(PX4)
    p.run(1.5)
    hb = p.last("HEARTBEAT")
    assert hb.custom_mode == 50593792
    assert hb.base_mode == 1 | 4 | 8 | 16  # CUSTOM_MODE, AUTO, GUIDED, STABILIZE
    # WHEN switched to POSCTL  THEN main mode 3, manual input flag
    assert p.set_mode("POSCTL").result == 0
    p.run(1.0)
    hb = p.last("HEARTBEAT")
    assert hb.custom_mode == 3 << 16
    assert hb.base_mode & M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED


def test_ardupilot_arming_needs_a_position_estimate_in_guided_not_in_stabilize():
    # GIVEN an ArduPilot vehicle before its EKF is ready (test config: 2 s), in GUIDED
    p = Pair(AP)
    p.run(1.2)
    assert p.set_mode("GUIDED").result == 0  # a disarmed switch is not refused (trace)
    # WHEN arming  THEN FAILED with the real STATUSTEXT, severity CRITICAL
    back = p.send(p.c.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    ack = next(m for m in back if m.get_type() == "COMMAND_ACK")
    assert ack.result == M.MAV_RESULT_FAILED
    texts = [m for m in back if m.get_type() == "STATUSTEXT"]
    assert texts[0].text == "Arm: Need Position Estimate" and texts[0].severity == 2
    # AND in STABILIZE the same moment arming is allowed
    assert p.set_mode("STABILIZE").result == 0
    assert p.arm().result == M.MAV_RESULT_ACCEPTED
    assert p.command(400, 0.0).result == M.MAV_RESULT_ACCEPTED
    # WHEN the EKF is ready  THEN GUIDED arms
    p.run(1.0)
    assert p.set_mode("GUIDED").result == 0
    assert p.arm().result == M.MAV_RESULT_ACCEPTED


def test_px4_refuses_arming_before_its_health_checks_pass():
    # GIVEN a PX4 vehicle 0.2 s after boot  WHEN arming  THEN TEMPORARILY_REJECTED
    p = Pair(PX4)
    p.run(0.2)
    assert p.arm().result == M.MAV_RESULT_TEMPORARILY_REJECTED
    # with PX4's text, 51 bytes: two STATUSTEXT chunks of one id (recording 1: "...firs", "t")
    first, second = p.received("STATUSTEXT")[-2:]
    assert (first.text, second.text) == ("Arming denied: Resolve system health failures firs", "t")
    assert first.id == second.id != 0 and (first.chunk_seq, second.chunk_seq) == (0, 1)
    assert first.severity == M.MAV_SEVERITY_CRITICAL
    p.run(1.5)
    assert p.arm().result == M.MAV_RESULT_ACCEPTED


@pytest.mark.parametrize("ap", [PX4, AP])
def test_disarm_in_flight_is_refused_unless_forced(ap):
    # GIVEN a flying vehicle
    p = Pair(ap)
    p.airborne(3.0)
    # WHEN disarm is asked  THEN refused, still armed
    ack = p.command(400, 0.0)
    assert ack.result != M.MAV_RESULT_ACCEPTED and p.vehicle.armed
    # WHEN forced (param2 21196)  THEN disarmed, and it falls
    assert p.command(400, 0.0, 21196.0).result == M.MAV_RESULT_ACCEPTED
    p.run(2.0)
    assert p.body.on_ground


@pytest.mark.parametrize("ap", [PX4, AP])
def test_unknown_commands_are_unsupported_and_interval_and_capabilities_answered(ap):
    p = Pair(ap)
    p.run(1.5)
    # GIVEN / WHEN an unknown command  THEN UNSUPPORTED
    assert p.command(31000).result == M.MAV_RESULT_UNSUPPORTED
    # WHEN AUTOPILOT_CAPABILITIES (520)  THEN ACCEPTED and AUTOPILOT_VERSION follows
    back = p.send(p.c.command_long_encode(1, 1, 520, 0, 1, 0, 0, 0, 0, 0, 0))
    assert [m.get_type() for m in back][:2] == ["COMMAND_ACK", "AUTOPILOT_VERSION"]
    av = back[1]
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    if ap is AP:
        assert av.flight_sw_version == 0x04070000 and av.capabilities == 0xFBEF
    # WHEN SET_MESSAGE_INTERVAL ATTITUDE at 10 Hz  THEN ACCEPTED and ~10 Hz arrive
    assert p.command(511, 30.0, 100000.0).result == M.MAV_RESULT_ACCEPTED
    t0 = p.t
    p.run(2.0)
    n = len(p.received("ATTITUDE", since=t0 + 0.01))
    assert 19 <= n <= 21


@pytest.mark.parametrize("ap", [PX4, AP])
@pytest.mark.parametrize("command", [511, 512])
@pytest.mark.parametrize("msg_id", [math.inf, -math.inf, 1e38, -5.0, 2.0**24, 60001.0])
def test_message_id_commands_with_absurd_ids_are_denied_not_left_unanswered(ap, command, msg_id):
    # GIVEN a vehicle and its streams
    p = Pair(ap)
    p.run(1.5)
    before = {mid: list(e) for mid, e in p.vehicle.streams[0].items()}
    # WHEN SET_MESSAGE_INTERVAL / REQUEST_MESSAGE names no possible message
    ack = p.command(command, msg_id, 100000.0)
    # THEN it is refused, not left unanswered (that makes MAVSDK retry, then time out): DENIED,
    # or FAILED for PX4's SET_MESSAGE_INTERVAL (recording 1: id 9999 -> FAILED)
    refused = M.MAV_RESULT_FAILED if (ap, command) == (PX4, 511) else M.MAV_RESULT_DENIED
    assert ack is not None and ack.result == refused
    # AND no stream was added or changed
    assert p.vehicle.streams[0] == before


def test_ardupilot_denies_odometry_streaming_with_the_real_text():
    p = Pair(AP)
    p.run(1.0)
    back = p.send(p.c.command_long_encode(1, 1, 511, 0, 331, 50000, 0, 0, 0, 0, 0))
    assert back[0].result == M.MAV_RESULT_DENIED
    assert back[1].text == "No ap_message for mavlink id (331)"


def test_px4_streams_position_without_being_asked_ardupilot_only_when_asked_and_ekf_ready():
    # GIVEN both flavors just booted  WHEN 3 s pass with nothing requested
    px4, ap = Pair(PX4), Pair(AP)
    px4.run(3.0)
    ap.run(3.0)
    # THEN PX4 streams LOCAL_POSITION_NED at ~30 Hz; ArduPilot sends none
    assert 80 <= len(px4.received("LOCAL_POSITION_NED")) <= 95
    assert ap.received("LOCAL_POSITION_NED") == []
    # WHEN ArduPilot is asked for 20 Hz (EKF ready at 2 s in the test config)
    assert ap.command(511, 32.0, 50000.0).result == 0
    t0 = ap.t
    ap.run(2.0)
    # THEN ~20 Hz
    assert 38 <= len(ap.received("LOCAL_POSITION_NED", since=t0 + 0.001)) <= 41


def test_ardupilot_local_position_waits_for_the_ekf():
    # GIVEN an ArduPilot vehicle asked for LOCAL_POSITION_NED at once
    p = Pair(AP)
    assert p.command(511, 32.0, 50000.0).result == 0
    p.run(1.9)
    # THEN nothing before the EKF is ready (2 s), then the stream
    assert p.received("LOCAL_POSITION_NED") == []
    p.run(1.0)
    assert len(p.received("LOCAL_POSITION_NED")) >= 15


def test_request_message_home_before_and_after_home_is_set():
    # GIVEN an ArduPilot vehicle before home is set
    p = Pair(AP)
    p.run(0.5)
    back = p.send(p.c.command_long_encode(1, 1, 512, 0, 242, 0, 0, 0, 0, 0, 0))
    # THEN ACCEPTED but no HOME_POSITION (trace)
    assert [m.get_type() for m in back] == ["COMMAND_ACK"] and back[0].result == 0
    p.run(2.0)
    back = p.send(p.c.command_long_encode(1, 1, 512, 0, 242, 0, 0, 0, 0, 0, 0))
    home = [m for m in back if m.get_type() == "HOME_POSITION"]
    assert home and home[0].latitude == round(p.vehicle.home[0] * 1e7)


@pytest.mark.parametrize("ap", [PX4, AP])
def test_odometry_on_request_where_supported(ap):
    p = Pair(ap)
    p.run(2.5)
    back = p.send(p.c.command_long_encode(1, 1, 512, 0, 331, 0, 0, 0, 0, 0, 0))
    if ap is PX4:
        assert back[0].result == 0 and back[1].get_type() == "ODOMETRY"
        assert back[1].frame_id == M.MAV_FRAME_LOCAL_NED
    else:
        assert back[0].result == M.MAV_RESULT_DENIED


def test_time_boot_ms_and_time_usec_share_one_clock():
    p = Pair(PX4)
    p.run(2.0)
    back = p.send(p.c.command_long_encode(1, 1, 512, 0, 331, 0, 0, 0, 0, 0, 0))
    odo = back[1]
    lpn = p.last("LOCAL_POSITION_NED")
    assert abs(odo.time_usec / 1000 - p.t * 1000) < 1.0
    assert abs(lpn.time_boot_ms - p.t * 1000) <= 40


# ------------------------------------------------------------------------ parameters
def test_ardupilot_param_read_by_name_and_unknown_name_gets_no_reply():
    p = Pair(AP)
    back = p.send(p.c.param_request_read_encode(1, 1, b"ANGLE_MAX", -1))
    assert len(back) == 1
    pv = back[0]
    assert (pv.param_id, pv.param_value, pv.param_type) == (
        "ANGLE_MAX",
        3000.0,
        M.MAV_PARAM_TYPE_INT16,
    )
    assert pv.param_index == 65535
    assert p.send(p.c.param_request_read_encode(1, 1, b"SYSID_THISMAV", -1)) == []


def test_param_set_changes_behaviour_guid_timeout():
    p = Pair(AP)
    back = p.send(p.c.param_set_encode(1, 1, b"GUID_TIMEOUT", 1.0, M.MAV_PARAM_TYPE_REAL32))
    assert back[0].param_value == 1.0
    assert p.vehicle.params["GUID_TIMEOUT"] == 1.0
    # unknown name: no reply, nothing changes
    assert p.send(p.c.param_set_encode(1, 1, b"NOPE_PARAM", 1.0, 9)) == []


def test_px4_param_list_uses_bytewise_int_encoding():
    p = Pair(PX4)
    back = p.send(p.c.param_request_list_encode(1, 1))
    names = [m.param_id for m in back]
    assert "COM_OF_LOSS_T" in names and "MPC_ACC_HOR_MAX" in names
    assert all(m.param_count == len(back) for m in back)
    assert sorted(m.param_index for m in back) == list(range(len(back)))
    act = next(m for m in back if m.param_id == "COM_OBL_RC_ACT")
    assert act.param_type == M.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", act.param_value))[0] == 0
    # WHEN COM_OF_LOSS_T is set  THEN the new value comes back
    back = p.send(p.c.param_set_encode(1, 1, b"COM_OF_LOSS_T", 0.5, M.MAV_PARAM_TYPE_REAL32))
    assert back[0].param_value == 0.5


# ------------------------------------------------------------------------ fence
def _fence_cfg():
    from dataclasses import replace

    from genex_sitl.config import FenceCircle
    from tests.sitl.harness import config

    return replace(
        config(),
        fence=(
            FenceCircle(47.3980, 8.5460, 12.5),
            FenceCircle(47.3990, 8.5470, 30.0, inclusion=True),
        ),
    )


@pytest.mark.parametrize("ap", [PX4, AP])
def test_fence_download_returns_the_preloaded_exclusion_circles(ap):
    p = Pair(ap, _fence_cfg())
    back = p.send(p.c.mission_request_list_encode(1, 1, M.MAV_MISSION_TYPE_FENCE))
    assert back[0].get_type() == "MISSION_COUNT" and back[0].count == 2
    assert back[0].mission_type == M.MAV_MISSION_TYPE_FENCE
    items = []
    for seq in range(2):
        r = p.send(p.c.mission_request_int_encode(1, 1, seq, M.MAV_MISSION_TYPE_FENCE))
        items.append(r[0])
    assert items[0].command == M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
    assert items[0].param1 == 12.5 and (items[0].x, items[0].y) == (473980000, 85460000)
    assert items[1].command == M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
    assert all(i.mission_type == M.MAV_MISSION_TYPE_FENCE for i in items)
    assert p.send(p.c.mission_ack_encode(1, 1, 0, M.MAV_MISSION_TYPE_FENCE)) == []
    # AND a sequence number past the end is refused
    r = p.send(p.c.mission_request_int_encode(1, 1, 5, M.MAV_MISSION_TYPE_FENCE))
    assert r[0].get_type() == "MISSION_ACK" and r[0].type == M.MAV_MISSION_INVALID_SEQUENCE


def _item(c, seq, command=M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, radius=8.0, lat=47.4, lon=8.5):
    return c.mission_item_int_encode(
        1,
        1,
        seq,
        M.MAV_FRAME_GLOBAL,
        command,
        0,
        0,
        radius,
        0,
        0,
        0,
        int(lat * 1e7),
        int(lon * 1e7),
        0,
        M.MAV_MISSION_TYPE_FENCE,
    )


def test_fence_upload_then_download_round_trips():
    p = Pair(AP)
    r = p.send(p.c.mission_count_encode(1, 1, 2, M.MAV_MISSION_TYPE_FENCE))
    assert r[0].get_type() == "MISSION_REQUEST_INT" and r[0].seq == 0
    r = p.send(_item(p.c, 0, radius=5.0))
    assert r[0].seq == 1
    r = p.send(_item(p.c, 1, radius=7.0, lat=47.41))
    assert r[0].get_type() == "MISSION_ACK" and r[0].type == M.MAV_MISSION_ACCEPTED
    assert [c.radius_m for c in p.vehicle.fence_circles()] == [5.0, 7.0]
    assert p.send(p.c.param_request_read_encode(1, 1, b"FENCE_TOTAL", -1))[0].param_value == 2


def test_fence_upload_with_a_bad_radius_or_command_is_refused_with_a_reason():
    p = Pair(AP)
    p.send(p.c.mission_count_encode(1, 1, 1, M.MAV_MISSION_TYPE_FENCE))
    r = p.send(_item(p.c, 0, radius=-1.0))
    assert r[0].type == M.MAV_MISSION_INVALID_PARAM1
    p.send(p.c.mission_count_encode(1, 1, 1, M.MAV_MISSION_TYPE_FENCE))
    r = p.send(_item(p.c, 0, command=M.MAV_CMD_NAV_WAYPOINT))
    assert r[0].type == M.MAV_MISSION_UNSUPPORTED
    assert p.vehicle.fence == []


def test_fence_upload_re_requests_a_missing_item_then_gives_up():
    p = Pair(PX4)
    p.send(p.c.mission_count_encode(1, 1, 2, M.MAV_MISSION_TYPE_FENCE))
    p.run(1.6)
    assert p.last("MISSION_REQUEST_INT").seq == 0
    p.run(8.0)
    assert p.last("MISSION_ACK").type == M.MAV_MISSION_OPERATION_CANCELLED


# ------------------------------------------------------------------------ signing, misc
def test_with_signing_unsigned_commands_and_setpoints_are_refused():
    key = bytes(range(32))
    # GIVEN a vehicle with a signing key and an unsigned companion
    p = Pair(PX4, signing_key=key)
    p.run(1.5)
    # WHEN it arms unsigned  THEN no ACK, still disarmed, counted
    assert p.arm() is None and not p.vehicle.armed
    assert p.rx[0].counters.rx_unsigned_refused >= 1
    # AND a companion with the key is obeyed
    q = Pair(PX4, signing_key=key, companion_key=key)
    q.run(1.5)
    assert q.arm().result == M.MAV_RESULT_ACCEPTED


def test_with_signing_unsigned_setpoints_are_refused_and_do_not_keep_offboard_alive():
    key = bytes(range(32))
    # GIVEN a signing vehicle flown into OFFBOARD by a companion with the key
    p = Pair(PX4, signing_key=key, companion_key=key)
    p.airborne(3.0)
    p.stream(1.5)
    assert p.set_mode("OFFBOARD").result == M.MAV_RESULT_ACCEPTED
    refused = p.rx[0].counters.rx_unsigned_refused
    # WHEN only unsigned setpoints (3 m/s^2 east) arrive for 1.5 s
    intruder = MavCodec(255, 190)

    def unsigned_setpoint(t: float) -> None:
        msg = intruder.set_position_target_local_ned_encode(
            int(t * 1000), 1, 1, 1, TYPE_MASK_ACCEL_ONLY, 0, 0, 0, 0, 0, 0, 0.0, 3.0, 0.0, 0, 0
        )
        p.send_bytes(intruder.encode(msg))

    p.run(1.5, every=unsigned_setpoint)
    # THEN each was refused, none moved the vehicle, and the loss failsafe fired (POSCTL)
    assert p.rx[0].counters.rx_unsigned_refused - refused >= 100
    assert abs(p.body.ve_m_s) < 0.05
    assert p.mode == "POSCTL" and p.vehicle.failsafe


def test_ping_and_timesync_are_answered():
    p = Pair(PX4)
    p.run(1.0)
    r = p.send(p.c.ping_encode(123456, 7, 0, 0))
    assert r[0].get_type() == "PING" and (r[0].seq, r[0].target_system) == (7, 255)
    r = p.send(p.c.timesync_encode(0, 42))
    assert r[0].ts1 == 42 and r[0].tc1 > 0


def test_nan_command_params_are_handled_like_px4_unused_params():
    p = Pair(PX4)
    p.run(1.5)
    nan = math.nan
    assert p.command(400, 1.0, nan, nan, nan, nan, nan, nan).result == 0
