"""PX4 versus ArduPilot Copter: the one flavor policy table, read by the daemon and the vehicle.

`POLICIES` has one row per autopilot flavor: its MAVLink identity, mode numbers and how
HEARTBEAT.custom_mode and DO_SET_MODE encode them, which mode the companion flies in and which
mode "hold" means, the engagement steps, the setpoint prestream rule, take-off by command or by
setpoints, whether it streams telemetry unasked, its setpoint-loss parameters and its SITL ports
and system id. Adding a flavor is adding a row; nothing else branches on the flavor's name.
The built-in vehicle's own behaviour (what it does with a setpoint, its dynamics) is in
`genex_sitl.flavors`. Facts from `shared/reference/mavlink-autopilots.md` and the PX4 1.17 and
ArduCopter 4.7 SITL recordings (`shared/reference/traces/`).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

# SET_POSITION_TARGET_LOCAL_NED type_mask bits (MAV_POSITION_TARGET_TYPEMASK).
POS_IGNORE_BITS = 0b0000_0000_0111  # x, y, z
VEL_IGNORE_BITS = 0b0000_0011_1000  # vx, vy, vz
ACC_IGNORE_BITS = 0b0001_1100_0000  # ax, ay, az
FORCE_SET_BIT = 1 << 9
YAW_IGNORE_BIT = 1 << 10
YAW_RATE_IGNORE_BIT = 1 << 11
# Acceleration only: position, velocity, yaw and yaw rate ignored (what MAVSDK sends).
TYPE_MASK_ACCEL_ONLY = POS_IGNORE_BITS | VEL_IGNORE_BITS | YAW_IGNORE_BIT | YAW_RATE_IGNORE_BIT
# Velocity only (used to brake to a stop): position, accel, yaw, yaw rate ignored.
TYPE_MASK_VELOCITY_ONLY = POS_IGNORE_BITS | ACC_IGNORE_BITS | YAW_IGNORE_BIT | YAW_RATE_IGNORE_BIT
assert TYPE_MASK_ACCEL_ONLY == 3135
assert TYPE_MASK_VELOCITY_ONLY == 3527

MAV_FRAME_LOCAL_NED = mavlink2.MAV_FRAME_LOCAL_NED  # 1
MAV_FRAME_LOCAL_OFFSET_NED = mavlink2.MAV_FRAME_LOCAL_OFFSET_NED  # 7
MAV_FRAME_BODY_NED = mavlink2.MAV_FRAME_BODY_NED  # 8
MAV_FRAME_BODY_OFFSET_NED = mavlink2.MAV_FRAME_BODY_OFFSET_NED  # 9


class Autopilot(enum.Enum):
    PX4 = "px4"
    ARDUPILOT = "ardupilot"

    @property
    def policy(self) -> FlavorPolicy:
        return POLICIES[self]

    @property
    def mav_autopilot(self) -> int:
        """HEARTBEAT.autopilot value (MAV_AUTOPILOT)."""
        return POLICIES[self].mav_autopilot

    @classmethod
    def from_heartbeat(cls, mav_autopilot: int) -> Autopilot | None:
        """The flavor announced by a HEARTBEAT, or None for any other MAV_AUTOPILOT (a GCS, a
        generic or unsupported autopilot): never another flavor's numbers."""
        for policy in POLICIES.values():
            if policy.mav_autopilot == mav_autopilot:
                return policy.autopilot
        return None


class EngageStep(enum.Enum):
    """One step of `engage: auto`; the daemon waits for each step's effect before the next."""

    PRESTREAM = "prestream"  # stream hold setpoints for engage.prestream_s first
    SET_OFFBOARD_MODE = "set_offboard_mode"  # DO_SET_MODE to the offboard mode, wait for it
    ARM = "arm"  # arm (retried while refused), wait for the HEARTBEAT to show it
    TAKEOFF_COMMAND = "takeoff_command"  # MAV_CMD_NAV_TAKEOFF to the mission altitude


class ModeEncoding(enum.Enum):
    """How a mode name becomes HEARTBEAT.custom_mode and DO_SET_MODE parameters."""

    PX4_MAIN_SUB = "px4_main_sub"  # custom_mode = main << 16 | sub << 24; params (base, main, sub)
    NUMBER = "number"  # custom_mode = the mode number; params (1, number, 0)


