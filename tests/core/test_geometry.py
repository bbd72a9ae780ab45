"""Clearance: distance to the nearest surface, negative inside, 2D obstacles as cylinders."""

from __future__ import annotations

import math

import pytest

from genex_companion.core.geometry import (
    Obstacle,
    clearance_m,
    direction_from_angles,
    heading_pitch_rad,
    wrap_angle_rad,
)


def test_clearance_outside_inside_and_empty():
    obs = (Obstacle((0.0, 0.0), 2.0), Obstacle((10.0, 0.0), 1.0))
    # GIVEN points outside, on a surface and inside THEN the signed distance to the nearest surface
    assert clearance_m((5.0, 0.0), obs) == pytest.approx(3.0)
    assert clearance_m((2.0, 0.0), obs) == pytest.approx(0.0)
    assert clearance_m((0.5, 0.0), obs) == pytest.approx(-1.5)
    assert clearance_m((10.0, 4.0), obs) == pytest.approx(3.0)
    assert clearance_m((1.0, 1.0), ()) == math.inf


def test_2d_obstacle_is_a_vertical_cylinder_for_3d_points():
    # GIVEN a 2D obstacle WHEN seen from a 3D point high above THEN only the horizontal
    # distance counts
    ob = (Obstacle((0.0, 0.0), 2.0),)
    assert clearance_m((0.0, 1.0, 500.0), ob) == pytest.approx(-1.0)
    assert clearance_m((5.0, 0.0, -30.0), ob) == pytest.approx(3.0)


def test_sphere_clearance_3d():
    ob = (Obstacle((1.0, 2.0, 3.0), 1.0),)
    assert clearance_m((1.0, 2.0, 7.0), ob) == pytest.approx(3.0)


def test_angles_round_trip():
    for h in (-3.0, -1.0, 0.0, 0.5, 3.1):
        for g in (-1.2, 0.0, 0.7):
            d = direction_from_angles(3, h, g)
            assert math.hypot(*d) == pytest.approx(1.0)
            assert heading_pitch_rad(d) == pytest.approx((h, g))
    assert wrap_angle_rad(3 * math.pi) == pytest.approx(math.pi)
    assert wrap_angle_rad(-math.pi) == pytest.approx(math.pi)
    assert wrap_angle_rad(0.25) == pytest.approx(0.25)


def test_segment_distance_is_the_perpendicular_inside_and_the_end_point_outside():
    from genex_companion.core.geometry import segment_distance_m

    # GIVEN the segment (0,0)-(10,0)
    # WHEN a point lies above its middle, beyond its end, or the segment is a single point
    # THEN the distance is the perpendicular, the distance to the end, the distance to the point
    assert segment_distance_m((5.0, 3.0), (0.0, 0.0), (10.0, 0.0)) == pytest.approx(3.0)
    assert segment_distance_m((13.0, 4.0), (0.0, 0.0), (10.0, 0.0)) == pytest.approx(5.0)
    origin = (0.0, 0.0, 0.0)
    assert segment_distance_m((3.0, 4.0, 0.0), origin, origin) == pytest.approx(5.0)
