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


def _window_foot_brute_force(path, p, hint, back, ahead):
    """The projection as a plain reading of its definition: every segment of the window."""
    s, pos = path.s_m, path.position_m
    lo = max(int(np.searchsorted(s, hint - back, side="left")) - 1, 0)
    hi = min(int(np.searchsorted(s, hint + ahead, side="right")) + 1, len(s) - 1)
    if hi <= lo:
        lo, hi = max(0, hi - 1), max(hi, 1)
    best = (math.inf, 0.0)
    for k in range(lo, hi):
        a, b = pos[k], pos[k + 1]
        ab = b - a
        w = float(np.clip(np.dot(np.asarray(p) - a, ab) / np.dot(ab, ab), 0.0, 1.0))
        d = float(np.linalg.norm(a + w * ab - p))
        if d < best[0]:
            best = (d, float(s[k] + w * (s[k + 1] - s[k])))
    return best


def test_projection_is_the_nearest_point_of_its_window_wherever_the_vehicle_is():
    # GIVEN the quarter-turn path and 600 random vehicle positions, hints and windows (near
    # the path, metres off it, far away; hints behind, on or ahead of the foot point)
    path, _ = quarter_turn_path()
    rng = np.random.default_rng(7)
    for _ in range(600):
        base = path.at(rng.uniform(0.0, path.s_end_m)).position_m
        p = tuple(np.asarray(base) + rng.normal(0.0, rng.choice([0.02, 0.5, 3.0, 20.0]), 2))
        hint = rng.uniform(-1.0, path.s_end_m + 1.0)
        back, ahead = rng.uniform(0.0, 2.0), rng.uniform(0.0, 8.0)
        # WHEN it is projected THEN distance and arc length are the brute-force nearest point's
        pr = path.project(p, hint, back, ahead)
        d, s = _window_foot_brute_force(path, p, hint, back, ahead)
        assert pr.distance_m == pytest.approx(d, abs=1e-9)
        assert pr.s_m == pytest.approx(s, abs=1e-6)
    # AND the shortcuts agree with the interpolated point everywhere
    for s in np.linspace(-1.0, path.s_end_m + 1.0, 500):
        pt = path.at(s)
        assert path.waypoint_index_at(s) == pt.waypoint_index
        assert path.tangent_at(s) == pt.tangent and path.curvature_at(s) == pt.curvature_1_m
        assert path.position_at(s) == pt.position_m
        assert path.position_tangent_at(s) == (pt.position_m, pt.tangent)


@pytest.mark.parametrize("dim", [2, 3])
def test_monitor_clearance_is_the_nearest_of_all_obstacles_along_a_long_flight(dim):
    # GIVEN 400 random obstacles and a vehicle wandering through them for 60 s at up to 5 m/s
    rng = np.random.default_rng(dim)
    obs = tuple(
        Obstacle(tuple(rng.uniform(-60.0, 60.0, dim)), float(rng.uniform(0.5, 3.0)))
        for _ in range(400)
    )
    mon = FlightMonitor(None, obs, dim, limits(min_clearance_m=-math.inf,
                                               min_predicted_clearance_m=-math.inf))  # fmt: skip
    centres = np.array([o.center_m for o in obs])
    radii = np.array([o.radius_m for o in obs])
    h = mon.limits.horizon_s
    p, v, running = np.zeros(dim), np.zeros(dim), math.inf
    for k in range(1500):
        a = rng.normal(0.0, 3.0, dim)
        v = np.clip(v + a * 0.02, -5.0, 5.0)
        p = p + v * 0.02
        mon.update(k * 0.02, tuple(p), tuple(v), tuple(a))
        # THEN the clearance now is the minimum over every obstacle (brute force)
        every = np.linalg.norm(centres - p, axis=1) - radii
        assert mon.clearance_m == pytest.approx(float(every.min()), abs=1e-9)
        # AND the predicted clearance is the minimum over every obstacle at the 5 points
        q = np.array([p + v * t + 0.5 * a * t * t for t in (h * j / 5.0 for j in range(1, 6))])
        pred = (np.linalg.norm(centres[None] - q[:, None], axis=2) - radii).min()
        running = min(running, float(pred))
        assert mon.min_predicted_clearance_m == pytest.approx(running, abs=1e-9)
    # AND the closest approach names the obstacle a brute-force search finds
    c = mon.closest
    assert c.obstacle is not None
    d_all = [math.dist(c.position_m, o.center_m) - o.radius_m for o in obs]
    assert c.obstacle == int(np.argmin(d_all)) + 1
    # AND the candidate set is small: the monitor does not measure every obstacle each update
    assert len(mon._near_obstacles) < len(obs) / 4


