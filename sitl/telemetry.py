"""What the built-in vehicle reports: its MAVLink telemetry messages, built from its state.

Pure (no I/O): `build(vehicle, msg_id, now_s)` reads the vehicle's true state (plus the
configured sensor noise) and returns the message, in the units MAVLink wants (mm, cm/s,
degE7, cdeg), or None when the real autopilot would send nothing yet.
"""

from __future__ import annotations

import math
from typing import Protocol

from pymavlink.dialects.v20 import common as mavlink2

from genex_companion.mavlink.autopilot import (
    ACC_IGNORE_BITS,
    POS_IGNORE_BITS,
    VEL_IGNORE_BITS,
    YAW_IGNORE_BIT,
    YAW_RATE_IGNORE_BIT,
    Autopilot,
)

from .dynamics import BodyState
from .flavors import (
    ATTITUDE,
    AUTOPILOT_VERSION,
    EXTENDED_SYS_STATE,
    GLOBAL_POSITION_INT,
    GPS_GLOBAL_ORIGIN,
    HOME_POSITION,
    LOCAL_POSITION_NED,
    ODOMETRY,
    POSITION_TARGET_LOCAL_NED,
    SYS_STATUS,
    SYSTEM_TIME,
    Flavor,
)
from .setpoints import Setpoint

M = mavlink2
Msg = mavlink2.MAVLink_message


class Source(Protocol):
    """What telemetry reads of a vehicle (genex_sitl.vehicle.Vehicle is one; this module does
    not import it, so the vehicle and its telemetry do not depend on each other)."""

    autopilot: Autopilot
    flavor: Flavor
    body: BodyState
    armed: bool
    ekf_ready: bool
    landed_state: int
    home: tuple[float, float, float]  # lat deg, lon deg, alt m AMSL
    home_local: tuple[float, float, float]  # NED m
    origin: tuple[float, float, float]
    setpoint: Setpoint | None
    unix_offset_s: float

    def time_boot_ms(self, now_s: float) -> int: ...
    def time_usec(self, now_s: float) -> int: ...
    def _noisy(self) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]: ...
    def _latlon(self, north_m: float, east_m: float) -> tuple[float, float]: ...
    def _armable_now(self, now_s: float, mode: str | None = None) -> bool: ...


_SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | M.MAV_SYS_STATUS_SENSOR_GPS
    | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | M.MAV_SYS_STATUS_AHRS
    | M.MAV_SYS_STATUS_SENSOR_BATTERY
    | M.MAV_SYS_STATUS_PREARM_CHECK
)
_NEEDS_EKF = M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_AHRS | M.MAV_SYS_STATUS_PREARM_CHECK


