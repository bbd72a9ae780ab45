"""The daemon takes its obstacles from the autopilot's fence (`keepout.obstacles_from: fence`):
real `genex-companion run` and `genex-sitl --fence` processes over loopback, judged by the
vehicle's ground truth."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from genex_companion import flightlog
from genex_companion.core.geometry import Obstacle
from genex_companion.core.simulator import fly, min_clearance_along
from genex_companion.geodesy import GeodeticPoint, LocalFrame
from genex_companion.mavlink.autopilot import Autopilot
from genex_companion.mission import load_mission
from genex_companion.runtime.config import load_config
from genex_companion.runtime.flightplan import prepare_flight
from genex_sitl.config import VehicleConfig
from genex_sitl.vehicle import Vehicle
from tests.runtime.harness import Flight, read_log, states

pytestmark = pytest.mark.loopback

HOME = GeodeticPoint(47.397742, 8.545594, 488.0)  # the built-in vehicle's default home
# Held by the autopilot, not the mission (x east, y north): a circle across the path the
# mission flies without obstacles (at its middle, see the first assertion) and the paper's
# larger obstacle.
FENCE_ENU = [((4.9, 35.4), 3.0), ((20.0, 27.0), 5.0)]
MISSION = """\
name: fence-only
frame: enu
altitude_m: 3
start: {position_m: [0, 0], speed_m_s: 10, heading_deg: 90}
destination: {position_m: [25, 45], heading_deg: 0}
"""


def _truth_obstacles(autopilot: Autopilot, fence: list[tuple[float, float, float]]):
    """The fence circles where the built-in vehicle's ground truth has them (its own lat/lon
    mapping), as math-frame obstacles."""
    vehicle = Vehicle(autopilot, VehicleConfig(), now_s=0.0)
    out = []
    for lat, lon, r in fence:
        north, east = vehicle._local_from_latlon(lat, lon)
        out.append(Obstacle((east, north), r))
    return out


def _free_path_clearance(mission_path, circle) -> float:
    """Clearance from `circle` of the path the daemon would plan with no obstacles (offline)."""
    mission = load_mission(mission_path)
    plan = prepare_flight(mission, (0.0, 0.0, 0.0), load_config(None))
    unsat = dataclasses.replace(plan.guidance, accel_limit_m_s2=math.inf)
    speed = tuple(plan.cruise_speed_m_s * u for u in plan.direction)
    path = fly(plan.handover_position_m, speed, plan.waypoints, (), unsat, dt_s=0.005)
    return min_clearance_along(np.asarray(path.position_m), [Obstacle(*circle)])


@pytest.mark.parametrize("autopilot", [Autopilot.PX4, Autopilot.ARDUPILOT])
def test_daemon_avoids_the_fence_it_downloaded(tmp_path, autopilot):
    # GIVEN two exclusion circles in the vehicle's fence (placed with this autopilot's
    # projection about its home), an inclusion circle around the field, and a mission without
    # obstacles of its own, whose obstacle-free path crosses the first circle
    frame = LocalFrame(HOME, autopilot.value)
    fence = []
    for (east, north), radius in FENCE_ENU:
        lat, lon, _ = frame.to_geodetic([north, east, 0.0])
        fence.append((round(float(lat), 7), round(float(lon), 7), radius))
    (tmp_path / "fence.yaml").write_text(json.dumps({"circles": [
        *({"lat_deg": la, "lon_deg": lo, "radius_m": r} for la, lo, r in fence),
        {"lat_deg": HOME.lat_deg, "lon_deg": HOME.lon_deg, "radius_m": 500, "inclusion": True},
    ]}))  # fmt: skip
    (tmp_path / "mission.yaml").write_text(MISSION)
    assert _free_path_clearance(tmp_path / "mission.yaml", FENCE_ENU[0]) < -1.0
    (tmp_path / "companion.yaml").write_text("keepout: {obstacles_from: fence}\n")
    flight = Flight(tmp_path, autopilot.value, tmp_path / "mission.yaml",
                    extra_sitl=["--fence", str(tmp_path / "fence.yaml")])  # fmt: skip
    try:
        flight.start_vehicle()
        flight.start_daemon(extra=("--config", str(tmp_path / "companion.yaml")))
        # WHEN it flies
        code = flight.wait_exit(150)
        log = read_log(flight.log)
        # THEN it completed ...
        assert code == 0, states(flight.log)
        # ... having logged what it loaded: the origin, both circles, the inclusion one unused
        keepout = [r["detail"] for r in log if r.get("event") == "keepout"]
        assert keepout[0].startswith("vehicle origin from GPS_GLOBAL_ORIGIN")
        assert sum("exclusion circle" in line for line in keepout) == 2
        assert any("inclusion circle" in line and "not supported" in line for line in keepout)
        # ... and by the vehicle's ground truth it never entered a fence circle
        truth = flight.truth_log()
        clearance = flightlog.min_clearance_m(truth, _truth_obstacles(autopilot, fence), 2)
        assert clearance > 0.0
        summary = flight.summary()
        assert summary["reached"]
        # the route goes through the gate between the circles (or a detour), then the destination
        assert len(summary["route"]) >= 2
    finally:
        flight.close()
