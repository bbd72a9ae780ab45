"""The validated mission: frozen dataclasses in the math frame (x east, y north, z up, heading
from +x toward +y, pitch up positive), with the file's frame kept for outputs the user compares
with the file. Built by mission.loading; placed about another origin by mission.placement."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from genex_companion import frames
from genex_companion.core.gates import Gate
from genex_companion.core.geometry import Obstacle, direction_from_angles
from genex_companion.core.guidance import GuidanceParams
from genex_companion.files.errors import FileError

if TYPE_CHECKING:  # geodesy pulls in pyproj: only geodetic missions need it
    from genex_companion.geodesy import GeodeticPoint, LocalFrame

DEFAULT_ALTITUDE_M = 10.0
# Any number in a mission is at most this big: beyond it products in the law overflow (and no
# real parameter is near it).
MAX_MAGNITUDE = 1e6
# Positions are in a local frame about the mission's (or the EKF's) origin [m].
MAX_COORDINATE_M = 1e5
# Start to destination [m]: far beyond any obstacle-avoidance leg; it bounds the planner's
# fly-outs (their step count grows with the leg's length).
MAX_LEG_M = 1e4
# A barrier zone is metres to tens of metres (the paper: 5 and 9 m); the planner's detour
# points stand off by it, so a huge one sends its fly-outs kilometres away.
MAX_SAFETY_RADIUS_M = 1e3
# Obstacles in one mission (fence circles included, on the vehicle): the paper's maps hold 6 to
# 12; the planner's gate graph grows with the number of obstacle pairs.
MAX_OBSTACLES = 200
FRAMES = ("enu", "ned")


class MissionError(FileError):
    """A mission file that cannot be flown as written. str() is one line: file, field, expected."""


@dataclass(frozen=True)
class StartState:
    """position_m [m], speed_m_s [m/s] (> 0), heading_rad (math frame), pitch_rad (0 in 2D)."""

    position_m: tuple[float, ...]
    speed_m_s: float
    heading_rad: float
    pitch_rad: float = 0.0

    @property
    def direction(self) -> tuple[float, ...]:
        return direction_from_angles(len(self.position_m), self.heading_rad, self.pitch_rad)

    @property
    def velocity_m_s(self) -> tuple[float, ...]:
        return tuple(self.speed_m_s * d for d in self.direction)


@dataclass(frozen=True)
class Destination:
    """position_m [m]; the final heading_rad / pitch_rad (math frame) to arrive with."""

    position_m: tuple[float, ...]
    heading_rad: float
    pitch_rad: float = 0.0

    @property
    def direction(self) -> tuple[float, ...]:
        return direction_from_angles(len(self.position_m), self.heading_rad, self.pitch_rad)


@dataclass(frozen=True)
class VehicleParams:
    """width_m: the vehicle's span [m]; margin_m: extra room a gap must leave [m].
    A gap narrower than width_m + margin_m is not a gate."""

    width_m: float = 0.5
    margin_m: float = 0.3

    @property
    def min_gap_m(self) -> float:
        return self.width_m + self.margin_m


@dataclass(frozen=True)
class SimulationParams:
    """Offline simulation settings: dt_s [s] RK4 step; t_max_s [s] (None: from the route
    length); reach_tolerance_m [m]: largest miss distance that counts as reached."""

    dt_s: float = 0.001
    t_max_s: float | None = None
    reach_tolerance_m: float = 0.5


@dataclass(frozen=True)
class GeodeticMission:
    """The `*_lla` fields of a mission, kept so that the daemon can place them again about the
    vehicle's own EKF origin with the autopilot's projection (mission.placement.place_mission).

    origin: the file's origin_lla (None for `origin_lla: vehicle`). frame: the LocalFrame the
    metric positions were computed in. start_lla / destination_lla: [lat_deg, lon_deg(, alt_m
    AMSL)] as written, or None when given in metres. obstacle_lla: per obstacle (file order)
    its center_lla, or None.
    """

    origin: GeodeticPoint | None
    frame: LocalFrame
    start_lla: tuple[float, ...] | None = None
    destination_lla: tuple[float, ...] | None = None
    obstacle_lla: tuple[tuple[float, ...] | None, ...] = ()


@dataclass(frozen=True)
class Mission:
    """A validated mission, math frame. route: gates forced by the file (None: the planner
    chooses). altitude_m: the height a 2D mission is flown at by the daemon [m, up]."""

    name: str
    dim: int
    frame: str
    start: StartState
    destination: Destination
    obstacles: tuple[Obstacle, ...]
    altitude_m: float
    guidance: GuidanceParams
    vehicle: VehicleParams
    simulation: SimulationParams
    route: tuple[Gate, ...] | None = None
    source: str = field(default="<mission>", compare=False)
    geodetic: GeodeticMission | None = field(default=None, compare=False)


# --- back to the file's frame (for outputs the user compares with the file) ------------------


def vectors_to_file_frame(mission: Mission, vectors_m: Any) -> Any:
    """Math-frame vector(s), shape (D,) or (N, D), in the frame the file was written in."""
    return frame_vectors(mission.frame, vectors_m)


def frame_vectors(frame: str, vectors_m: Any) -> Any:
    """Math-frame vector(s), shape (D,) or (N, D), in `frame` ('enu' or 'ned')."""
    import numpy as np

    v = np.asarray(vectors_m, dtype=float)
    if frame == "enu":
        return v
    if v.shape[-1] == 3:
        return frames.enu_to_ned(v)
    padded = np.concatenate([v, np.zeros((*v.shape[:-1], 1))], axis=-1)
    return frames.enu_to_ned(padded)[..., :2]


def heading_to_file_frame_rad(mission: Mission, heading_rad: Any) -> Any:
    """Math heading(s) [rad] in the file's convention (NED files: compass yaw from north)."""
    import numpy as np

    if mission.frame == "enu":
        return heading_rad
    if np.ndim(heading_rad) == 0:
        return frames.heading_enu_rad_to_yaw_ned_rad(float(heading_rad))
    # frames' converter is scalar; keep the one place for the convention
    return np.array([frames.heading_enu_rad_to_yaw_ned_rad(float(h)) for h in heading_rad])
