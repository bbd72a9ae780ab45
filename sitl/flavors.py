"""How PX4 and ArduPilot Copter differ, as tables the vehicle state machine consults.

What the companion shares with the vehicle (mode names and numbers, the offboard/hold/land/RTL
modes, the setpoint-loss parameter, SITL ports and system id) is the flavor's row of
`genex_companion.mavlink.autopilot.POLICIES`, reached as `Flavor.policy`. This module adds what
only the *vehicle* does differently: HEARTBEAT bits and states, default streams, which setpoints
are accepted and what a bad one does, arming and mode rules, STATUSTEXTs, which parameter holds
which limit, and which dynamics. The vehicle code reads these fields and never branches on the
flavor's name. Facts from `shared/reference/mavlink-autopilots.md`, the ArduCopter 4.7 and
PX4 1.17 SITL recordings (`shared/reference/traces/`), and PX4 sources where marked.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from genex_companion.mavlink.autopilot import POLICIES, Autopilot, FlavorPolicy

from .params import ARDUPILOT_PARAMS, PX4_PARAMS, ParamSpec, ParamStore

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
CAP_PX4 = 0xE8FF  # recording 1 AUTOPILOT_VERSION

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
class Texts:
    """The STATUSTEXTs a flavor sends (None: it sends nothing there)."""

    armed: str
    disarmed_by_command: str
    disarmed_on_land: str
    disarmed_preflight: str
    disarm_refused_flying: str
    arm_not_ready: str
    arm_mode_not_armable: str
    arm_no_position: str
    arm_no_offboard: str
    mode_needs_position: str  # {mode}
    mode_unavailable: str  # {mode}: PX4 "Switching to ... is currently not available"
    mode_no_mission: str  # {mode}
    estimate_ready: str | None
    setpoint_loss: str
    landing_detected: str | None
    takeoff_detected: str | None
    hit_ground: str | None  # {speed}
    unknown_stream: str | None  # {mid}
    setpoint_force_rejected: str | None  # per message; None: dropped silently
    setpoint_frame_rejected: str | None  # {frame}


@dataclass(frozen=True)
class ParamNames:
    """Which parameter holds which controller limit, and its scale to SI units."""

    accel_h: tuple[str, float]
    accel_z: tuple[str, float]
    decel_z: tuple[str, float]  # the vertical position shaping's planned deceleration
    speed_h: tuple[str, float]
    speed_up: tuple[str, float]
    speed_dn: tuple[str, float]
    jerk: tuple[str, float]
    tilt_max_deg: tuple[str, float]
    takeoff_speed: tuple[str, float]
    yaw_rate_deg_s: tuple[str | None, float]  # None: a fixed rate, the scale
    pilot_accel_z: tuple[str, float]
    rtl_alt: tuple[str, float]
    preflight_disarm_s: str  # armed on the ground without taking off
    land_disarm_s: str  # after the land detector (negative: never)


@dataclass(frozen=True)
class Flavor:
    """Everything the vehicle does differently per autopilot; what the companion shares with it
    (mode names and numbers, loss parameter, SITL ports and system id) is `policy`."""

    policy: FlavorPolicy
    params: tuple[ParamSpec, ...]
    names: ParamNames
    texts: Texts
    boot_mode: str
    takeoff_mode: str | None  # PX4: NAV_TAKEOFF switches to AUTO.TAKEOFF; ArduPilot: stays
    failsafe_mode: str  # where the setpoint-loss failsafe goes (PX4: POSCTL, the default)
    # modes that end in a disarm and after which the HEARTBEAT returns to the user's mode before
    # them (PX4 UserModeIntention: OFFBOARD again after a failsafe landing)
    revert_after_disarm: frozenset[str]
    controllers: Mapping[str, str]  # mode -> offboard, hold, manual, land, rtl, takeoff
    position_modes: frozenset[str]  # HEARTBEAT GUIDED_ENABLED (ArduPilot) / needs a position
    position_needed: frozenset[str]  # modes that need a position estimate to arm or enter
    armable: frozenset[str]
    mode_flags: Mapping[str, int]  # HEARTBEAT base_mode bits besides CUSTOM and ARMED
    always_flags: int  # base_mode bits in every mode
    guided_flag_tracks_position_control: bool  # ArduPilot: GUIDED_ENABLED lags the mode ~1 s
    offboard_no_signal_flags: int | None  # PX4, OFFBOARD disarmed before any setpoint
    boot_status: int  # system_status while booting
    boot_status_s: float  # for this long
    active_only_when_flying: bool  # ArduPilot: STANDBY whenever landed; PX4: ACTIVE when armed
    failsafe_status: int | None  # system_status in a failsafe (PX4 CRITICAL)
    offboard_lost_status: int | None  # PX4: UNINIT while disarmed in OFFBOARD with no signal
    first_heartbeat_s: float  # after boot
    timesync_period_s: float | None  # ArduPilot asks for TIMESYNC every 10 s
    land_detect_s: float  # touchdown to "landed"
    accepted_frames: frozenset[int]
    partial_group: str  # "drop_group" (ArduPilot) or "hold" (PX4: velocity-zero hold)
    bad_setpoint_stops: bool  # ArduPilot brakes to a stop; PX4 drops the message
    setpoints_need_airborne: bool
    keeps_setpoint_outside_offboard: bool  # PX4 keeps the latest for when OFFBOARD engages
    offboard_entry: str  # "any" (ArduPilot GUIDED) or "fresh_setpoint_when_armed" (PX4)
    default_streams_hz: dict[int, float]  # per new link, before anyone asks
    default_rate_hz: dict[int, float]  # SET_MESSAGE_INTERVAL with interval 0 ("default")
    denied_streams: frozenset[int]  # SET_MESSAGE_INTERVAL refused (ArduPilot: ODOMETRY)
    unknown_interval_result: int
    max_stream_hz: float  # the fastest SET_MESSAGE_INTERVAL delivers (PX4 recording: 121 Hz)
    extra_heartbeat_on_mode_change: bool
    # PX4 1.17 answers DO_SET_MODE twice (recordings): ACCEPTED at once, then Commander's own
    # result, ACCEPTED or TEMPORARILY_REJECTED; a client reading the first sees ACCEPTED
    set_mode_early_ack: int | None
    forwards_heartbeats: bool  # ArduPilot routes other systems' HEARTBEATs to its other links
    home_messages: tuple[int, ...]  # sent when the estimate becomes ready
    params_bytewise: bool  # PARAM_VALUE int encoding
    param_read_index_unknown: bool  # ArduPilot answers a by-name read with index 65535
    capabilities: int
    flight_sw_version: int
    flight_custom_version: bytes
    arm_refused_result: int
    mode_refused_result: int
    bad_mode_result: int  # DO_SET_MODE with a mode the flavor does not have
    refusal_text_to_sender: bool  # ArduPilot answers on the asking link only
    mode_refusal_severity: int
    jerk_limits_accel_setpoints: bool  # ArduCopter shapes accel targets; PX4 passes them on
    # PX4: an acceleration setpoint only sets the thrust direction (dynamics.FeedForwardMultirotor,
    # nothing cancels drag) and the velocity loop is mc_pos_control's PID (control.Px4Control).
    # ArduCopter: the closed-loop Multirotor and the P + jerk-limit loops.
    feedforward_dynamics: bool
    takeoff_needs_offboard_mode: bool  # ArduCopter NAV_TAKEOFF only in GUIDED, armed, landed
    auto_yaw_param: str | None  # ArduPilot WP_YAW_BEHAVIOR: face the direction of travel
    arming_check_param: str | None
    models_rc_throttle: bool  # ArduPilot SITL's RC input (FlavorConfig.rc_throttle)
    sticks_low_modes: frozenset[str]  # with the throttle stick low these modes sink
    loss_brakes_in_mode: bool  # ArduPilot GUID_TIMEOUT: brake, stay in GUIDED
    setpoint_loss_latency_s: float  # PX4 recording: failsafe 1.08-1.11 s after the last one
    mission_modes: frozenset[str]  # refused while armed: no mission is ever uploaded here
    takeoff_alt_amsl: bool  # NAV_TAKEOFF param7: AMSL (PX4) or above home (ArduPilot)
    position_before_estimate: bool  # LOCAL_POSITION_NED before the EKF has GPS (PX4 yes)
    target_without_setpoint: bool  # PX4 streams POSITION_TARGET_LOCAL_NED (mask 63) anyway
    land_mode_disarms_at_once: bool  # ArduPilot LAND disarms on landing; else the land delay
    land_delay_zero_never: bool  # ArduPilot DISARM_DELAY 0 never disarms; PX4 negative does
    land_speed: Callable[[ParamStore, float], float]  # (params, altitude m) -> m/s
    descend_speed_param: str | None  # PX4's no-RC failsafe descent (MPC_LAND_SPEED)
    pilot_speed_dn: Callable[[ParamStore], float]  # stick-low sink rate, m/s

    # the companion-shared part
    @property
    def autopilot(self) -> Autopilot:
        return self.policy.autopilot

    @property
    def offboard_mode(self) -> str:
        return self.policy.offboard_mode

    @property
    def hold_mode(self) -> str:
        return self.policy.hold_mode

    @property
    def land_mode(self) -> str:
        return self.policy.land_mode

    @property
    def rtl_mode(self) -> str:
        return self.policy.rtl_mode

    def base_mode(
        self, mode: str, armed: bool, position_control: bool, booting: bool, offboard_seen: bool
    ) -> int:
        """HEARTBEAT.base_mode, built the way the flavor builds it."""
        bits = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | self.always_flags
        if armed:
            bits |= M.MAV_MODE_FLAG_SAFETY_ARMED
        if self.guided_flag_tracks_position_control:
            if position_control or booting:
                bits |= M.MAV_MODE_FLAG_GUIDED_ENABLED
            return bits
        if mode == self.offboard_mode and not offboard_seen and not armed:
            return bits | (self.offboard_no_signal_flags or 0)
        return bits | self.mode_flags.get(mode, 0)

    def controller(self, mode: str) -> str:
        """offboard, hold, manual, land, rtl or takeoff."""
        return self.controllers.get(mode, "hold")

    def position_controlled(self, mode: str) -> bool:
        return mode in self.position_modes

    def needs_position(self, mode: str) -> bool:
        return mode in self.position_needed

    def mode_allows_arming(self, mode: str) -> bool:
        return mode in self.armable


def _ap_land_speed(p: ParamStore, alt_m: float) -> float:
    if alt_m > p["LAND_ALT_LOW"] / 100.0:
        return (p["LAND_SPEED_HIGH"] or p["WPNAV_SPEED_DN"]) / 100.0
    return p["LAND_SPEED"] / 100.0


def _px4_land_speed(p: ParamStore, alt_m: float) -> float:
    """PX4 AUTO.LAND: MPC_Z_VEL_MAX_DN above MPC_LAND_ALT1, MPC_LAND_SPEED below ALT2."""
    hi, lo = p["MPC_LAND_ALT1"], p["MPC_LAND_ALT2"]
    fast, slow = p["MPC_Z_VEL_MAX_DN"], p["MPC_LAND_SPEED"]
    if alt_m <= lo or hi <= lo:
        return slow
    k = min(1.0, (alt_m - lo) / (hi - lo))
    return slow + k * (fast - slow)


_AP_POLICY = POLICIES[Autopilot.ARDUPILOT]
_PX4_POLICY = POLICIES[Autopilot.PX4]
_PX4_AUTO = frozenset(m for m in _PX4_POLICY.modes if m.startswith("AUTO."))
_PX4_STICK_ONLY = frozenset({"MANUAL", "STABILIZED", "ACRO"})
_MF = M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED
_STAB, _MAN = M.MAV_MODE_FLAG_STABILIZE_ENABLED, M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED

ARDUPILOT = Flavor(
    policy=_AP_POLICY,
    params=ARDUPILOT_PARAMS,
    names=ParamNames(
        accel_h=("WPNAV_ACCEL", 0.01),
        accel_z=("PILOT_ACCEL_Z", 0.01),
        decel_z=("WPNAV_ACCEL_Z", 0.006),  # 0.6 of it, in m/s²
        speed_h=("WPNAV_SPEED", 0.01),
        speed_up=("WPNAV_SPEED_UP", 0.01),
        speed_dn=("WPNAV_SPEED_DN", 0.01),
        jerk=("PSC_JERK_XY", 1.0),
        tilt_max_deg=("ANGLE_MAX", 0.01),
        takeoff_speed=("WPNAV_SPEED_UP", 0.01),
        yaw_rate_deg_s=(None, 70.0),
        pilot_accel_z=("PILOT_ACCEL_Z", 0.01),
        rtl_alt=("RTL_ALT", 0.01),
        preflight_disarm_s="DISARM_DELAY",
        land_disarm_s="DISARM_DELAY",
    ),
    texts=Texts(
        armed="Arming motors",
        disarmed_by_command="Disarming motors",
        disarmed_on_land="Disarming motors",
        disarmed_preflight="Disarming motors",
        disarm_refused_flying="Disarm: vehicle is flying",
        arm_not_ready="Arm: AHRS: EKF3 still initialising",
        arm_mode_not_armable="Arm: Mode not armable",
        arm_no_position="Arm: Need Position Estimate",
        arm_no_offboard="Arm: Mode not armable",
        mode_needs_position="Mode change to {mode} failed: requires position",
        mode_unavailable="Mode change to {mode} failed",
        mode_no_mission="Mode change to {mode} failed: no mission",
        estimate_ready="EKF3 IMU0 is using GPS",
        setpoint_loss="",
        landing_detected=None,
        takeoff_detected=None,
        hit_ground="SIM Hit ground at {speed:.6f} m/s",
        unknown_stream="No ap_message for mavlink id ({mid})",
        setpoint_force_rejected=None,
        setpoint_frame_rejected=None,
    ),
    boot_mode="STABILIZE",
    takeoff_mode=None,
    failsafe_mode="BRAKE",  # not used: GUID_TIMEOUT brakes inside GUIDED
    revert_after_disarm=frozenset(),
    controllers=_AP_CONTROLLER,
    position_modes=_AP_POSITION_CONTROLLED,
    position_needed=_AP_NEEDS_POSITION,
    armable=_AP_ARMABLE,
    mode_flags={},
    always_flags=_STAB | _MAN,
    guided_flag_tracks_position_control=True,
    offboard_no_signal_flags=None,
    boot_status=M.MAV_STATE_BOOT,
    boot_status_s=2.0,
    active_only_when_flying=True,
    failsafe_status=None,
    offboard_lost_status=None,
    first_heartbeat_s=1.0,
    timesync_period_s=10.0,
    land_detect_s=2.1,  # trace: ground hit at 20.4 s, disarmed in LAND at 22.5 s
    accepted_frames=frozenset({1, 7, 8, 9}),
    partial_group="drop_group",
    bad_setpoint_stops=True,
    setpoints_need_airborne=True,
    keeps_setpoint_outside_offboard=False,
    offboard_entry="any",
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
    unknown_interval_result=M.MAV_RESULT_DENIED,
    max_stream_hz=100.0,
    extra_heartbeat_on_mode_change=True,
    set_mode_early_ack=None,
    forwards_heartbeats=True,
    home_messages=(HOME_POSITION, GPS_GLOBAL_ORIGIN),
    params_bytewise=False,
    param_read_index_unknown=True,
    capabilities=CAP_ARDUPILOT,
    flight_sw_version=0x04070000,
    flight_custom_version=b"90700977",
    arm_refused_result=M.MAV_RESULT_FAILED,
    mode_refused_result=M.MAV_RESULT_FAILED,
    bad_mode_result=M.MAV_RESULT_FAILED,
    refusal_text_to_sender=True,
    mode_refusal_severity=M.MAV_SEVERITY_WARNING,
    jerk_limits_accel_setpoints=True,
    feedforward_dynamics=False,
    takeoff_needs_offboard_mode=True,
    auto_yaw_param="WP_YAW_BEHAVIOR",
    arming_check_param="ARMING_CHECK",
    models_rc_throttle=True,
    sticks_low_modes=frozenset({"LOITER", "POSHOLD"}),
    loss_brakes_in_mode=True,
    setpoint_loss_latency_s=0.0,
    mission_modes=frozenset({"AUTO", "SMART_RTL"}),
    takeoff_alt_amsl=False,
    position_before_estimate=False,
    target_without_setpoint=False,
    land_mode_disarms_at_once=True,
    land_delay_zero_never=True,
    land_speed=_ap_land_speed,
    descend_speed_param=None,
    pilot_speed_dn=lambda p: (p["PILOT_SPEED_DN"] or p["PILOT_SPEED_UP"]) / 100.0,
)

PX4 = Flavor(
    policy=_PX4_POLICY,
    params=PX4_PARAMS,
    names=ParamNames(
        accel_h=("MPC_ACC_HOR_MAX", 1.0),
        accel_z=("MPC_ACC_UP_MAX", 1.0),
        decel_z=("MPC_ACC_DOWN_MAX", 0.5),
        speed_h=("MPC_XY_VEL_MAX", 1.0),
        speed_up=("MPC_Z_VEL_MAX_UP", 1.0),
        speed_dn=("MPC_Z_VEL_MAX_DN", 1.0),
        jerk=("MPC_JERK_MAX", 1.0),
        tilt_max_deg=("MPC_TILTMAX_AIR", 1.0),
        takeoff_speed=("MPC_TKO_SPEED", 1.0),
        yaw_rate_deg_s=("MPC_YAWRAUTO_MAX", 1.0),
        pilot_accel_z=("MPC_ACC_DOWN_MAX", 1.0),
        rtl_alt=("RTL_RETURN_ALT", 1.0),
        preflight_disarm_s="COM_DISARM_PRFLT",
        land_disarm_s="COM_DISARM_LAND",
    ),
    texts=Texts(
        armed="Armed by external command",
        disarmed_by_command="Disarmed by external command",
        disarmed_on_land="Disarmed by landing",
        disarmed_preflight="Disarmed by auto preflight disarming",
        disarm_refused_flying="Disarming denied: not landed",
        arm_not_ready="Arming denied: Resolve system health failures first",
        arm_mode_not_armable="Arming denied: mode not armable",
        arm_no_position="Preflight Fail: No valid global position",
        # recording 3: arming in OFFBOARD with no setpoint stream gives the health text
        arm_no_offboard="Arming denied: Resolve system health failures first",
        mode_needs_position="Switching to {mode} is currently not available",
        mode_unavailable="Switching to {mode} is currently not available",
        mode_no_mission="Switching to Mission is currently not available",
        estimate_ready=None,
        setpoint_loss="Failsafe activated",
        landing_detected="Landing detected",
        takeoff_detected="Takeoff detected",
        hit_ground=None,
        unknown_stream=None,
        setpoint_force_rejected="SET_POSITION_TARGET_LOCAL_NED force not supported",
        setpoint_frame_rejected=(
            "SET_POSITION_TARGET_LOCAL_NED coordinate frame {frame} unsupported"
        ),
    ),
    boot_mode="AUTO.LOITER",
    takeoff_mode="AUTO.TAKEOFF",
    failsafe_mode="POSCTL",  # COM_OBL_RC_ACT 0
    revert_after_disarm=frozenset({"AUTO.LAND", "AUTO.RTL", "AUTO.TAKEOFF"}),
    controllers=_PX4_CONTROLLER,
    position_modes=frozenset(_PX4_POLICY.modes) - _PX4_STICK_ONLY,
    position_needed=frozenset(_PX4_POLICY.modes) - _PX4_STICK_ONLY - {"ALTCTL"},
    armable=frozenset(_PX4_POLICY.modes) - {"AUTO.LAND", "AUTO.RTL"},
    # recording: AUTO.* 29, OFFBOARD 17, POSCTL (failsafe) 209 armed; PX4
    # get_mavlink_navigation_mode() for the stick modes
    mode_flags={
        **{m: _MF | _STAB for m in _PX4_AUTO},
        "OFFBOARD": _STAB,
        "POSCTL": _MAN | _STAB,
        "ALTCTL": _MAN | _STAB,
        "STABILIZED": _MAN | _STAB,
        "MANUAL": _MAN | _STAB,
        "ACRO": _MAN,
    },
    always_flags=0,
    guided_flag_tracks_position_control=False,
    offboard_no_signal_flags=0,  # recording 2: base_mode 1 before any setpoint
    boot_status=M.MAV_STATE_UNINIT,  # recording: system_status 0 for the first ~3 s
    boot_status_s=3.0,
    active_only_when_flying=False,
    failsafe_status=M.MAV_STATE_CRITICAL,
    offboard_lost_status=M.MAV_STATE_UNINIT,
    first_heartbeat_s=0.0,
    timesync_period_s=None,
    land_detect_s=2.8,  # recording 1: touchdown at 188.7 s, "Landing detected" at 191.6 s
    accepted_frames=frozenset({1, 8}),
    partial_group="hold",
    bad_setpoint_stops=False,
    setpoints_need_airborne=False,
    keeps_setpoint_outside_offboard=True,
    offboard_entry="fresh_setpoint_when_armed",
    # The PX4 SITL "onboard" MAVLink instance on 14540 streams without being asked
    # (recording 1: LOCAL_POSITION_NED and ODOMETRY 29.5 Hz, ATTITUDE 98, GLOBAL_POSITION_INT 49,
    # POSITION_TARGET_LOCAL_NED 9.9, SYS_STATUS and EXTENDED_SYS_STATE 5, HOME_POSITION 0.5)
    default_streams_hz={
        LOCAL_POSITION_NED: 30.0,
        ODOMETRY: 30.0,
        ATTITUDE: 100.0,
        GLOBAL_POSITION_INT: 50.0,
        SYS_STATUS: 5.0,
        EXTENDED_SYS_STATE: 5.0,
        HOME_POSITION: 0.5,
        SYSTEM_TIME: 1.0,
        POSITION_TARGET_LOCAL_NED: 10.0,
    },
    default_rate_hz={
        LOCAL_POSITION_NED: 30.0,
        ATTITUDE: 100.0,
        GLOBAL_POSITION_INT: 50.0,
        SYS_STATUS: 5.0,
        EXTENDED_SYS_STATE: 5.0,
        HOME_POSITION: 0.5,
        ODOMETRY: 30.0,
        SYSTEM_TIME: 1.0,
        POSITION_TARGET_LOCAL_NED: 10.0,
    },
    denied_streams=frozenset(),
    unknown_interval_result=M.MAV_RESULT_FAILED,  # recording 1: id 9999 -> FAILED
    max_stream_hz=121.0,  # recording 1: 5000 µs asked, 121 Hz delivered
    extra_heartbeat_on_mode_change=False,
    set_mode_early_ack=M.MAV_RESULT_ACCEPTED,
    forwards_heartbeats=False,
    home_messages=(HOME_POSITION,),
    params_bytewise=True,
    param_read_index_unknown=False,
    capabilities=CAP_PX4,
    flight_sw_version=0x01110000,  # recording: 1.17.0, type 0 (development)
    flight_custom_version=b"00000000",
    # PX4 Commander answers a refused arm or mode switch with TEMPORARILY_REJECTED.
    arm_refused_result=M.MAV_RESULT_TEMPORARILY_REJECTED,
    mode_refused_result=M.MAV_RESULT_TEMPORARILY_REJECTED,
    bad_mode_result=M.MAV_RESULT_DENIED,
    refusal_text_to_sender=False,
    mode_refusal_severity=M.MAV_SEVERITY_CRITICAL,
    jerk_limits_accel_setpoints=False,
    feedforward_dynamics=True,
    takeoff_needs_offboard_mode=False,
    auto_yaw_param=None,
    arming_check_param=None,
    models_rc_throttle=False,
    sticks_low_modes=frozenset(),
    loss_brakes_in_mode=False,
    setpoint_loss_latency_s=0.09,
    mission_modes=frozenset({"AUTO.MISSION"}),
    takeoff_alt_amsl=True,
    position_before_estimate=True,
    target_without_setpoint=True,
    land_mode_disarms_at_once=False,
    land_delay_zero_never=False,
    land_speed=_px4_land_speed,
    descend_speed_param="MPC_LAND_SPEED",
    pilot_speed_dn=lambda p: p["MPC_Z_VEL_MAX_DN"],
)

FLAVORS = {f.autopilot: f for f in (PX4, ARDUPILOT)}
assert set(FLAVORS) == set(POLICIES), "every flavor policy needs a vehicle flavor"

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
