"""Maps the 2000-map kinematic campaign refused with the previous planner although the enclosure
check leaves them open (docs/guidance.md, Campaigns; docs/planner.md): planned by the daemon's
prepare_flight and flown clear, landing the destination's heading."""

from __future__ import annotations

import math

import pytest

from genex_companion.commands.campaign import START_ALTITUDE_M, mission_text
from genex_companion.core.scenarios import MapSpec, draw_scenario
from genex_companion.core.simulator import fly
from genex_companion.mission import parse_mission_text
from genex_companion.runtime.config import CompanionConfig
from genex_companion.runtime.flightplan import prepare_flight


@pytest.mark.parametrize(("dim", "seed"), [(2, 189), (3, 79), (2, 429), (3, 624)])
def test_a_map_the_campaign_refused_is_planned_and_flown_clear(dim, seed):
    # GIVEN the campaign's default map of this seed: 189, 79: the destination has an obstacle a
    # few metres behind it, so no straight approach fits (refused before: "too tight" / "the
    # fly-out does not reach the destination"); 429, 624: the destination faces back the way
    # the vehicle comes (refused before: "fits the vehicle's limits only at 0.34 / 0.40 m/s",
    # the planner's route turned round the approach point in a hairpin only a crawl fits)
    sc = draw_scenario(MapSpec(dim=dim), seed)
    mission = parse_mission_text(mission_text(sc, START_ALTITUDE_M), f"<seed {seed}>")
    cfg = CompanionConfig()
    start = (*mission.start.position_m[:2],
             START_ALTITUDE_M if dim == 2 else mission.start.position_m[2])  # fmt: skip
    # WHEN the daemon plans it (route, speed fit, pre-flight check)
    plan = prepare_flight(mission, start, cfg)
    # THEN the route flown at the fitted cruise speed from the handover, at the daemon's 50 Hz,
    # keeps more than the clearance margin and lands the heading (and pitch) within 0.5 deg
    velocity = tuple(plan.cruise_speed_m_s * d for d in plan.direction)
    flight = fly(plan.handover_position_m, velocity, plan.waypoints, mission.obstacles,
                 plan.guidance, 1.0 / cfg.tick.rate_hz)  # fmt: skip
    assert flight.reached
    assert flight.min_clearance_m > cfg.control.clearance_margin_m
    error_deg = math.degrees(
        max(abs(flight.final_heading_error_rad), abs(flight.final_pitch_error_rad))
    )
    assert error_deg <= 0.5
    assert plan.cruise_speed_m_s >= cfg.speed.min_speed_m_s
