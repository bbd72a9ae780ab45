"""Geodetic <-> local NED with pyproj, against known points and the autopilots' own formulas."""

from __future__ import annotations

import math

import numpy as np
import pyproj
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from genex_companion.geodesy import (
    MODELS,
    GeodeticPoint,
    LocalFrame,
    flat_earth_error,
    geodesic_distance_m,
    model_for_autopilot,
    model_mismatch_m,
    parse_lla,
)

ZURICH = GeodeticPoint(47.397742, 8.545594, 488.0)  # PX4 SITL's default home
CANBERRA = GeodeticPoint(-35.363261, 149.165230, 584.0)  # ArduPilot SITL's default home
WGS84 = pyproj.Geod(ellps="WGS84")
WGS84_A_M = 6378137.0


def px4_map_projection(origin: GeodeticPoint, lat_deg: float, lon_deg: float):
    """PX4's MapProjection::project (lib/geo), transcribed: spherical azimuthal equidistant."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    lat0, lon0 = math.radians(origin.lat_deg), math.radians(origin.lon_deg)
    arg = math.sin(lat0) * math.sin(lat) + math.cos(lat0) * math.cos(lat) * math.cos(lon - lon0)
    c = math.acos(max(-1.0, min(1.0, arg)))
    k = c / math.sin(c) if abs(c) > 0 else 1.0
    x = k * (math.cos(lat0) * math.sin(lat) - math.sin(lat0) * math.cos(lat) * math.cos(lon - lon0))
    y = k * math.cos(lat) * math.sin(lon - lon0)
    return x * 6371000.0, y * 6371000.0


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("origin", [ZURICH, CANBERRA])
def test_the_origin_maps_to_zero_and_altitude_is_minus_z(model, origin):
    frame = LocalFrame(origin, model)
    assert_allclose(frame.to_ned(origin.lat_deg, origin.lon_deg, origin.alt_m), 0.0, atol=1e-6)
    # 30 m above the origin is z = -30 in NED, +30 up in ENU
    assert_allclose(frame.to_ned(origin.lat_deg, origin.lon_deg, origin.alt_m + 30)[2], -30.0)
    assert_allclose(frame.to_enu(origin.lat_deg, origin.lon_deg, origin.alt_m + 30)[2], 30.0)


@pytest.mark.parametrize("azimuth_deg", [0.0, 90.0, 180.0, 270.0, 33.0])
def test_wgs84_frame_keeps_geodesic_distance_and_bearing_from_the_origin(azimuth_deg):
    # GIVEN a point 1234.5 m from the origin along a geodesic (Karney's algorithm in pyproj.Geod)
    lon, lat, _ = WGS84.fwd(ZURICH.lon_deg, ZURICH.lat_deg, azimuth_deg, 1234.5)
    # WHEN converted to the local frame
    north, east, _ = LocalFrame(ZURICH, "wgs84").to_ned(lat, lon, ZURICH.alt_m)
    # THEN it lies at exactly that distance and compass bearing
    a = math.radians(azimuth_deg)
    assert_allclose([north, east], [1234.5 * math.cos(a), 1234.5 * math.sin(a)], atol=1e-6)


def test_ltp_against_the_closed_form_ecef_point():
    # GIVEN the tangent plane at (0 N, 0 E, 0 m): the point (0 N, 90 E, 0 m) has ECEF (0, a, 0)
    frame = LocalFrame(GeodeticPoint(0.0, 0.0, 0.0), "ltp")
    # THEN in ENU it is a metres east and a metres below the plane
    assert_allclose(frame.to_enu(0.0, 90.0, 0.0), [WGS84_A_M, 0.0, -WGS84_A_M], atol=1e-6)


def test_ltp_drop_below_the_plane_is_d2_over_2r():
    # GIVEN a point 10 km north at the origin's altitude
    lon, lat, _ = WGS84.fwd(ZURICH.lon_deg, ZURICH.lat_deg, 0.0, 10_000.0)
    up = LocalFrame(ZURICH, "ltp").to_enu(lat, lon, ZURICH.alt_m)[2]
    # THEN it sits ~d^2/(2 M) below the tangent plane, M the meridian radius of curvature
    e2 = 6.69437999014e-3
    sin2 = math.sin(math.radians(ZURICH.lat_deg)) ** 2
    meridian_m = WGS84_A_M * (1 - e2) / (1 - e2 * sin2) ** 1.5
    assert up == pytest.approx(-(10_000.0**2) / (2 * (meridian_m + ZURICH.alt_m)), rel=1e-3)


@settings(max_examples=60, deadline=None)
@given(
    north_m=st.floats(-20_000, 20_000),
    east_m=st.floats(-20_000, 20_000),
    origin=st.sampled_from([ZURICH, CANBERRA, GeodeticPoint(0.1, -179.99, 0.0)]),
)
def test_px4_model_is_px4s_own_projection(north_m, east_m, origin):
    # GIVEN any point within 20 km of the origin (also across the antimeridian)
    lat, lon, _ = LocalFrame(origin, "wgs84").to_geodetic([north_m, east_m, 0.0])
    lon = (float(lon) + 180.0) % 360.0 - 180.0
    # WHEN projected with the px4 model  THEN it matches PX4's MapProjection to a millimetre
    got = LocalFrame(origin, "px4").to_ned(lat, lon, origin.alt_m)
    assert_allclose(got[:2], px4_map_projection(origin, float(lat), lon), atol=1e-3)


def test_ardupilot_model_uses_ardupilots_scaling_constants():
    # ArduPilot: LOCATION_SCALING_FACTOR = 0.011131884502145034 m per 1e-7 deg, east scaled by
    # cos(mean latitude)
    frame = LocalFrame(CANBERRA, "ardupilot")
    north, east, _ = frame.to_ned(CANBERRA.lat_deg + 1e-3, CANBERRA.lon_deg + 1e-3, CANBERRA.alt_m)
    assert north == pytest.approx(0.011131884502145034 * 1e4, rel=1e-9)
    mean_lat = math.radians(CANBERRA.lat_deg + 0.5e-3)
    assert east == pytest.approx(0.011131884502145034 * 1e4 * math.cos(mean_lat), rel=1e-9)


@pytest.mark.parametrize("model", MODELS)
def test_round_trip_local_geodetic_local(model):
    frame = LocalFrame(CANBERRA, model)
    ned = np.array([[0.0, 0.0, 0.0], [850.0, -420.0, -35.0], [-3000.0, 2500.0, 12.0]])
    lat, lon, alt = frame.to_geodetic(ned)
    assert_allclose(frame.to_ned(lat, lon, alt), ned, atol=1e-6)


def test_anchor_at_home_places_home_at_its_local_position():
    # GIVEN only HOME_POSITION: home's lat/lon/alt and its local NED position (10, -5, -1)
    home = GeodeticPoint(47.4, 8.55, 500.0)
    frame = LocalFrame(home, "px4", anchor_ned_m=(10.0, -5.0, -1.0))
    # THEN home maps there, and a point 100 m north of home 100 m further north
    assert_allclose(frame.to_ned(47.4, 8.55, 500.0), [10.0, -5.0, -1.0])
    lat, lon, _ = frame.to_geodetic([110.0, -5.0, -1.0])
    assert geodesic_distance_m(home, GeodeticPoint(float(lat), float(lon))) == pytest.approx(
        100.0,
        rel=3e-3,  # PX4's sphere vs the ellipsoid (see the mismatch test)
    )


def test_flat_earth_error_of_the_projection_grows_with_the_cube_of_the_size():
    # WHEN measured for 1 km and 10 km missions about Zurich
    small = flat_earth_error(1_000.0, ZURICH, "wgs84")
    large = flat_earth_error(10_000.0, ZURICH, "wgs84")
    # THEN a 1 km mission is off by micrometres, 10 km by millimetres (numbers in the docs)
    assert small.horizontal_m < 1e-5
    assert 1e-3 < large.horizontal_m < 1e-2
    assert large.horizontal_m / small.horizontal_m == pytest.approx(1000.0, rel=0.05)
    assert small.vertical_m == 0.0


def test_an_autopilots_sphere_differs_from_the_ellipsoid_by_tenths_of_a_percent():
    # GIVEN PX4's sphere (R = 6371 km) at Zurich: east-west distances scale by R / N(lat)
    e2 = 6.69437999014e-3
    prime_vertical_m = WGS84_A_M / math.sqrt(1 - e2 * math.sin(math.radians(ZURICH.lat_deg)) ** 2)
    expected = 1.0 - 6371000.0 / prime_vertical_m
    # THEN the flat-earth error of the px4 frame is that fraction of the mission's size ...
    assert flat_earth_error(1_000.0, ZURICH, "px4").relative == pytest.approx(expected, rel=0.02)
    # ... and converting with the true ellipsoid instead misplaces a point 1 km out by ~2.9 m
    assert model_mismatch_m(1_000.0, ZURICH, "wgs84", "px4") == pytest.approx(
        1_000.0 * expected, rel=0.02
    )


def test_model_names_and_bad_input():
    assert model_for_autopilot("PX4") == "px4"
    assert model_for_autopilot("ardupilot") == "ardupilot"
    with pytest.raises(ValueError, match="expected px4 or ardupilot"):
        model_for_autopilot("betaflight")
    with pytest.raises(ValueError, match="projection model"):
        LocalFrame(ZURICH, "flat")
    assert parse_lla("47.1, 8.5, 400") == GeodeticPoint(47.1, 8.5, 400.0)
    assert parse_lla("47.1,8.5") == GeodeticPoint(47.1, 8.5, 0.0)
    for text, message in [
        ("47.1", "LAT,LON"),
        ("a,b", "numbers"),
        ("95,8,0", "latitude"),
        ("47,200", "longitude"),
        ("nan,8", "finite"),
    ]:
        with pytest.raises(ValueError, match=message):
            parse_lla(text)
