"""Flight plan from the live position: the speed fit to the vehicle's limits (in memory)."""

from __future__ import annotations

import dataclasses

import pytest

from genex_companion.mission import load_mission
from genex_companion.runtime.config import CompanionConfig, SpeedConfig
from genex_companion.runtime.flightplan import FlightPlanError, prepare_flight

MISSION = "config/missions/paper-2d-two.yaml"


def test_fit_policy_flies_slower_so_the_peak_command_fits_the_budget():
    # GIVEN the paper's 10 m/s mission and a 2 m/s² guidance budget
    cfg = CompanionConfig()
    plan = prepare_flight(load_mission(MISSION), (0.0, 0.0, 0.0), cfg)
    # THEN the cruise speed is below the mission's and the fly-out peak fits the budget
    assert plan.speed_limited and plan.cruise_speed_m_s < 10.0
    assert plan.predicted_peak_accel_m_s2 <= cfg.speed.guidance_accel_budget_m_s2 * 1.01
    assert plan.predicted_min_clearance_m > cfg.control.clearance_margin_m
    # AND the flight starts where the vehicle is, at the mission altitude
    assert plan.start_position_m == (0.0, 0.0, 10.0)


def test_peak_command_scales_with_speed_squared_so_a_smaller_budget_means_slower():
    m = load_mission(MISSION)
    base = CompanionConfig()
    half = dataclasses.replace(base, speed=SpeedConfig(guidance_accel_budget_m_s2=0.5))
    v1 = prepare_flight(m, (0, 0, 0), base).fitted_speed_m_s
    v2 = prepare_flight(m, (0, 0, 0), half).fitted_speed_m_s
    assert v2 < v1


def test_refuse_policy_names_the_speed_that_would_fit():
    cfg = dataclasses.replace(CompanionConfig(), speed=SpeedConfig(policy="refuse"))
    with pytest.raises(FlightPlanError, match=r"does not fit .* above \d+\.\d\d m/s"):
        prepare_flight(load_mission(MISSION), (0.0, 0.0, 0.0), cfg)


def test_a_speed_up_line_through_an_obstacle_is_refused():
    # GIVEN the vehicle 9 m south of obstacle 2 (centre (10, 25), r 4), start heading north,
    # and a gentle speed-up (0.3 m/s²) that needs more than 9 m to reach cruise speed
    base = CompanionConfig()
    cfg = dataclasses.replace(base, control=dataclasses.replace(base.control, accelerate_m_s2=0.3))
    # WHEN planned THEN refused, naming the speed-up (not a flight into the obstacle)
    with pytest.raises(FlightPlanError, match="speed-up"):
        prepare_flight(load_mission(MISSION), (10.0, 12.0, 0.0), cfg)


def test_a_fly_out_that_arrives_off_the_final_heading_is_refused():
    # GIVEN a heading tolerance tighter than what the fly-out of paper-2d-two achieves
    base = CompanionConfig()
    ok = prepare_flight(load_mission(MISSION), (0.0, 0.0, 0.0), base)
    assert ok.waypoints  # the default tolerance (5 deg) accepts it
    tight = dataclasses.replace(
        base, control=dataclasses.replace(base.control, max_final_heading_error_deg=1e-6)
    )
    # WHEN planned THEN refused before anything is flown, naming the heading error
    with pytest.raises(FlightPlanError, match=r"arrives \d+\.\d deg off the destination"):
        prepare_flight(load_mission(MISSION), (0.0, 0.0, 0.0), tight)
