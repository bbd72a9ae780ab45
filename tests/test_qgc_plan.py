"""Parsing QGroundControl .plan files: zones, home, destination, and one-line errors."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from genex_companion.geodesy import GeodeticPoint
from genex_companion.qgc_plan import PlanError, load_plan, parse_plan

PLAN = Path(__file__).resolve().parent / "data" / "zurich-keepout.plan"


@pytest.fixture
def plan_json() -> dict:
    return json.loads(PLAN.read_text())


def test_reads_zones_home_and_destination():
    # GIVEN a plan drawn in QGroundControl: 2 exclusion circles, 1 inclusion circle, 1 exclusion
    # polygon, takeoff, a speed change, 2 waypoints around a survey, RTL, 1 rally point
    plan = load_plan(PLAN)
    # THEN every zone is read with its kind
    assert plan.planned_home == GeodeticPoint(47.3977419, 8.545594, 487.989)
    assert [(c.radius_m, c.inclusion) for c in plan.circles] == [
        (8.0, False),
        (7.0, False),
        (800.0, True),
    ]
    assert [c.field for c in plan.exclusion_circles] == [
        "geoFence.circles[0]",
        "geoFence.circles[1]",
    ]
    assert plan.exclusion_circles[0].center == GeodeticPoint(47.3984615, 8.5458589)
    (polygon,) = plan.polygons
    assert (polygon.inclusion, len(polygon.vertices)) == (False, 4)
    # ... the destination is the last item with a position (RTL and DO_ items have none)
    assert [p.index for p in plan.positions] == [0, 2, 4]
    assert plan.destination.command_name == "NAV_WAYPOINT"
    assert (plan.destination.lat_deg, plan.destination.lon_deg) == (47.3992, 8.546)
    assert plan.destination.altitude_above_home_m(487.989) == 25.0
    assert plan.complex_items == ("mission.items[3] (survey)",)
    assert plan.rally_points == 1
    # a multirotor (vehicleType 2) uses the hover speed
    assert plan.planned_speed_m_s == 5.0


def test_altitude_frames(plan_json):
    # GIVEN the last waypoint in AMSL (frame 0) and then terrain-relative (frame 10)
    plan_json["mission"]["items"][4]["frame"] = 0
    plan_json["mission"]["items"][4]["params"][6] = 512.989
    amsl = parse_plan(plan_json, "amsl.plan").destination
    plan_json["mission"]["items"][4]["frame"] = 10
    terrain = parse_plan(plan_json, "terrain.plan").destination
    # THEN AMSL converts with home's altitude, terrain-relative has no altitude above home
    assert amsl.altitude_above_home_m(487.989) == pytest.approx(25.0)
    assert terrain.altitude_above_home_m(487.989) is None


def test_version_1_fence_polygon_is_reported(plan_json):
    plan_json["geoFence"] = {"version": 1, "polygon": [[47.39, 8.54], [47.40, 8.54], [47.4, 8.55]]}
    plan = parse_plan(plan_json, "v1.plan")
    assert plan.circles == ()
    assert [(p.field, p.inclusion, len(p.vertices)) for p in plan.polygons] == [
        ("geoFence.polygon", True, 3)
    ]


def _break(plan_json: dict, path: list, value) -> dict:
    broken = copy.deepcopy(plan_json)
    target = broken
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    return broken


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        (["fileType"], "Mission", 'fileType: expected "Plan"'),
        (["geoFence", "circles", 0, "circle", "radius"], -5,
         r"geoFence.circles\[0\].circle.radius: expected a finite number > 0, got -5"),
        (["geoFence", "circles", 1, "circle", "center"], [47.1],
         r"geoFence.circles\[1\].circle.center: expected \[latitude, longitude\]"),
        (["geoFence", "circles", 1, "circle", "center"], [147.1, 8.5],
         r"geoFence.circles\[1\].circle.center\[0\]: expected a latitude in -90..90"),
        (["geoFence", "circles", 0, "inclusion"], "no",
         r"geoFence.circles\[0\].inclusion: expected true or false"),
        (["geoFence", "polygons", 0, "polygon", 2], "x",
         r"geoFence.polygons\[0\].polygon\[2\]: expected \[latitude, longitude\]"),
        (["mission", "items", 2, "params"], [0, 0, 0],
         r"mission.items\[2\].params: expected 7 values"),
        (["mission", "items", 2, "command"], "16",
         r"mission.items\[2\].command: expected an integer MAV_CMD id"),
        (["mission", "items", 4, "type"], "Item",
         r"mission.items\[4\].type: expected \"SimpleItem\" or \"ComplexItem\""),
        (["mission", "plannedHomePosition"], "home",
         r"mission.plannedHomePosition: expected \[latitude, longitude\]"),
        (["mission", "hoverSpeed"], 0, r"mission.hoverSpeed: expected a finite number > 0"),
        (["geoFence"], [], r"geoFence: expected a JSON object"),
    ],
)  # fmt: skip
def test_malformed_plans_name_the_field(plan_json, path, value, message):
    # GIVEN one broken field  WHEN parsed  THEN one line naming file, field and what was expected
    with pytest.raises(PlanError, match=message) as info:
        parse_plan(_break(plan_json, path, value), "bad.plan")
    assert str(info.value).startswith("bad.plan: ")
    assert "\n" not in str(info.value)


def test_unreadable_and_non_json_files(tmp_path):
    not_json = tmp_path / "broken.plan"
    not_json.write_text('{"fileType": "Plan", "geoFence": {')
    with pytest.raises(PlanError, match=r"broken.plan: \(file\): expected JSON, .* at line 1"):
        load_plan(not_json)
    with pytest.raises(PlanError, match=r"missing.plan: cannot read the file"):
        load_plan(tmp_path / "missing.plan")
    binary = tmp_path / "binary.plan"
    binary.write_bytes(b"\xff\xfe\x00junk")
    with pytest.raises(PlanError, match="not a UTF-8 text file"):
        load_plan(binary)
