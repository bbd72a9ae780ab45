"""Mission files (docs/missions.md): the model, its loading and its geodetic placement.

- mission.model: the frozen dataclasses (math frame, units in names) and MissionError;
- mission.loading: file -> YAML (genex_companion.files) -> validated Mission;
- mission.checks: the geometric checks shared by loading and placement;
- mission.placement: `*_lla` fields -> metres about a geodesy.LocalFrame.
"""

from genex_companion.mission.loading import load_mission, parse_mission, parse_mission_text
from genex_companion.mission.model import (
    DEFAULT_ALTITUDE_M,
    FRAMES,
    MAX_COORDINATE_M,
    MAX_LEG_M,
    MAX_MAGNITUDE,
    MAX_OBSTACLES,
    MAX_SAFETY_RADIUS_M,
    Destination,
    GeodeticMission,
    Mission,
    MissionError,
    SimulationParams,
    StartState,
    VehicleParams,
    heading_to_file_frame_rad,
    vectors_to_file_frame,
)
from genex_companion.mission.placement import place_mission

__all__ = [
    "DEFAULT_ALTITUDE_M", "FRAMES", "MAX_COORDINATE_M", "MAX_LEG_M", "MAX_MAGNITUDE",
    "MAX_OBSTACLES", "MAX_SAFETY_RADIUS_M", "Destination", "GeodeticMission", "Mission",
    "MissionError", "SimulationParams", "StartState", "VehicleParams",
    "heading_to_file_frame_rad", "load_mission", "parse_mission", "parse_mission_text",
    "place_mission", "vectors_to_file_frame",
]  # fmt: skip
