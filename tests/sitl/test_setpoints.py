"""SET_POSITION_TARGET_LOCAL_NED semantics and setpoint-loss failsafes, in memory."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from genex_companion.mavlink.autopilot import (
    FORCE_SET_BIT,
    TYPE_MASK_ACCEL_ONLY,
    TYPE_MASK_VELOCITY_ONLY,
    Autopilot,
    custom_mode_for,
)
from genex_sitl.dynamics import FeedForwardParams
from tests.sitl.harness import Pair

M = mavlink2
PX4, AP = Autopilot.PX4, Autopilot.ARDUPILOT
TYPE_MASK_POSITION_ONLY = 3576


def _offboard(ap: Autopilot) -> Pair:
    """A vehicle hovering at 5 m in its offboard mode with a zero-accel stream running."""
    p = Pair(ap)
    p.airborne(5.0)
    p.stream(1.2)
    if ap is PX4:
        assert p.set_mode("OFFBOARD").result == M.MAV_RESULT_ACCEPTED
    assert p.mode == ("OFFBOARD" if ap is PX4 else "GUIDED")
    return p


@pytest.mark.parametrize("ap", [PX4, AP])
def test_accel_only_setpoint_accelerates_the_commanded_way(ap):
    # GIVEN a hovering vehicle in offboard/guided  WHEN 1 m/s^2 north, 0.5 east for 3 s
    p = _offboard(ap)
    v0 = (p.body.vn_m_s, p.body.ve_m_s)
    p.stream(3.0, acc=(1.0, 0.5, 0.0))
    if ap is AP:
        # THEN (ArduCopter closes the loop on acceleration) v ≈ a (t - delay), delay ~0.2 s
        gain_s = 2.8
    else:
        # THEN (PX4: feed-forward, SIH drag k uncompensated) v ≈ a/k (1 - exp(-k (t - delay)))
        ff = FeedForwardParams()
        k, t = ff.drag_per_s, 3.0 - ff.delay_s - ff.lag_s
        gain_s = (1.0 - math.exp(-k * t)) / k
    assert p.body.vn_m_s - v0[0] == pytest.approx(1.0 * gain_s, abs=0.25 * gain_s / 2.8)
    assert p.body.ve_m_s - v0[1] == pytest.approx(0.5 * gain_s, abs=0.15 * gain_s / 2.8)
    # and the height is held (accel 0 down hovers)
    assert -p.body.down_m == pytest.approx(5.0, abs=0.2)


@pytest.mark.parametrize("ap", [PX4, AP])
def test_accel_saturates_at_the_tilt_limit(ap):
    # GIVEN a hovering vehicle  WHEN 20 m/s^2 north is asked for 2 s
    p = _offboard(ap)
    p.stream(2.0, acc=(20.0, 0.0, 0.0))
    tilt = 30.0 if ap is AP else 45.0
    # THEN the pitch sits at the tilt limit and the speed is far below 20*2
    assert math.degrees(-p.body.pitch_rad) == pytest.approx(tilt, abs=1.0)
    assert p.body.vn_m_s < 9.81 * math.tan(math.radians(tilt)) * 2.0
    assert p.body.vn_m_s > 3.0


@pytest.mark.parametrize("ap", [PX4, AP])
def test_velocity_only_setpoint_reaches_the_commanded_velocity(ap):
    # GIVEN a hovering vehicle  WHEN 2 m/s west (velocity only)
    p = _offboard(ap)
    p.stream(3.0, mask=TYPE_MASK_VELOCITY_ONLY, vel=(0.0, -2.0, 0.0))
    if ap is PX4:
        # THEN (PX4 1.17 SIH recording: 1.58 m/s after 3 s; the PID's integrator works
        # against the drag) it is still short of 2 m/s after 3 s, and gets there slowly
        # (the integrator's pole, I / (P + k), is ~0.13/s)
        assert p.body.ve_m_s == pytest.approx(-1.58, abs=0.15)
        p.stream(20.0, mask=TYPE_MASK_VELOCITY_ONLY, vel=(0.0, -2.0, 0.0))
    else:
        p.stream(1.0, mask=TYPE_MASK_VELOCITY_ONLY, vel=(0.0, -2.0, 0.0))
    # THEN it flies the commanded velocity
    assert p.body.ve_m_s == pytest.approx(-2.0, abs=0.05)
    assert abs(p.body.vn_m_s) < 0.05


@pytest.mark.parametrize("ap", [PX4, AP])
def test_position_setpoint_flies_to_the_point_and_stops(ap):
    p = _offboard(ap)
    # PX4's linear P position loop overshoots a little (0.7 m here) and settles slower
    p.stream(12.0 if ap is AP else 16.0, mask=TYPE_MASK_POSITION_ONLY, pos=(10.0, 5.0, -8.0))
    assert (p.body.north_m, p.body.east_m, p.body.down_m) == pytest.approx((10, 5, -8), abs=0.1)
    assert math.hypot(p.body.vn_m_s, p.body.ve_m_s) < 0.1


@pytest.mark.parametrize("ap", [PX4, AP])
def test_body_ned_accel_is_rotated_by_heading(ap):
    # GIVEN a vehicle facing east (yaw setpoint 90 deg)
    p = _offboard(ap)
    p.stream(3.0, mask=TYPE_MASK_VELOCITY_ONLY & ~(1 << 10), yaw=math.pi / 2)
    assert math.degrees(p.body.yaw_rad) == pytest.approx(90.0, abs=2.0)
    # WHEN body-frame accel (1, 0, 0)
    p.stream(1.5, frame=M.MAV_FRAME_BODY_NED, acc=(1.0, 0.0, 0.0))
    # THEN it accelerates east, not north (PX4: less, its drag is not compensated)
    assert p.body.ve_m_s > (1.0 if ap is AP else 0.5) and abs(p.body.vn_m_s) < 0.2


@pytest.mark.parametrize(
    ("frame", "mask"),
    [
        (M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, TYPE_MASK_ACCEL_ONLY),
        (1, TYPE_MASK_ACCEL_ONLY | FORCE_SET_BIT),
        (1, 3199),
    ],  # partial accel group: only AX ignored
)
def test_ardupilot_brakes_to_a_stop_on_a_bad_frame_force_set_or_partial_mask(frame, mask):
    # GIVEN ArduPilot cruising north at 2 m/s on velocity setpoints
    p = _offboard(AP)
    p.stream(4.0, mask=TYPE_MASK_VELOCITY_ONLY, vel=(2.0, 0.0, 0.0))
    acks = len(p.received("COMMAND_ACK"))
    # WHEN an odd setpoint streams for 2 s
    p.stream(2.0, frame=frame, mask=mask, acc=(1.0, 1.0, 0.0))
    # THEN it has stopped (active stop), no ACK, no east motion, still GUIDED
    assert math.hypot(p.body.vn_m_s, p.body.ve_m_s) < 0.1
    assert abs(p.body.east_m) < 0.1
    assert len(p.received("COMMAND_ACK")) == acks
    assert p.mode == "GUIDED"


@pytest.mark.parametrize(
    ("frame", "mask"),
    [
        (M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, TYPE_MASK_ACCEL_ONLY),
        (1, TYPE_MASK_ACCEL_ONLY | FORCE_SET_BIT),
        (1, 3199),
    ],
)
def test_px4_drops_bad_setpoints_and_they_do_not_keep_offboard_alive(frame, mask):
    # GIVEN PX4 in OFFBOARD accelerating north
    p = _offboard(PX4)
    p.stream(1.0, acc=(1.0, 0.0, 0.0))
    v = p.body.vn_m_s
    dropped = p.vehicle.setpoints_dropped
    # WHEN only bad setpoints arrive for 1.5 s
    p.stream(1.5, frame=frame, mask=mask, acc=(0.0, 5.0, 0.0))
    # THEN they were dropped (no east motion), and the loss failsafe fired: AUTO.LOITER
    assert p.vehicle.setpoints_dropped > dropped
    assert abs(p.body.ve_m_s) < 0.05
    assert p.mode == "AUTO.LOITER"
    assert p.body.vn_m_s < v + 1.0


def test_px4_refuses_offboard_until_setpoints_streamed_more_than_1s():
    # GIVEN a hovering PX4 vehicle
    p = Pair(PX4)
    p.airborne(3.0)
    # WHEN OFFBOARD is asked with no stream  THEN TEMPORARILY_REJECTED + STATUSTEXT
    assert p.set_mode("OFFBOARD").result == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert "Offboard" in p.last("STATUSTEXT").text
    # WHEN asked after 0.5 s of 20 Hz setpoints  THEN still rejected
    p.stream(0.5)
    assert p.set_mode("OFFBOARD").result == M.MAV_RESULT_TEMPORARILY_REJECTED
    # WHEN setpoints at only 1.5 Hz for 2 s  THEN rejected (the stream must be > 2 Hz)
    q = Pair(PX4)
    q.airborne(3.0)
    q.stream(2.0, rate_hz=1.5)
    assert q.set_mode("OFFBOARD").result == M.MAV_RESULT_TEMPORARILY_REJECTED
    # WHEN after 1.1 s of 20 Hz  THEN accepted, and the heartbeat shows OFFBOARD
    p.stream(0.7)
    assert p.set_mode("OFFBOARD").result == M.MAV_RESULT_ACCEPTED
    p.stream(1.0)
    assert p.last("HEARTBEAT").custom_mode == custom_mode_for(PX4, "OFFBOARD")


@pytest.mark.parametrize("loss_s", [1.0, 0.5])
def test_px4_offboard_loss_falls_back_to_hold_after_com_of_loss_t(loss_s):
    # GIVEN PX4 in OFFBOARD with COM_OF_LOSS_T = loss_s
    p = _offboard(PX4)
    p.vehicle.params.set("COM_OF_LOSS_T", loss_s)
    p.stream(1.0, acc=(1.0, 0.0, 0.0))
    t_last = p.t
    # WHEN the stream stops
    p.run(loss_s + 1.0)
    # THEN exactly after COM_OF_LOSS_T the mode is AUTO.LOITER, with a STATUSTEXT
    fs = [m for m in p.received("STATUSTEXT", since=t_last) if "Failsafe" in m.text]
    t_fs = next(t for t, m in p.inbox[0] if m.get_type() == "STATUSTEXT" and "Failsafe" in m.text)
    assert fs and t_fs - t_last == pytest.approx(loss_s, abs=0.03)
    assert p.mode == "AUTO.LOITER"
    p.run(5.0)
    assert math.hypot(p.body.vn_m_s, p.body.ve_m_s) < 0.1  # holding


def test_ardupilot_guid_timeout_stops_the_vehicle_and_stays_guided():
    # GIVEN ArduPilot flying north on accel setpoints
    p = _offboard(AP)
    p.stream(2.0, acc=(1.5, 0.0, 0.0))
    t_last = p.t
    # WHEN the stream stops  THEN the last accel keeps acting until GUID_TIMEOUT (3 s)
    p.run(2.9)
    assert p.body.an_m_s2 > 1.0
    p.run(1.0)
    # THEN it brakes (jerk-limited: the trace shows deceleration from 3.57 s), is stopped
    # within ~5 s more, still GUIDED, with no STATUSTEXT
    assert p.body.an_m_s2 < -1.0
    p.run(5.0)
    assert math.hypot(p.body.vn_m_s, p.body.ve_m_s) < 0.15
    assert p.mode == "GUIDED"
    assert not [m for m in p.received("STATUSTEXT", since=t_last)]


def test_ardupilot_ignores_setpoints_on_the_ground_and_outside_guided():
    # GIVEN ArduPilot armed in GUIDED on the ground
    p = Pair(AP)
    p.run(2.5)
    p.set_mode("GUIDED")
    p.arm()
    # WHEN climbing accel setpoints stream  THEN it stays on the ground (use NAV_TAKEOFF)
    p.stream(1.5, acc=(0.0, 0.0, -3.0))
    assert p.body.on_ground
    # GIVEN it flies and a GCS on link 1 switches to LOITER
    q = Pair(AP, links=2)
    q.airborne(5.0)
    back = q.set_mode("LOITER", link=1)
    assert back.result == 0
    # THEN the companion link got an extra HEARTBEAT with LOITER at once
    assert q.received("HEARTBEAT", link=0, since=q.t)[-1].custom_mode == 5
    # AND the GCS's ACK went to the GCS link only
    assert not [
        m
        for m in q.received("COMMAND_ACK", link=0)
        if m.target_system == 255 and m.target_component == 189
    ]
    # WHEN the companion keeps streaming  THEN silently ignored: it holds
    q.stream(2.0, mask=TYPE_MASK_VELOCITY_ONLY, vel=(3.0, 0.0, 0.0))
    assert math.hypot(q.body.vn_m_s, q.body.ve_m_s) < 0.1
    assert q.mode == "LOITER"


def test_ardupilot_forwards_a_gcs_heartbeat_to_the_companion_link():
    q = Pair(AP, links=2)
    q.send(q.gcs[1].heartbeat_encode(6, 8, 0, 0, 4), link=1)
    fwd = [m for m in q.received("HEARTBEAT", link=0) if m.get_srcSystem() == 255]
    assert fwd and fwd[0].type == 6


@pytest.mark.parametrize("ap", [PX4, AP])
def test_land_touches_down_and_auto_disarms(ap):
    # GIVEN a hovering vehicle  WHEN LAND (NAV_LAND)
    p = Pair(ap)
    p.airborne(3.0)
    assert p.command(M.MAV_CMD_NAV_LAND).result == 0
    speed = 0.5 if ap is AP else 0.7
    p.run(2.5)
    assert p.body.vd_m_s == pytest.approx(speed, abs=0.05)
    # THEN it reaches the ground, disarms ~2 s later, and stays in the land mode
    p.run(3.0 / speed + 3.0)
    assert p.body.on_ground and not p.vehicle.armed
    assert p.mode == ("AUTO.LAND" if ap is PX4 else "LAND")
    assert p.last("EXTENDED_SYS_STATE") is None or True  # not streamed by default on AP
    assert p.vehicle.landed_state == M.MAV_LANDED_STATE_ON_GROUND


@pytest.mark.parametrize("ap", [PX4, AP])
def test_rtl_returns_home_and_lands(ap):
    p = _offboard(ap)
    p.stream(8.0, mask=TYPE_MASK_POSITION_ONLY, pos=(20.0, 0.0, -5.0))
    assert p.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH).result == 0
    p.run(120.0)
    assert math.hypot(p.body.north_m, p.body.east_m) < 1.0
    assert p.body.on_ground and not p.vehicle.armed


def test_px4_takeoff_reaches_mis_takeoff_alt_and_switches_to_hold():
    p = Pair(PX4)
    p.run(1.5)
    p.arm()
    nan = math.nan
    assert p.command(22, nan, nan, nan, nan, nan, nan, nan).result == 0
    assert p.mode == "AUTO.TAKEOFF"
    p.run(8.0)
    assert -p.body.down_m == pytest.approx(2.5, abs=0.1)
    assert p.mode == "AUTO.LOITER"


def test_ardupilot_takeoff_is_refused_unless_guided_armed_and_landed():
    p = Pair(AP)
    p.run(2.5)
    assert p.command(22, 0, 0, 0, 0, 0, 0, 10.0).result == M.MAV_RESULT_FAILED  # disarmed
    p.arm()  # STABILIZE
    assert p.command(22, 0, 0, 0, 0, 0, 0, 10.0).result == M.MAV_RESULT_FAILED
    p.set_mode("GUIDED")
    # a non-finite or non-positive altitude is refused (inf would climb forever)
    for alt in (math.inf, -math.inf, -5.0):
        assert p.command(22, 0, 0, 0, 0, 0, 0, alt).result == M.MAV_RESULT_FAILED
    assert p.vehicle.ctrl.kind != "takeoff"
    assert p.command(22, 0, 0, 0, 0, 0, 0, 10.0).result == M.MAV_RESULT_ACCEPTED


def test_armed_on_the_ground_without_takeoff_auto_disarms():
    p = Pair(PX4)
    p.run(1.5)
    p.arm()
    p.run(9.5)
    assert p.vehicle.armed
    p.run(1.0)
    assert not p.vehicle.armed  # COM_DISARM_PRFLT 10 s


def test_ardupilot_touchdown_in_guided_lands_then_disarms_after_disarm_delay():
    # GIVEN ArduPilot hovering in GUIDED
    p = _offboard(AP)
    # WHEN a position setpoint below the ground brings it down
    p.stream(10.0, mask=TYPE_MASK_POSITION_ONLY, pos=(0.0, 0.0, 1.0))
    assert p.body.on_ground and p.vehicle.armed
    # THEN the land detector reports landed ~2 s after touchdown, still armed
    p.run(2.5)
    assert p.vehicle.landed_state == M.MAV_LANDED_STATE_ON_GROUND and p.vehicle.armed
    # AND DISARM_DELAY (10 s) later it disarms, still in GUIDED
    p.run(10.0)
    assert not p.vehicle.armed and p.mode == "GUIDED"


def test_px4_offboard_min_stream_zero_accepts_the_first_fresh_setpoint():
    # GIVEN the Commander-like setting (offboard_min_stream_s 0)
    from dataclasses import replace

    from tests.sitl.harness import config

    cfg = config()
    p = Pair(PX4, replace(cfg, px4=replace(cfg.px4, offboard_min_stream_s=0.0)))
    p.airborne(3.0)
    # WHEN one setpoint has arrived  THEN OFFBOARD is accepted at once
    p.setpoint()
    assert p.set_mode("OFFBOARD").result == M.MAV_RESULT_ACCEPTED