@dataclass(frozen=True)
class FlavorPolicy:
    """Everything the companion (and the vehicle's protocol side) does differently per flavor."""

    autopilot: Autopilot
    mav_autopilot: int  # HEARTBEAT.autopilot
    modes: Mapping[str, tuple[int, int]]  # name -> (main or number, sub)
    mode_encoding: ModeEncoding
    offboard_mode: str  # the mode in which the autopilot obeys companion setpoints
    hold_mode: str  # where the companion asks the vehicle to go when it stops guiding
    land_mode: str
    rtl_mode: str
    engage_steps: tuple[EngageStep, ...]  # `engage: auto`, in order
    # Setpoints streamed while waiting for a pilot's engagement and while engaging: the
    # autopilot refuses its offboard mode without recent setpoints.
    offboard_needs_setpoints: bool
    takeoff_by_command: bool  # NAV_TAKEOFF climbs on its own (else: climb with setpoints)
    streams_unasked: bool  # sends LOCAL_POSITION_NED before any SET_MESSAGE_INTERVAL
    unused_command_param: float  # COMMAND_LONG params not used: NaN (PX4) or 0 (ArduPilot)
    setpoint_loss_param: str  # how long setpoints may stop before the failsafe [s]
    setpoint_loss_default_s: float
    loss_action_param: str | None  # what the failsafe does, where a parameter says
    params_bytewise: bool  # integer PARAM_VALUEs carry the int's bytes in the float (PX4)
    sitl_transport: str  # "udp" or "tcp"
    sitl_port: Callable[[int], int]  # instance -> the port a companion connects to
    sitl_source_port: Callable[[int], int | None]  # instance -> the vehicle's own UDP port
    sitl_system_id: Callable[[int], int]  # instance -> MAV_SYS_ID of the stock start-up

    def custom_mode(self, mode: str) -> int:
        """HEARTBEAT.custom_mode of a mode name; raises UnknownModeError."""
        try:
            main, sub = self.modes[mode]
        except KeyError:
            raise UnknownModeError(f"{self.autopilot.value} has no mode {mode!r}") from None
        if self.mode_encoding is ModeEncoding.PX4_MAIN_SUB:
            return (main << 16) | (sub << 24)
        return main

    def mode_name(self, custom_mode: int) -> str:
        """Mode name of a HEARTBEAT.custom_mode; "UNKNOWN(<n>)" when not in the table."""
        if self.mode_encoding is ModeEncoding.PX4_MAIN_SUB:
            main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
            for name, (m, s) in self.modes.items():
                # PX4 leaves sub_mode undefined outside AUTO: a main-only mode matches any sub.
                if m == main and (s == sub or (main != _PX4_MAIN["AUTO"] and s == 0)):
                    return name
        else:
            for name, (number, _) in self.modes.items():
                if number == custom_mode:
                    return name
        return f"UNKNOWN({custom_mode})"

    def set_mode_params(self, mode: str, *, armed: bool) -> tuple[float, ...]:
        """param1..param7 of MAV_CMD_DO_SET_MODE (176).

        PX4: param1 = CUSTOM_MODE_ENABLED (| SAFETY_ARMED when armed), param2 main, param3 sub.
        ArduPilot: param1 = 1, param2 = mode number. Unused params are `unused_command_param`.
        """
        main, sub = self.modes.get(mode, (None, None))
        if main is None:
            raise UnknownModeError(f"{self.autopilot.value} has no mode {mode!r}")
        u = self.unused_command_param
        if self.mode_encoding is ModeEncoding.PX4_MAIN_SUB:
            base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            if armed:
                base |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
            return (float(base), float(main), float(sub), u, u, u, u)
        return (1.0, float(main), 0.0, u, u, u, u)

    def mode_from_set_mode_params(self, param1: float, param2: float, param3: float) -> str:
        """Inverse of set_mode_params (used by the vehicle); raises UnknownModeError."""
        if not (int(param1) & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            raise UnknownModeError("DO_SET_MODE without CUSTOM_MODE_ENABLED is not supported")
        main = int(param2)
        if self.mode_encoding is ModeEncoding.PX4_MAIN_SUB:
            sub = 0 if math.isnan(param3) else int(param3)
            for name, (m, s) in self.modes.items():
                if m == main and s == sub:
                    return name
            raise UnknownModeError(f"{self.autopilot.value} has no mode main={main} sub={sub}")
        name = self.mode_name(main)
        if name.startswith("UNKNOWN"):
            raise UnknownModeError(f"{self.autopilot.value} has no mode {main}")
        return name


# PX4: custom_mode = (main << 16) | (sub << 24)
_PX4_MAIN = {
    "MANUAL": 1,
    "ALTCTL": 2,
    "POSCTL": 3,
    "AUTO": 4,
    "ACRO": 5,
    "OFFBOARD": 6,
    "STABILIZED": 7,
}
_PX4_AUTO_SUB = {"READY": 1, "TAKEOFF": 2, "LOITER": 3, "MISSION": 4, "RTL": 5, "LAND": 6}
_PX4_MODES: dict[str, tuple[int, int]] = {
    name: (main, 0) for name, main in _PX4_MAIN.items() if name != "AUTO"
}
_PX4_MODES.update({f"AUTO.{sub}": (_PX4_MAIN["AUTO"], n) for sub, n in _PX4_AUTO_SUB.items()})

_ARDUCOPTER_MODES = {
    "STABILIZE": 0,
    "ACRO": 1,
    "ALT_HOLD": 2,
    "AUTO": 3,
    "GUIDED": 4,
    "LOITER": 5,
    "RTL": 6,
    "CIRCLE": 7,
    "LAND": 9,
    "POSHOLD": 16,
    "BRAKE": 17,
    "GUIDED_NOGPS": 20,
    "SMART_RTL": 21,
}

_E = EngageStep
POLICIES: dict[Autopilot, FlavorPolicy] = {
    Autopilot.PX4: FlavorPolicy(
        autopilot=Autopilot.PX4,
        mav_autopilot=mavlink2.MAV_AUTOPILOT_PX4,
        modes=_PX4_MODES,
        mode_encoding=ModeEncoding.PX4_MAIN_SUB,
        offboard_mode="OFFBOARD",
        hold_mode="AUTO.LOITER",
        land_mode="AUTO.LAND",
        rtl_mode="AUTO.RTL",
        # PX4 climbs in OFFBOARD with setpoints; the mode switch wants a fresh setpoint.
        engage_steps=(_E.PRESTREAM, _E.SET_OFFBOARD_MODE, _E.ARM),
        offboard_needs_setpoints=True,
        takeoff_by_command=False,
        streams_unasked=True,
        unused_command_param=math.nan,
        setpoint_loss_param="COM_OF_LOSS_T",
        setpoint_loss_default_s=1.0,
        loss_action_param="COM_OBL_RC_ACT",
        params_bytewise=True,
        # instance N sends from 14580+N to 14540+N; the stock rcS sets MAV_SYS_ID = N+1
        sitl_transport="udp",
        sitl_port=lambda n: 14540 + n,
        sitl_source_port=lambda n: 14580 + n,
        sitl_system_id=lambda n: n + 1,
    ),
    Autopilot.ARDUPILOT: FlavorPolicy(
        autopilot=Autopilot.ARDUPILOT,
        mav_autopilot=mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
        modes={name: (number, 0) for name, number in _ARDUCOPTER_MODES.items()},
        mode_encoding=ModeEncoding.NUMBER,
        offboard_mode="GUIDED",
        hold_mode="BRAKE",
        land_mode="LAND",
        rtl_mode="RTL",
        # ArduCopter takes off in GUIDED with NAV_TAKEOFF, and arms only in an armable mode.
        engage_steps=(_E.SET_OFFBOARD_MODE, _E.ARM, _E.TAKEOFF_COMMAND),
        offboard_needs_setpoints=False,
        takeoff_by_command=True,
        streams_unasked=False,
        unused_command_param=0.0,
        setpoint_loss_param="GUID_TIMEOUT",
        setpoint_loss_default_s=3.0,
        loss_action_param=None,  # GUIDED brakes to a stop after GUID_TIMEOUT
        params_bytewise=False,
        # instance N serves SERIAL0 on TCP 5760+10N; SYSID_THISMAV stays 1
        sitl_transport="tcp",
        sitl_port=lambda n: 5760 + 10 * n,
        sitl_source_port=lambda n: None,
        sitl_system_id=lambda n: 1,
    ),
}
assert set(POLICIES) == set(Autopilot), "every Autopilot member needs a policy row"


@dataclass(frozen=True)
class FlavorModes:
    """The modes the companion uses on one autopilot flavor (a view of its policy row)."""

    offboard: str
    hold: str
    land: str
    rtl: str


FLAVOR_MODES = {
    ap: FlavorModes(p.offboard_mode, p.hold_mode, p.land_mode, p.rtl_mode)
    for ap, p in POLICIES.items()
}


class UnknownModeError(ValueError):
    pass


def mode_names(autopilot: Autopilot) -> tuple[str, ...]:
    return tuple(POLICIES[autopilot].modes)


def custom_mode_for(autopilot: Autopilot, mode: str) -> int:
    """HEARTBEAT.custom_mode of a mode name ("OFFBOARD", "AUTO.LOITER", "GUIDED", ...)."""
    return POLICIES[autopilot].custom_mode(mode)


def mode_name(autopilot: Autopilot, custom_mode: int) -> str:
    """Mode name of a HEARTBEAT.custom_mode; "UNKNOWN(<n>)" when not in the table."""
    return POLICIES[autopilot].mode_name(custom_mode)


def set_mode_params(autopilot: Autopilot, mode: str, *, armed: bool) -> tuple[float, ...]:
    """param1..param7 of MAV_CMD_DO_SET_MODE (176) for this flavor."""
    return POLICIES[autopilot].set_mode_params(mode, armed=armed)


def mode_from_set_mode_params(
    autopilot: Autopilot, param1: float, param2: float, param3: float
) -> str:
    """Inverse of set_mode_params (used by the vehicle); raises UnknownModeError."""
    return POLICIES[autopilot].mode_from_set_mode_params(param1, param2, param3)
