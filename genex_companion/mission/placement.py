"""Geodetic placement: a mission's `*_lla` fields as metres about a geodesy.LocalFrame.

At load, about the file's origin_lla on the WGS84 ellipsoid (or a frame given by the caller);
on the vehicle, again about its EKF origin with its autopilot's projection (place_mission),
from the latitudes and longitudes the model keeps: nothing is parsed twice.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING

from genex_companion.files.fields import Fields
from genex_companion.mission.checks import check_coordinates, check_endpoints, route_gates
from genex_companion.mission.model import Mission, MissionError

if TYPE_CHECKING:  # geodesy pulls in pyproj: only geodetic missions need it
    from genex_companion.geodesy import LocalFrame


def lla_to_file_m(frame: LocalFrame, lla: Sequence[float], ned_file: bool) -> list[float]:
    """[lat_deg, lon_deg(, alt_m AMSL)] -> metres in the file's frame (ned or enu) about
    `frame`, as many components as given (a 2-component point is at the origin's height)."""
    alt = lla[2] if len(lla) == 3 else frame.origin.alt_m
    n, e, d = (float(x) for x in frame.to_ned(lla[0], lla[1], alt))
    point = [n, e, d] if ned_file else [e, n, -d]
    return point[: len(lla)]


def lla_to_math_m(frame: LocalFrame, lla: Sequence[float]) -> tuple[float, ...]:
    """[lat_deg, lon_deg(, alt_m AMSL)] -> math-frame metres (x east, y north, z up)."""
    return tuple(lla_to_file_m(frame, lla, ned_file=False))


def place_mission(mission: Mission, frame: LocalFrame) -> Mission:
    """The mission with its geodetic fields placed about `frame` (the vehicle's EKF origin and
    projection); a mission without them is returned as is. Raises MissionError when the placed
    mission breaks a geometric check (a point inside an obstacle, a gate that closed, ...)."""
    geo = mission.geodetic
    if geo is None:
        return mission
    F = Fields(mission.source, MissionError)
    start, destination = mission.start, mission.destination
    if geo.start_lla is not None:
        start = dataclasses.replace(start, position_m=lla_to_math_m(frame, geo.start_lla))
        check_coordinates(F, "start.position_lla", start.position_m)
    if geo.destination_lla is not None:
        destination = dataclasses.replace(
            destination, position_m=lla_to_math_m(frame, geo.destination_lla)
        )
        check_coordinates(F, "destination.position_lla", destination.position_m)
    obstacles = list(mission.obstacles)
    for k, lla in enumerate(geo.obstacle_lla):
        if lla is not None:
            obstacles[k] = dataclasses.replace(obstacles[k], center_m=lla_to_math_m(frame, lla))
            check_coordinates(F, f"obstacles[{k}].center_lla", obstacles[k].center_m)
    check_endpoints(F, mission.frame, start.position_m, destination.position_m, obstacles)
    route = mission.route
    if route is not None:
        route = route_gates(F, [(g.i, g.j) for g in route], obstacles, mission.vehicle.min_gap_m)
    return dataclasses.replace(
        mission, start=start, destination=destination, obstacles=tuple(obstacles), route=route,
        geodetic=dataclasses.replace(geo, frame=frame),
    )  # fmt: skip