def build(v: Source, mid: int, now_s: float) -> Msg | None:
    """The message `mid` as the vehicle would send it now; None when it has nothing to say
    (ArduPilot before its EKF is ready, HOME_POSITION before home is set, no setpoint yet)."""
    s = v.body
    ms = v.time_boot_ms(now_s)
    if mid == LOCAL_POSITION_NED:
        if not v.ekf_ready and not v.flavor.position_before_estimate:
            return None  # ArduCopter sends it only once the EKF uses GPS (trace)
        pos, vel, _ = v._noisy()
        return M.MAVLink_local_position_ned_message(ms, *pos, *vel)
    if mid == ATTITUDE:
        _, _, att = v._noisy()
        return M.MAVLink_attitude_message(
            ms, *att, s.roll_rate_rad_s, s.pitch_rate_rad_s, s.yaw_rate_rad_s
        )
    if mid == GLOBAL_POSITION_INT:
        pos, vel, att = v._noisy()
        lat, lon = v._latlon(pos[0], pos[1])
        if not v.ekf_ready:
            lat = lon = 0.0
        alt_amsl = v.origin[2] - pos[2]
        rel = (v.home[2] - alt_amsl) * -1.0
        hdg = int(math.degrees(att[2]) % 360.0 * 100) % 36000
        return M.MAVLink_global_position_int_message(
            ms,
            int(lat * 1e7),
            int(lon * 1e7),
            int(alt_amsl * 1000),
            int(rel * 1000),
            i16(vel[0] * 100),
            i16(vel[1] * 100),
            i16(vel[2] * 100),
            hdg,
        )
    if mid == SYS_STATUS:
        health = _SENSORS if v._armable_now(now_s) else _SENSORS & ~M.MAV_SYS_STATUS_PREARM_CHECK
        if not v.ekf_ready:
            health &= ~_NEEDS_EKF
        return M.MAVLink_sys_status_message(
            _SENSORS,
            _SENSORS,
            health,
            200,
            12600,
            500 if v.armed else 0,
            95,
            0,
            0,
            0,
            0,
            0,
            0,
            0,
            0,
            0,
        )
    if mid == EXTENDED_SYS_STATE:
        return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, v.landed_state)
    if mid == HOME_POSITION:
        if not v.ekf_ready:
            return None
        lat, lon, alt = v.home
        return M.MAVLink_home_position_message(
            int(lat * 1e7),
            int(lon * 1e7),
            int(alt * 1000),
            *v.home_local,
            [1.0, 0.0, 0.0, 0.0],
            0.0,
            0.0,
            0.0,
            v.time_usec(now_s),
        )
    if mid == GPS_GLOBAL_ORIGIN:
        if not v.ekf_ready:
            return None
        lat, lon, alt = v.origin
        return M.MAVLink_gps_global_origin_message(
            int(lat * 1e7), int(lon * 1e7), int(alt * 1000), v.time_usec(now_s)
        )
    if mid == ODOMETRY:
        pos, vel, att = v._noisy()
        cy, sy = math.cos(att[2]), math.sin(att[2])
        # Velocity in the child frame (body FRD, yaw only: the tilt is small).
        vb = (vel[0] * cy + vel[1] * sy, -vel[0] * sy + vel[1] * cy, vel[2])
        nan = float("nan")
        return M.MAVLink_odometry_message(
            v.time_usec(now_s),
            M.MAV_FRAME_LOCAL_NED,
            M.MAV_FRAME_BODY_FRD,
            *pos,
            quat(*att),
            *vb,
            s.roll_rate_rad_s,
            s.pitch_rate_rad_s,
            s.yaw_rate_rad_s,
            [nan] * 21,
            [nan] * 21,
            0,
            M.MAV_ESTIMATOR_TYPE_VIO,
            100,
        )
    if mid == SYSTEM_TIME:
        unix_us = int((now_s + v.unix_offset_s) * 1e6)
        return M.MAVLink_system_time_message(unix_us, ms)
    if mid == AUTOPILOT_VERSION:
        f = v.flavor
        return M.MAVLink_autopilot_version_message(
            f.capabilities,
            f.flight_sw_version,
            0,
            0,
            0,
            list(f.flight_custom_version),
            [0] * 8,
            [0] * 8,
            0,
            0,
            0,
            [0] * 18,
        )
    if mid == POSITION_TARGET_LOCAL_NED:
        sp = v.setpoint
        if sp is None:
            if not v.flavor.target_without_setpoint:
                return None
            # PX4 (recording 1, disarmed in AUTO.LOITER): type_mask 63, position and velocity
            # NaN, acceleration 0
            nan = math.nan
            return M.MAVLink_position_target_local_ned_message(
                v.time_boot_ms(now_s), 1, 63, nan, nan, nan, nan, nan, nan, 0, 0, 0, 0, 0
            )
        p = sp.pos_ned_m or (0.0, 0.0, 0.0)
        v = sp.vel_ned_m_s or (0.0, 0.0, 0.0)
        a = sp.acc_ned_m_s2 or (0.0, 0.0, 0.0)
        mask = (
            (POS_IGNORE_BITS if sp.pos_ned_m is None else 0)
            | (VEL_IGNORE_BITS if sp.vel_ned_m_s is None else 0)
            | (ACC_IGNORE_BITS if sp.acc_ned_m_s2 is None else 0)
            | (YAW_IGNORE_BIT if sp.yaw_rad is None else 0)
            | (YAW_RATE_IGNORE_BIT if sp.yaw_rate_rad_s is None else 0)
        )
        return M.MAVLink_position_target_local_ned_message(
            ms,
            M.MAV_FRAME_LOCAL_NED,
            mask,
            *p,
            *v,
            *a,
            sp.yaw_rad or 0.0,
            sp.yaw_rate_rad_s or 0.0,
        )
    return None


def i16(x: float) -> int:
    return int(max(-32768, min(32767, round(x))))


def quat(roll: float, pitch: float, yaw: float) -> list[float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]
