"""The parameters the built-in vehicle exposes over the MAVLink parameter protocol.

Each flavor has its own names, units and defaults, as on the real autopilot (ArduCopter values
read from the 4.7 SITL trace; PX4 values from the PX4 parameter reference). Only parameters
that change what the vehicle does are here; the behaviour reads them live, so a PARAM_SET
takes effect at once.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

REAL32 = mavlink2.MAV_PARAM_TYPE_REAL32
INT32 = mavlink2.MAV_PARAM_TYPE_INT32
INT16 = mavlink2.MAV_PARAM_TYPE_INT16
INT8 = mavlink2.MAV_PARAM_TYPE_INT8


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name, default (in the autopilot's own unit), MAVLink type, range, unit."""

    name: str
    default: float
    mav_type: int
    min_value: float
    max_value: float
    unit: str
    description: str


def _p(name, default, mav_type, lo, hi, unit, desc) -> ParamSpec:
    return ParamSpec(name, float(default), mav_type, float(lo), float(hi), unit, desc)


ARDUPILOT_PARAMS: tuple[ParamSpec, ...] = (
    _p("GUID_TIMEOUT", 3.0, REAL32, 0.1, 5.0, "s", "GUIDED: stop when no setpoint for this long"),
    _p("ANGLE_MAX", 3000, INT16, 1000, 8000, "cdeg", "Lean angle limit"),
    _p("WPNAV_ACCEL", 250.0, REAL32, 50, 500, "cm/s/s", "Horizontal accel of position control"),
    _p("WPNAV_ACCEL_Z", 100.0, REAL32, 50, 500, "cm/s/s", "Vertical accel of position control"),
    _p("WPNAV_SPEED", 1000.0, REAL32, 10, 2000, "cm/s", "Horizontal speed limit"),
    _p("WPNAV_SPEED_UP", 250.0, REAL32, 10, 1000, "cm/s", "Climb speed limit"),
    _p("WPNAV_SPEED_DN", 150.0, REAL32, 10, 500, "cm/s", "Descent speed limit"),
    _p("PSC_JERK_XY", 5.0, REAL32, 1, 20, "m/s/s/s", "Horizontal jerk limit"),
    _p("PILOT_ACCEL_Z", 250.0, REAL32, 50, 500, "cm/s/s", "Pilot vertical acceleration"),
    _p("PILOT_SPEED_UP", 250.0, REAL32, 50, 500, "cm/s", "Pilot climb rate"),
    _p("PILOT_SPEED_DN", 0.0, REAL32, 0, 500, "cm/s", "Pilot descent rate (0: PILOT_SPEED_UP)"),
    _p("LAND_SPEED", 50.0, REAL32, 30, 200, "cm/s", "Final landing descent rate"),
    _p(
        "LAND_SPEED_HIGH",
        0.0,
        REAL32,
        0,
        500,
        "cm/s",
        "Descent above LAND_ALT_LOW (0: WPNAV_SPEED_DN)",
    ),
    _p("LAND_ALT_LOW", 1000.0, REAL32, 100, 10000, "cm", "Altitude where LAND slows to LAND_SPEED"),
    _p("RTL_ALT", 1500.0, REAL32, 200, 300000, "cm", "RTL return altitude"),
    _p("DISARM_DELAY", 10, INT8, 0, 127, "s", "Auto-disarm on the ground after this long"),
    _p("WP_YAW_BEHAVIOR", 2, INT8, 0, 3, "", "2: face the direction of travel"),
    _p("GUID_OPTIONS", 0, INT32, 0, 1023, "", "GUIDED options bitmask"),
    _p("ARMING_CHECK", 1, INT32, 0, 1048575, "", "Pre-arm checks (0: none)"),
    _p("FS_GCS_ENABLE", 0, INT8, 0, 7, "", "GCS failsafe (not modelled)"),
    _p("MAV_SYSID", 1, INT16, 1, 255, "", "MAVLink system id (read only here)"),
    _p("MAV_GCS_SYSID", 255, INT16, 1, 255, "", "GCS system id"),
    _p("MOT_THST_HOVER", 0.365, REAL32, 0.125, 0.6875, "", "Learned hover throttle"),
    _p("FENCE_ENABLE", 0, INT8, 0, 1, "", "Fence enforcement (not modelled)"),
    _p("FENCE_TOTAL", 0, INT8, 0, 127, "", "Fence items stored"),
)

