"""Missions with geodetic fields (origin_lla, position_lla, center_lla), placed with pyproj."""

from __future__ import annotations

import math

import pytest
from numpy.testing import assert_allclose

from genex_companion.geodesy import GeodeticPoint, LocalFrame, geodesic_distance_m
from genex_companion.mission import (
    MissionError,
    parse_mission,
    parse_mission_text,
    place_mission,
)

ORIGIN = GeodeticPoint(47.397742, 8.545594, 488.0)
WGS84 = LocalFrame(ORIGIN, "wgs84")


def _lla(north_m: float, east_m: float, up_m: float | None = None) -> list[float]:
    lat, lon, alt = WGS84.to_geodetic([north_m, east_m, -(up_m or 0.0)])
    return [float(lat), float(lon)] + ([float(alt)] if up_m is not None else [])


def _mission(frame: str = "enu", **over) -> dict:
    data = {
        "name": "geo",
        "frame": frame,
        "origin_lla": [ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m],
        "start": {"position_lla": _lla(0, 0), "speed_m_s": 5, "heading_deg": 90},
        "destination": {"position_lla": _lla(45, 25), "heading_deg": 0},
        "obstacles": [
            {"center_lla": _lla(27, 20), "radius_m": 5},
            {"center_m": [10, 25], "radius_m": 4},
        ],
    }
    data.update(over)
    return data


def test_geodetic_fields_become_metres_about_the_origin():
    # GIVEN the paper's two-obstacle map written in lat/lon about an origin (one obstacle metric)
    mission = parse_mission(_mission(), "geo.yaml")
    # THEN positions land where the geodesics put them, mixed with the metric entry
    assert_allclose(mission.start.position_m, (0.0, 0.0), atol=1e-6)
    assert_allclose(mission.destination.position_m, (25.0, 45.0), atol=1e-6)
    assert_allclose(mission.obstacles[0].center_m, (20.0, 27.0), atol=1e-6)
    assert mission.obstacles[1].center_m == (10.0, 25.0)
    assert mission.geodetic.origin == ORIGIN and mission.geodetic.frame.model == "wgs84"
    lat, lon = _lla(27, 20)
    assert math.hypot(*mission.obstacles[0].center_m) == pytest.approx(
        geodesic_distance_m(ORIGIN, GeodeticPoint(lat, lon)), abs=1e-6
    )


def test_ned_files_get_north_east_and_3d_altitudes():
    data = _mission(
        "ned",
        start={"position_lla": _lla(0, 0, 2.0), "speed_m_s": 5, "heading_deg": 0, "pitch_deg": 0},
        destination={"position_lla": _lla(45, 25, 20.0), "heading_deg": 90, "pitch_deg": 0},
        obstacles=[{"center_lla": _lla(27, 20, 10.0), "radius_m": 5}],
    )
    mission = parse_mission(data, "geo3d.yaml")
    # the math frame is ENU whatever the file's frame: altitude above the origin is +z
    assert mission.dim == 3
    assert_allclose(mission.obstacles[0].center_m, (20.0, 27.0, 10.0), atol=1e-6)
    assert_allclose(mission.destination.position_m, (25.0, 45.0, 20.0), atol=1e-6)


def test_placing_again_about_the_vehicles_frame():
    # GIVEN the parsed mission's geodetic fields and PX4's frame about a shifted origin
    mission = parse_mission(_mission(), "geo.yaml")
    shifted = GeodeticPoint(*_lla(-10.0, 5.0), ORIGIN.alt_m)
    again = place_mission(mission, LocalFrame(shifted, "px4"))
    # THEN the geodetic entries move by the origin's shift (within PX4's sphere, 0.3 %) and the
    # metric one stays put
    assert_allclose(again.obstacles[0].center_m, (15.0, 37.0), atol=0.15)
    assert again.obstacles[1].center_m == (10.0, 25.0)
    assert again.geodetic.frame.model == "px4"


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"origin_lla": None}, "origin_lla: expected a list of 3 numbers"),
        ({"origin_lla": [95, 8, 0]}, r"origin_lla: expected a valid \[lat, lon, alt\]"),
        ({"obstacles": [{"center_lla": [47.4, 8.5], "center_m": [1, 2], "radius_m": 1}]},
         r"obstacles\[0\].center_lla: expected either center_m or center_lla, not both"),
        ({"obstacles": [{"center_lla": [47.4, 198.5], "radius_m": 1}]},
         r"obstacles\[0\].center_lla\[1\]: expected a longitude in -180..180 degrees"),
        ({"destination": {"position_lla": "here", "heading_deg": 0}},
         "destination.position_lla: expected a list of 2 or 3 numbers"),
    ],
)  # fmt: skip
def test_bad_geodetic_fields_name_the_field(change, message):
    with pytest.raises(MissionError, match=message) as info:
        parse_mission(_mission(**change), "bad.yaml")
    assert str(info.value).startswith("bad.yaml: ")


def test_lla_without_origin_and_vehicle_origin_offline():
    data = _mission()
    del data["origin_lla"]
    with pytest.raises(MissionError, match="origin_lla: expected this key when positions"):
        parse_mission(data, "no-origin.yaml")
    with pytest.raises(MissionError, match="`vehicle` is known only once connected"):
        parse_mission(_mission(origin_lla="vehicle"), "vehicle.yaml")
    # with the vehicle's frame given, it loads
    mission = parse_mission(_mission(origin_lla="vehicle"), "vehicle.yaml", local_frame=WGS84)
    assert mission.geodetic.origin is None
    assert_allclose(mission.obstacles[0].center_m, (20.0, 27.0), atol=1e-6)


def test_metric_missions_are_untouched():
    text = "name: m\nstart: {position_m: [0, 0], speed_m_s: 5, heading_deg: 0}\n" \
           "destination: {position_m: [9, 9], heading_deg: 0}\n"  # fmt: skip
    assert parse_mission_text(text, "m.yaml").geodetic is None


def test_placing_about_another_origin_rechecks_the_geometry():
    # GIVEN a geodetic mission: start at the file's origin (lat/lon), obstacle 2 in metres at
    # (10 E, 25 N) of whatever origin the vehicle has
    mission = parse_mission(_mission(), "geo.yaml")
    # WHEN placed about a vehicle origin 25 m S, 10 m W of the file's: the start's lat/lon is
    # then at (10 E, 25 N) of the vehicle's origin, the centre of the metric obstacle
    shifted = GeodeticPoint(*_lla(-25.0, -10.0), ORIGIN.alt_m)
    # THEN the placement is refused with the field, as a file written that way would be
    with pytest.raises(MissionError, match=r"^geo\.yaml: start\.position_m: expected a point "
                       r"outside every obstacle, but it is inside obstacles\[1\]"):  # fmt: skip
        place_mission(mission, LocalFrame(shifted, "wgs84"))


def test_the_model_keeps_latitudes_not_the_file():
    # GIVEN a geodetic mission  THEN its model holds the lat/lon it needs to be placed again
    mission = parse_mission(_mission(), "geo.yaml")
    geo = mission.geodetic
    assert geo.start_lla == tuple(_lla(0, 0)) and geo.destination_lla == tuple(_lla(45, 25))
    assert geo.obstacle_lla[0] == tuple(_lla(27, 20)) and geo.obstacle_lla[1] is None
    assert not hasattr(geo, "raw")
