"""How PX4 and ArduPilot Copter differ, as tables the vehicle state machine consults.

Mode numbers and the custom_mode encoding live in `genex_companion.mavlink.autopilot`; this
module adds what the *vehicle* does differently: HEARTBEAT base_mode bits, default streams,
which setpoints are accepted and what a bad one does, which mode obeys the companion, the
setpoint-loss rule, arming texts. Facts from `shared/reference/mavlink-autopilots.md`, the
ArduCopter 4.7 SITL trace (`shared/reference/traces/`), and PX4 sources where marked.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from genex_companion.mavlink.autopilot import FLAVOR_MODES, Autopilot

from .params import ARDUPILOT_PARAMS, PX4_PARAMS, ParamSpec

M = mavlink2

# Message ids streamed by the vehicle.
LOCAL_POSITION_NED = 32
ATTITUDE = 30
GLOBAL_POSITION_INT = 33
SYS_STATUS = 1
EXTENDED_SYS_STATE = 245
HOME_POSITION = 242
ODOMETRY = 331
SYSTEM_TIME = 2
AUTOPILOT_VERSION = 148
GPS_GLOBAL_ORIGIN = 49
POSITION_TARGET_LOCAL_NED = 85

CAP_ARDUPILOT = 0xFBEF  # as read from the 4.7 SITL's AUTOPILOT_VERSION
CAP_PX4 = (
    M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)

# ArduCopter modes whose HEARTBEAT shows GUIDED_ENABLED (horizontal position control active).
_AP_POSITION_CONTROLLED = frozenset(
    {"GUIDED", "LOITER", "LAND", "RTL", "AUTO", "BRAKE", "POSHOLD", "CIRCLE", "SMART_RTL"}
)
# ArduCopter modes that need a position estimate to arm or to enter while armed.
_AP_NEEDS_POSITION = _AP_POSITION_CONTROLLED
# ArduCopter modes one may arm in (Copter Mode::allows_arming).
_AP_ARMABLE = frozenset({"STABILIZE", "ACRO", "ALT_HOLD", "GUIDED", "LOITER", "POSHOLD"})


# What the autopilot's controllers do in each mode: "offboard" obeys the companion's setpoints
# (GUIDED / OFFBOARD), "hold" holds position, "manual" is a stick mode with the sticks as
# configured (rc_throttle), "land", "rtl" and "takeoff" are what they say.
_AP_CONTROLLER = {
    "GUIDED": "offboard",
    "LAND": "land",
    "RTL": "rtl",
    "SMART_RTL": "rtl",
    "LOITER": "hold",
    "BRAKE": "hold",
    "POSHOLD": "hold",
    "AUTO": "hold",
    "CIRCLE": "hold",
    "STABILIZE": "manual",
    "ACRO": "manual",
    "ALT_HOLD": "manual",
    "GUIDED_NOGPS": "manual",
}
_PX4_CONTROLLER = {
    "OFFBOARD": "offboard",
    "AUTO.LAND": "land",
    "AUTO.RTL": "rtl",
    "AUTO.TAKEOFF": "takeoff",
    "AUTO.LOITER": "hold",
    "AUTO.MISSION": "hold",
    "AUTO.READY": "hold",
    "POSCTL": "hold",
    "ALTCTL": "manual",
    "MANUAL": "manual",
    "STABILIZED": "manual",
    "ACRO": "manual",
}


@dataclass(frozen=True)
class Flavor:
    """Everything the vehicle does differently per autopilot."""

    autopilot: Autopilot
    params: tuple[ParamSpec, ...]
    boot_mode: str
    offboard_mode: str  # the mode in which setpoints are obeyed
    hold_mode: str  # what "hold" is called (PX4 failsafe target)
    land_mode: str
    rtl_mode: str
    takeoff_mode: str | None  # PX4: NAV_TAKEOFF switches to AUTO.TAKEOFF; ArduPilot: stays
    accepted_frames: frozenset[int]
    bad_setpoint_stops: bool  # ArduPilot brakes to a stop; PX4 drops the message
    setpoints_need_airborne: bool
    default_streams_hz: dict[int, float]  # per new link, before anyone asks
    default_rate_hz: dict[int, float]  # SET_MESSAGE_INTERVAL with interval 0 ("default")
    denied_streams: frozenset[int]  # SET_MESSAGE_INTERVAL refused (ArduPilot: ODOMETRY)
    extra_heartbeat_on_mode_change: bool
    params_bytewise: bool  # PARAM_VALUE int encoding
    capabilities: int
    flight_sw_version: int
    flight_custom_version: bytes
    arm_refused_result: int
    mode_refused_result: int
    boot_status_s: float  # HEARTBEAT system_status BOOT for this long
    jerk_limits_accel_setpoints: bool  # ArduCopter shapes accel targets; PX4 passes them on
    # PX4: an acceleration setpoint only sets the thrust direction (dynamics.FeedForwardMultirotor,
    # nothing cancels drag) and the velocity loop is mc_pos_control's PID (control.Px4Control).
    # ArduCopter: the closed-loop Multirotor and the P + jerk-limit loops.
    feedforward_dynamics: bool

    def base_mode(self, mode: str, armed: bool, position_control: bool, booting: bool) -> int:
        """HEARTBEAT.base_mode, built the way the flavor builds it."""
        bits = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if armed:
            bits |= M.MAV_MODE_FLAG_SAFETY_ARMED
        if self.autopilot is Autopilot.ARDUPILOT:
            # Always STABILIZE + MANUAL_INPUT; GUIDED_ENABLED = position controller active.
            bits |= M.MAV_MODE_FLAG_STABILIZE_ENABLED | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
            if position_control or booting:
                bits |= M.MAV_MODE_FLAG_GUIDED_ENABLED
            return bits
        # PX4 get_mavlink_navigation_mode(): auto modes and offboard share one flag set.
        auto = (
            M.MAV_MODE_FLAG_AUTO_ENABLED
            | M.MAV_MODE_FLAG_STABILIZE_ENABLED
            | M.MAV_MODE_FLAG_GUIDED_ENABLED
        )
        manual = M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        stab = M.MAV_MODE_FLAG_STABILIZE_ENABLED
        if mode.startswith("AUTO") or mode == "OFFBOARD":
            bits |= auto
        elif mode == "POSCTL":
            bits |= manual | stab | M.MAV_MODE_FLAG_GUIDED_ENABLED
        elif mode in ("ALTCTL", "STABILIZED", "MANUAL"):
            bits |= manual | stab
        else:  # ACRO
            bits |= manual
        return bits

    def controller(self, mode: str) -> str:
        """offboard, hold, manual, land, rtl or takeoff (see the tables above)."""
        table = _AP_CONTROLLER if self.autopilot is Autopilot.ARDUPILOT else _PX4_CONTROLLER
        return table.get(mode, "hold")

    def position_controlled(self, mode: str) -> bool:
        if self.autopilot is Autopilot.ARDUPILOT:
            return mode in _AP_POSITION_CONTROLLED
        return mode != "ACRO" and mode not in ("MANUAL", "STABILIZED")

    def needs_position(self, mode: str) -> bool:
        if self.autopilot is Autopilot.ARDUPILOT:
            return mode in _AP_NEEDS_POSITION
        return mode not in ("MANUAL", "STABILIZED", "ACRO", "ALTCTL")

    def mode_allows_arming(self, mode: str) -> bool:
        if self.autopilot is Autopilot.ARDUPILOT:
            return mode in _AP_ARMABLE
        return mode not in ("AUTO.LAND", "AUTO.RTL")


ARDUPILOT = Flavor(
    autopilot=Autopilot.ARDUPILOT,
    params=ARDUPILOT_PARAMS,
    boot_mode="STABILIZE",
    # the mode names the companion uses too: one table (genex_companion/mavlink/autopilot.py)
    offboard_mode=FLAVOR_MODES[Autopilot.ARDUPILOT].offboard,
    hold_mode=FLAVOR_MODES[Autopilot.ARDUPILOT].hold,
    land_mode=FLAVOR_MODES[Autopilot.ARDUPILOT].land,
    rtl_mode=FLAVOR_MODES[Autopilot.ARDUPILOT].rtl,
    takeoff_mode=None,
    accepted_frames=frozenset({1, 7, 8, 9}),
    bad_setpoint_stops=True,
    setpoints_need_airborne=True,
    default_streams_hz={},  # nothing until SET_MESSAGE_INTERVAL / REQUEST_DATA_STREAM
    default_rate_hz={
        LOCAL_POSITION_NED: 4.0,
        ATTITUDE: 4.0,
        GLOBAL_POSITION_INT: 4.0,
        SYS_STATUS: 1.0,
        EXTENDED_SYS_STATE: 1.0,
        HOME_POSITION: 0.0,
        SYSTEM_TIME: 1.0,
        POSITION_TARGET_LOCAL_NED: 4.0,
    },
    denied_streams=frozenset({ODOMETRY}),
    extra_heartbeat_on_mode_change=True,
    params_bytewise=False,
    capabilities=CAP_ARDUPILOT,
    flight_sw_version=0x04070000,
    flight_custom_version=b"90700977",
    arm_refused_result=M.MAV_RESULT_FAILED,
    mode_refused_result=M.MAV_RESULT_FAILED,
    boot_status_s=2.0,
    jerk_limits_accel_setpoints=True,
    feedforward_dynamics=False,
)

PX4 = Flavor(
    autopilot=Autopilot.PX4,
    params=PX4_PARAMS,
    boot_mode="AUTO.LOITER",
    # the mode names the companion uses too: one table (genex_companion/mavlink/autopilot.py)
    offboard_mode=FLAVOR_MODES[Autopilot.PX4].offboard,
    hold_mode=FLAVOR_MODES[Autopilot.PX4].hold,
    land_mode=FLAVOR_MODES[Autopilot.PX4].land,
    rtl_mode=FLAVOR_MODES[Autopilot.PX4].rtl,
    takeoff_mode="AUTO.TAKEOFF",
    accepted_frames=frozenset({1, 8}),
    bad_setpoint_stops=False,
    setpoints_need_airborne=False,
    # The PX4 SITL "onboard" MAVLink instance on 14540 streams without being asked
    # (rates from mavlink_main.cpp MAVLINK_MODE_ONBOARD; ATTITUDE lowered from 100 Hz).
    default_streams_hz={
        LOCAL_POSITION_NED: 30.0,
        ATTITUDE: 50.0,
        GLOBAL_POSITION_INT: 50.0,
        SYS_STATUS: 5.0,
        EXTENDED_SYS_STATE: 5.0,
        HOME_POSITION: 0.5,
        SYSTEM_TIME: 1.0,
    },
    default_rate_hz={
        LOCAL_POSITION_NED: 30.0,
        ATTITUDE: 50.0,
        GLOBAL_POSITION_INT: 50.0,
        SYS_STATUS: 5.0,
        EXTENDED_SYS_STATE: 5.0,
        HOME_POSITION: 0.5,
        ODOMETRY: 30.0,
        SYSTEM_TIME: 1.0,
        POSITION_TARGET_LOCAL_NED: 10.0,
    },
    denied_streams=frozenset(),
    extra_heartbeat_on_mode_change=False,
    params_bytewise=True,
    capabilities=CAP_PX4,
    flight_sw_version=0x010F00FF,  # v1.15.0 release
    flight_custom_version=b"00000000",
    # PX4 Commander answers a refused arm or mode switch with TEMPORARILY_REJECTED.
    arm_refused_result=M.MAV_RESULT_TEMPORARILY_REJECTED,
    mode_refused_result=M.MAV_RESULT_TEMPORARILY_REJECTED,
    boot_status_s=0.0,
    jerk_limits_accel_setpoints=False,
    feedforward_dynamics=True,
)

FLAVORS = {Autopilot.PX4: PX4, Autopilot.ARDUPILOT: ARDUPILOT}

# Message ids a vehicle can stream (for SET_MESSAGE_INTERVAL / REQUEST_MESSAGE).
STREAMABLE = frozenset(
    {
        LOCAL_POSITION_NED,
        ATTITUDE,
        GLOBAL_POSITION_INT,
        SYS_STATUS,
        EXTENDED_SYS_STATE,
        HOME_POSITION,
        ODOMETRY,
        SYSTEM_TIME,
        POSITION_TARGET_LOCAL_NED,
        GPS_GLOBAL_ORIGIN,
    }
)