PX4_PARAMS: tuple[ParamSpec, ...] = (
    _p("COM_OF_LOSS_T", 1.0, REAL32, 0, 60, "s", "Offboard loss timeout"),
    _p("COM_OBL_RC_ACT", 0, INT32, -1, 6, "", "Offboard loss action (no RC here: Hold)"),
    _p("COM_DISARM_LAND", 2.0, REAL32, -1, 20, "s", "Auto-disarm after landing"),
    _p("COM_DISARM_PRFLT", 10.0, REAL32, -1, 20, "s", "Auto-disarm when armed but not taking off"),
    _p("MPC_ACC_HOR_MAX", 5.0, REAL32, 2, 15, "m/s^2", "Horizontal accel of velocity control"),
    _p("MPC_ACC_UP_MAX", 4.0, REAL32, 2, 15, "m/s^2", "Upward accel limit"),
    _p("MPC_ACC_DOWN_MAX", 3.0, REAL32, 2, 15, "m/s^2", "Downward accel limit"),
    _p("MPC_JERK_MAX", 8.0, REAL32, 0.5, 500, "m/s^3", "Jerk limit of velocity control"),
    _p("MPC_TILTMAX_AIR", 45.0, REAL32, 20, 89, "deg", "Tilt limit in flight"),
    _p("MPC_XY_VEL_MAX", 12.0, REAL32, 0, 20, "m/s", "Horizontal speed limit"),
    _p("MPC_Z_VEL_MAX_UP", 3.0, REAL32, 0.5, 8, "m/s", "Climb speed limit"),
    _p("MPC_Z_VEL_MAX_DN", 1.5, REAL32, 0.5, 4, "m/s", "Descent speed limit"),
    _p("MPC_TKO_SPEED", 1.5, REAL32, 1, 5, "m/s", "Takeoff climb speed"),
    _p("MPC_LAND_SPEED", 0.7, REAL32, 0.6, 4, "m/s", "Landing descent speed"),
    _p("MPC_LAND_ALT1", 10.0, REAL32, 0, 122, "m", "Landing: slow down below this altitude"),
    _p("MPC_LAND_ALT2", 5.0, REAL32, 0, 122, "m", "Landing: MPC_LAND_SPEED below this altitude"),
    _p("MPC_YAWRAUTO_MAX", 45.0, REAL32, 5, 360, "deg/s", "Yaw rate limit"),
    _p("MIS_TAKEOFF_ALT", 2.5, REAL32, 0, 80, "m", "Takeoff altitude above home"),
    _p("RTL_RETURN_ALT", 60.0, REAL32, 0, 150, "m", "RTL return altitude"),
    _p("MAV_SYS_ID", 1, INT32, 1, 250, "", "MAVLink system id (read only here)"),
)


class ParamStore:
    """Live parameter values of one vehicle; names are case-sensitive as on the wire."""

    def __init__(self, specs: tuple[ParamSpec, ...], overrides: dict[str, float] | None = None):
        self.specs = {s.name: s for s in specs}
        self.names = tuple(s.name for s in specs)
        self.values = {s.name: s.default for s in specs}
        for name, value in (overrides or {}).items():
            if name not in self.specs:
                raise KeyError(name)
            if not math.isfinite(value):  # NaN would make every timeout comparison false
                raise ValueError(f"parameter {name}: expected a finite number, got {value!r}")
            self.values[name] = float(value)

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def __contains__(self, name: str) -> bool:
        return name in self.values

    def set(self, name: str, value: float) -> float:
        """Set a known parameter (clamped to its range, integers rounded); returns the value."""
        spec = self.specs[name]
        if not math.isfinite(value):
            return self.values[name]
        value = min(max(value, spec.min_value), spec.max_value)
        if spec.mav_type != REAL32:
            value = float(round(value))
        self.values[name] = value
        return value


def wire_value(value: float, mav_type: int, *, bytewise: bool) -> float:
    """PARAM_VALUE.param_value: PX4 packs integers bytewise into the float; ArduPilot casts."""
    if bytewise and mav_type != REAL32:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(value)


def from_wire(value: float, mav_type: int, *, bytewise: bool) -> float:
    """Inverse of wire_value for PARAM_SET."""
    if bytewise and mav_type != REAL32:
        return float(struct.unpack("<i", struct.pack("<f", value))[0])
    return float(value)
