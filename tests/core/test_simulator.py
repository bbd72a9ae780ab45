"""The offline simulator on the paper's five scenarios, and the accel-limit speed."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from genex_companion.core.simulator import fly, speed_for_accel_limit

from .conftest import PAPER_MISSIONS


@pytest.mark.parametrize("name", PAPER_MISSIONS)
def test_mission_reaches_with_heading_and_clearance(flown_missions, name):
    # GIVEN a shipped mission flown as `simulate` flies it (planner or fixed route, barrier on)
    mission, _wps, f = flown_missions[name]
    # THEN it reaches the destination (miss < 0.5 m) with the final heading (and pitch) within
    # 1 deg, every waypoint passed in order, and never touches an obstacle
    assert f.complete and f.reached
    assert f.miss_distance_m < 0.5
    assert abs(math.degrees(f.final_heading_error_rad)) < 1.0
    if mission.dim == 3:
        assert abs(math.degrees(f.final_pitch_error_rad)) < 1.0
    assert f.min_clearance_m > 0.0
    times = [t for t in f.reached_at_s]
    assert all(t is not None for t in times) and times == sorted(times)
    assert f.peak_accel_m_s2 <= mission.guidance.accel_limit_m_s2 + 1e-9
    assert np.isfinite(f.accel_m_s2).all() and np.isfinite(f.position_m).all()


def test_paper_missions_need_their_gates(flown_missions):
    # GIVEN the five-obstacle map THEN flying straight at the destination collides (note §6)
    mission, wps, _ = flown_missions["paper-2d-five"]
    straight = fly(mission.start.position_m, mission.start.velocity_m_s, wps[-1:],
                   mission.obstacles, mission.guidance, dt_s=0.002)  # fmt: skip
    assert straight.min_clearance_m < 0.0
    assert len(wps) >= 2


def test_barrier_walls_enters_without_barrier_and_not_with_it(flown_missions):
    # GIVEN our Fig. 9 equivalent
    mission, wps, with_barrier = flown_missions["barrier-walls"]
    # WHEN flown without the barrier term
    params = dataclasses.replace(mission.guidance, barrier_enabled=False)
    without = fly(mission.start.position_m, mission.start.velocity_m_s, wps, mission.obstacles,
                  params)  # fmt: skip
    # THEN it goes inside an obstacle (still "reaching" the destination), and with it it does not
    assert without.reached
    assert without.min_clearance_m < -0.3
    assert with_barrier.min_clearance_m > 0.2


def test_deterministic(flown_missions):
    mission, wps, f = flown_missions["paper-3d-two"]
    g = fly(mission.start.position_m, mission.start.velocity_m_s, wps, mission.obstacles,
            mission.guidance)  # fmt: skip
    assert np.array_equal(f.position_m, g.position_m)
    assert np.array_equal(f.accel_m_s2, g.accel_m_s2)


def test_timeout_is_not_reached(flown_missions):
    mission, wps, _ = flown_missions["paper-2d-two"]
    f = fly(mission.start.position_m, mission.start.velocity_m_s, wps, mission.obstacles,
            mission.guidance, t_max_s=1.0)  # fmt: skip
    assert not f.complete and not f.reached
    assert f.flight_time_s == pytest.approx(1.0)
    assert f.reached_at_s == (None, None)


def test_command_scales_with_speed_squared_and_path_does_not_change(flown_missions):
    # GIVEN a route flown without barrier or saturation at V and at 2V
    mission, wps, _ = flown_missions["paper-2d-two"]
    params = dataclasses.replace(mission.guidance, barrier_enabled=False,
                                 accel_limit_m_s2=math.inf)  # fmt: skip
    a = fly((0.0, 0.0), (0.0, 5.0), wps, mission.obstacles, params, dt_s=0.002)
    b = fly((0.0, 0.0), (0.0, 10.0), wps, mission.obstacles, params, dt_s=0.001)
    # THEN the peak command is 4x, the time half, the path the same
    assert b.peak_accel_m_s2 == pytest.approx(4 * a.peak_accel_m_s2, rel=0.01)
    assert b.flight_time_s == pytest.approx(a.flight_time_s / 2, rel=0.01)
    assert b.min_clearance_m == pytest.approx(a.min_clearance_m, abs=0.01)


@pytest.mark.parametrize("limit", [5.0, 12.0])
def test_speed_for_accel_limit(flown_missions, limit):
    # GIVEN a route and an acceleration limit WHEN the speed that fits is computed
    mission, wps, _ = flown_missions["barrier-walls"]
    v = speed_for_accel_limit(mission.start.position_m, mission.start.velocity_m_s, wps,
                              mission.obstacles, mission.guidance, limit)  # fmt: skip
    # THEN the fly-out at that speed, unsaturated, peaks at the limit (not above, not far below)
    unsat = dataclasses.replace(mission.guidance, accel_limit_m_s2=math.inf)
    d = mission.start.direction
    f = fly(mission.start.position_m, tuple(v * x for x in d), wps, mission.obstacles, unsat,
            dt_s=0.005 * 10.0 / v)  # fmt: skip
    assert f.peak_accel_m_s2 <= limit * 1.01
    assert f.peak_accel_m_s2 >= limit * 0.9
    assert v < mission.start.speed_m_s


def test_fly_rejects_zero_speed():
    from genex_companion.core.guidance import GuidanceParams, Waypoint

    with pytest.raises(ValueError, match="speed"):
        fly((0.0, 0.0), (0.0, 0.0), (Waypoint((1.0, 0.0), (1.0, 0.0)),), (), GuidanceParams())
