"""The reference path (core/reference.py) and the flight monitor (core/monitor.py), pure."""

from __future__ import annotations

import math

import numpy as np
import pytest

from genex_companion.core.geometry import Obstacle
from genex_companion.core.monitor import CLEARANCE, TRACKING, FlightMonitor, MonitorLimits
from genex_companion.core.reference import build_reference


def quarter_turn_path():
    """Speed-up (0,0)->(0,5) north, then a quarter circle of radius 10 m to the east, at 2 m/s."""
    th = np.linspace(0.0, math.pi / 2, 400)
    r, v = 10.0, 2.0
    pos = np.stack([r - r * np.cos(th), 5.0 + r * np.sin(th)], axis=1)
    vel = np.stack([v * np.sin(th), v * np.cos(th)], axis=1)
    acc = np.stack([v * v / r * np.cos(th), -v * v / r * np.sin(th)], axis=1)  # centripetal
    dest = tuple(pos[-1])
    path = build_reference((0.0, 0.0), (0.0, 5.0), pos, vel, acc, np.ones(400, int), dest, 2.0)
    return path, dest


def test_reference_path_has_the_speed_up_line_the_turn_and_the_run_out():
    # GIVEN the speed-up line, a quarter circle and a 2 m run-out
    path, dest = quarter_turn_path()
    # THEN the arc lengths are the line, the line + the quarter circle, and 2 m more
    assert path.s_handover_m == pytest.approx(5.0)
    assert path.s_destination_m == pytest.approx(5.0 + 10.0 * math.pi / 2, abs=0.06)
    assert path.s_end_m == pytest.approx(path.s_destination_m + 2.0, abs=0.06)
    # AND on the turn the curvature is 1/R toward the centre, on the line it is zero
    mid = path.at(5.0 + 10.0 * math.pi / 4)
    assert math.hypot(*mid.curvature_1_m) == pytest.approx(0.1, rel=0.01)
    assert mid.tangent == pytest.approx((math.sqrt(0.5), math.sqrt(0.5)), abs=0.01)
    assert path.at(2.0).curvature_1_m == (0.0, 0.0) and path.at(2.0).tangent == (0.0, 1.0)
    # AND the run-out goes straight on east from the destination
    end = path.at(path.s_end_m)
    assert end.position_m == pytest.approx((dest[0] + 2.0, dest[1]), abs=0.01)


def test_projection_finds_the_foot_point_and_stays_in_its_window():
    path, _ = quarter_turn_path()
    # GIVEN a point 0.3 m west of the speed-up line, 3 m along it
    pr = path.project((-0.3, 3.0), 2.5, 1.0, 2.0)
    # THEN the foot point is 3 m along, 0.3 m away
    assert pr.s_m == pytest.approx(3.0) and pr.distance_m == pytest.approx(0.3)
    # AND a window that does not reach the point gives its nearest end, not a far-away match
    far = path.project((9.0, 15.0), 0.0, 0.5, 1.0)
    assert far.s_m <= 1.0 + 0.1 and far.distance_m > 10.0  # the window plus one sample


def limits(**kw) -> MonitorLimits:
    return MonitorLimits(**{"max_path_distance_m": 1.0, "min_clearance_m": 0.1, **kw})


def test_monitor_trips_when_the_vehicle_leaves_the_path():
    path, _ = quarter_turn_path()
    mon = FlightMonitor(path, (), 2, limits())
    # GIVEN the vehicle 0.5 m off the line: no trip
    assert mon.update(0.0, (0.5, 2.0), (0.0, 2.0)) is None
    assert mon.path_distance_m == pytest.approx(0.5)
    # WHEN it is 1.2 m off THEN the monitor trips once, with the distance in the reason
    trip = mon.update(0.1, (1.2, 2.2), (0.0, 2.0))
    assert trip is not None and trip.kind == TRACKING
    assert "1.20 m from the planned path" in trip.reason
    assert mon.update(0.2, (1.3, 2.4), (0.0, 2.0)) is None and mon.tripped is trip
    # AND off the path check (take-off, braking) distance is not judged
    mon2 = FlightMonitor(path, (), 2, limits())
    assert mon2.update(0.0, (5.0, 0.0), (0.0, 0.0), check_path=False) is None


