"""The one place where the mission frame meets MAVLink's local NED frame.

Mission files are in ENU (x east, y north, z up) or NED (x north, y east, z down);
the guidance core works in the mission's *math frame*, which is always ENU-like
(z up, heading measured from +x towards +y), as in the paper. MAVLink
LOCAL_POSITION_NED / SET_POSITION_TARGET_LOCAL_NED are NED.

ENU <-> NED is the same swap both ways: (a, b, c) -> (b, a, -c).
"""

from __future__ import annotations

import numpy as np

_SWAP = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def enu_to_ned(vec_enu: np.ndarray) -> np.ndarray:
    """ENU vector(s), shape (3,) or (N, 3), to NED (same units)."""
    return np.asarray(vec_enu, dtype=float) @ _SWAP.T


def ned_to_enu(vec_ned: np.ndarray) -> np.ndarray:
    """NED vector(s), shape (3,) or (N, 3), to ENU (same units)."""
    return np.asarray(vec_ned, dtype=float) @ _SWAP.T


def enu_to_ned_xyz(x: float, y: float, z: float) -> tuple[float, float, float]:
    """One ENU vector to NED as plain floats (the per-sample path, where a numpy call on three
    numbers costs more than the swap; 0.0 - z, as the matrix product gives, not -0.0)."""
    return (float(y), float(x), 0.0 - float(z))


ned_to_enu_xyz = enu_to_ned_xyz  # the same swap


def heading_enu_rad_to_yaw_ned_rad(heading_enu_rad: float) -> float:
    """Math heading (from east, counter-clockwise) to compass yaw (from north, clockwise)."""
    return float(np.arctan2(np.cos(heading_enu_rad), np.sin(heading_enu_rad)))


def yaw_ned_rad_to_heading_enu_rad(yaw_ned_rad: float) -> float:
    """Compass yaw (from north, clockwise) to math heading (from east, counter-clockwise)."""
    return float(np.arctan2(np.cos(yaw_ned_rad), np.sin(yaw_ned_rad)))