def test_the_compiled_projection_is_its_python_source_bit_for_bit():
    # GIVEN the quarter-turn path and 600 random positions, hints and windows
    from genex_companion.core import kernel, reference

    if not kernel.JIT:
        pytest.skip("numba is off: the projection runs as its Python source already")
    path, _ = quarter_turn_path()
    rng = np.random.default_rng(11)
    arrays = (path._s_arr, path._xyz_arr, path._chord_arr)
    for _ in range(600):
        base = path.at(rng.uniform(0.0, path.s_end_m)).position_m
        p = np.asarray(base) + rng.normal(0.0, rng.choice([0.02, 0.5, 3.0]), 2)
        args = (float(p[0]), float(p[1]), 0.0, float(rng.uniform(-1.0, path.s_end_m + 1.0)),
                float(rng.uniform(0.0, 2.0)), float(rng.uniform(0.0, 8.0)))  # fmt: skip
        # WHEN projected by the compiled kernel and by the same function as plain Python
        # THEN arc length and distance are the same floats
        assert reference._project(*arrays, *args) == reference._project.py_func(*arrays, *args)


def _outside_obstacle(path, clearance_m=0.3, radius_m=1.0):
    """An obstacle on the outside of the quarter turn (centre (10, 5), radius 10), 60 deg into
    it, `clearance_m` from the path: the path turns away from it."""
    u = (-math.cos(math.radians(60.0)), math.sin(math.radians(60.0)))
    d = 10.0 + clearance_m + radius_m
    return Obstacle((10.0 + d * u[0], 5.0 + d * u[1]), radius_m)


def test_the_prediction_follows_the_path_where_a_straight_line_cuts_the_turn():
    # GIVEN the quarter turn and an obstacle 0.3 m outside it, a 1.5 s prediction horizon, and
    # a vehicle on the path 45 deg into the turn at 2 m/s along it
    path, _ = quarter_turn_path()
    obs = (_outside_obstacle(path),)
    th = math.radians(45.0)
    p = (10.0 - 10.0 * math.cos(th), 5.0 + 10.0 * math.sin(th))
    v = (2.0 * math.sin(th), 2.0 * math.cos(th))
    s = path.project(p, 0.0, 0.0, path.s_end_m).s_m
    on_path = FlightMonitor(path, obs, 2, limits(horizon_s=1.5))
    on_path.s_m = s
    # WHEN it is monitored along the path, and (for comparison) on its straight line
    trip = on_path.update(0.0, p, v)
    straight = FlightMonitor(None, obs, 2, limits(horizon_s=1.5)).update(0.0, p, v)
    # THEN the straight line p + v tau cuts the turn into the obstacle and would stop the
    # flight, while the path's own prediction keeps the path's clearance (about 0.3 m)
    assert straight is not None and "predicted" in straight.reason
    assert trip is None
    assert 0.2 < on_path.min_predicted_clearance_m < 0.35


def test_the_prediction_along_the_path_trips_on_a_drift_toward_the_obstacle():
    # GIVEN the same turn and obstacle, the vehicle 0.2 m outside the path and drifting further
    # out at 0.3 m/s while flying along it at 2 m/s
    path, _ = quarter_turn_path()
    obs = (_outside_obstacle(path),)
    th = math.radians(45.0)
    out = (-math.cos(th), math.sin(th))  # away from the turn's centre
    p = (10.0 - 10.2 * math.cos(th), 5.0 + 10.2 * math.sin(th))
    v = (2.0 * math.sin(th) + 0.3 * out[0], 2.0 * math.cos(th) + 0.3 * out[1])
    mon = FlightMonitor(path, obs, 2, limits(horizon_s=1.5))
    mon.s_m = path.project(p, 0.0, 0.0, path.s_end_m).s_m
    # WHEN it is monitored THEN the offset carried along the path plus the drift reach the
    # obstacle within the horizon: a clearance trip, naming it, before any breach
    trip = mon.update(0.0, p, v)
    assert trip is not None and trip.kind == CLEARANCE and "predicted" in trip.reason
    assert "obstacle 1" in trip.reason and not mon.breached


def test_the_prediction_drifts_with_the_tracks_velocity_not_a_turned_reported_one():
    # GIVEN the same turn and obstacle, the vehicle 0.2 m outside the path flying along it at
    # 2 m/s (its positions draw that track), while the autopilot reports that velocity turned
    # 0.3 m/s further out (real PX4 SIH: 10-14 deg off its own track for seconds)
    path, _ = quarter_turn_path()
    obs = (_outside_obstacle(path),)
    th = math.radians(45.0)
    out = (-math.cos(th), math.sin(th))
    p = (10.0 - 10.2 * math.cos(th), 5.0 + 10.2 * math.sin(th))
    track = (2.0 * math.sin(th), 2.0 * math.cos(th))
    reported = (track[0] + 0.3 * out[0], track[1] + 0.3 * out[1])

    def monitor():
        mon = FlightMonitor(path, obs, 2, limits(horizon_s=1.5))
        mon.s_m = path.project(p, 0.0, 0.0, path.s_end_m).s_m
        return mon

    # WHEN it is monitored with the track's velocity given, and without it
    with_track = monitor().update(0.0, p, reported, track_velocity_m_s=track)
    reported_only = monitor().update(0.0, p, reported)
    # THEN only the reported velocity's drift reaches the obstacle: the track's keeps the
    # offset's clearance and does not stop a flight that is clear
    assert reported_only is not None and "predicted" in reported_only.reason
    assert with_track is None