def test_monitor_names_the_obstacle_a_breach_came_close_to():
    # GIVEN obstacles 1 and 2; the vehicle passes 0.05 m from obstacle 2's surface
    obs = (Obstacle((20.0, 0.0), 1.0), Obstacle((2.0, 3.0), 1.0))
    mon = FlightMonitor(None, obs, 2, limits())
    assert mon.update(0.0, (0.0, 0.0), (0.0, 0.0)) is None
    trip = mon.update(1.0, (0.95, 3.0), (0.0, 0.0))
    # THEN it trips on clearance, naming obstacle 2 and the distance; the flight is breached
    assert trip is not None and trip.kind == CLEARANCE
    assert "0.05 m from obstacle 2" in trip.reason
    assert mon.breached and mon.closest.obstacle == 2
    assert mon.closest.clearance_m == pytest.approx(0.05)
    # AND inside an obstacle it says so
    mon.update(2.0, (1.5, 3.0), (0.0, 0.0))
    assert "0.50 m inside obstacle 2" in mon.clearance_line()


def test_monitor_predicts_an_obstacle_ahead_from_the_measured_velocity():
    # GIVEN an obstacle 1 m ahead of a vehicle flying at it at 3 m/s (clear now: 1 m)
    obs = (Obstacle((0.0, 2.0), 1.0),)
    mon = FlightMonitor(None, obs, 2, limits(horizon_s=0.5))
    trip = mon.update(0.0, (0.0, 0.0), (0.0, 3.0))
    # THEN the clearance predicted 0.5 s ahead (inside) trips it before any breach
    assert trip is not None and trip.kind == CLEARANCE and "predicted" in trip.reason
    assert not mon.breached
    # AND the same vehicle flying past it does not trip
    mon2 = FlightMonitor(None, obs, 2, limits(horizon_s=0.5))
    assert mon2.update(0.0, (-2.0, 0.0), (-3.0, 0.0)) is None


def test_achieved_acceleration_is_a_velocity_difference_over_the_window():
    mon = FlightMonitor(None, (), 2, limits(accel_window_s=0.2))
    # GIVEN 50 Hz samples accelerating at 1.5 m/s² with ±0.05 m/s alternating noise
    for k in range(50):
        t = k * 0.02
        noise = 0.05 if k % 2 else -0.05
        mon.update(t, (0.0, 0.0), (0.0, 1.5 * t + noise), sample_time_s=t)
    # THEN the peak is near 1.5 (a one-sample difference would read 1.5 + 0.1/0.02 = 6.5)
    assert 1.4 < mon.peak_achieved_accel_m_s2 < 2.1
    # AND a repeated sample time (an extrapolated state) is not a new sample
    mon.update(1.0, (0.0, 0.0), (0.0, 50.0), sample_time_s=0.98)
    assert mon.peak_achieved_accel_m_s2 < 2.1


def test_the_path_bound_trips_only_once_left_for_the_confirm_time():
    path, _ = quarter_turn_path()
    mon = FlightMonitor(path, (), 2, limits(tracking_confirm_s=1.0))
    # GIVEN the vehicle 1.2 m off the line for 0.9 s, back on it, then off again
    for k in range(10):
        assert mon.update(0.1 * k, (1.2, 2.0), (0.0, 0.1)) is None
    assert mon.update(1.0, (0.2, 2.0), (0.0, 0.1)) is None
    for k in range(10):
        assert mon.update(1.1 + 0.1 * k, (1.2, 2.0), (0.0, 0.1)) is None
    # WHEN it stays off for the full second THEN it trips
    trip = mon.update(2.2, (1.2, 2.0), (0.0, 0.1))
    assert trip is not None and trip.kind == TRACKING
