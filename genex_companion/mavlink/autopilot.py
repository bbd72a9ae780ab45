"""PX4 versus ArduPilot Copter: the one place their MAVLink differences live.

Mode numbers, how HEARTBEAT.custom_mode encodes a mode, the DO_SET_MODE parameters,
which mode the companion flies in and which mode "hold" means. Facts from
`shared/reference/mavlink-autopilots.md` and the ArduCopter 4.7 SITL trace.
"""

from __future__ import annotations

import enum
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
    def mav_autopilot(self) -> int:
        """HEARTBEAT.autopilot value (MAV_AUTOPILOT)."""
        if self is Autopilot.PX4:
            return mavlink2.MAV_AUTOPILOT_PX4
        return mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA

    @classmethod
    def from_heartbeat(cls, mav_autopilot: int) -> Autopilot | None:
        """The flavor announced by a HEARTBEAT, or None for anything else (GCS, generic)."""
        if mav_autopilot == mavlink2.MAV_AUTOPILOT_PX4:
            return cls.PX4
        if mav_autopilot == mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA:
            return cls.ARDUPILOT
        return None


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


@dataclass(frozen=True)
class FlavorModes:
    """The modes the companion uses on one autopilot flavor."""

    offboard: str  # the mode in which the autopilot obeys companion setpoints
    hold: str  # where the companion asks the vehicle to go when it stops guiding
    land: str
    rtl: str
    takeoff_in_offboard: bool  # ArduPilot takes off in GUIDED with NAV_TAKEOFF


FLAVOR_MODES = {
    Autopilot.PX4: FlavorModes("OFFBOARD", "AUTO.LOITER", "AUTO.LAND", "AUTO.RTL", False),
    Autopilot.ARDUPILOT: FlavorModes("GUIDED", "BRAKE", "LAND", "RTL", True),
}


class UnknownModeError(ValueError):
    pass


def mode_names(autopilot: Autopilot) -> tuple[str, ...]:
    table = _PX4_MODES if autopilot is Autopilot.PX4 else _ARDUCOPTER_MODES
    return tuple(table)


def custom_mode_for(autopilot: Autopilot, mode: str) -> int:
    """HEARTBEAT.custom_mode of a mode name ("OFFBOARD", "AUTO.LOITER", "GUIDED", ...)."""
    try:
        if autopilot is Autopilot.PX4:
            main, sub = _PX4_MODES[mode]
            return (main << 16) | (sub << 24)
        return _ARDUCOPTER_MODES[mode]
    except KeyError:
        raise UnknownModeError(f"{autopilot.value} has no mode {mode!r}") from None


def mode_name(autopilot: Autopilot, custom_mode: int) -> str:
    """Mode name of a HEARTBEAT.custom_mode; "UNKNOWN(<n>)" when not in the table."""
    if autopilot is Autopilot.PX4:
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        for name, (m, s) in _PX4_MODES.items():
            if m == main and (s == sub or (main != _PX4_MAIN["AUTO"] and s == 0)):
                return name
    else:
        for name, number in _ARDUCOPTER_MODES.items():
            if number == custom_mode:
                return name
    return f"UNKNOWN({custom_mode})"


def set_mode_params(autopilot: Autopilot, mode: str, *, armed: bool) -> tuple[float, ...]:
    """param1..param7 of MAV_CMD_DO_SET_MODE (176) for this flavor.

    PX4: param1 = CUSTOM_MODE_ENABLED (| SAFETY_ARMED when armed), param2 main, param3 sub;
    unused params are NaN. ArduPilot: param1 = 1, param2 = mode number, unused params 0.
    """
    if autopilot is Autopilot.PX4:
        main, sub = _PX4_MODES.get(mode, (None, None))
        if main is None:
            raise UnknownModeError(f"px4 has no mode {mode!r}")
        base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if armed:
            base |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        nan = float("nan")
        return (float(base), float(main), float(sub), nan, nan, nan, nan)
    return (1.0, float(custom_mode_for(autopilot, mode)), 0.0, 0.0, 0.0, 0.0, 0.0)


def mode_from_set_mode_params(
    autopilot: Autopilot, param1: float, param2: float, param3: float
) -> str:
    """Inverse of set_mode_params (used by the vehicle); raises UnknownModeError."""
    if not (int(param1) & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
        raise UnknownModeError("DO_SET_MODE without CUSTOM_MODE_ENABLED is not supported")
    if autopilot is Autopilot.PX4:
        main = int(param2)
        sub = 0 if param3 != param3 else int(param3)  # NaN -> 0
        for name, (m, s) in _PX4_MODES.items():
            if m == main and s == sub:
                return name
        raise UnknownModeError(f"px4 has no mode main={main} sub={sub}")
    name = mode_name(autopilot, int(param2))
    if name.startswith("UNKNOWN"):
        raise UnknownModeError(f"ardupilot has no mode {int(param2)}")
    return name
