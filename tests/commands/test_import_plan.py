"""`genex-companion import-plan`: a QGroundControl .plan's keep-out zones -> a mission file."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from numpy.testing import assert_allclose

from genex_companion.cli import main
from genex_companion.geodesy import GeodeticPoint, LocalFrame, geodesic_distance_m
from genex_companion.mission import load_mission

PLAN = Path(__file__).resolve().parents[1] / "data" / "zurich-keepout.plan"
HOME = GeodeticPoint(47.3977419, 8.545594, 487.989)


def run(capsys, *argv) -> tuple[int, str, str]:
    code = main(["import-plan", *map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


def test_imports_exclusion_circles_and_destination(capsys, tmp_path):
    # GIVEN the plan (2 exclusion circles, 1 inclusion circle, 1 polygon, a survey, RTL)
    out_path = tmp_path / "mission.yaml"
    # WHEN imported
    code, out, err = run(capsys, PLAN, "-o", out_path)
    # THEN it succeeds and says what it left out, one line each, never silently
    assert code == 0, err
    assert out == ""
    not_imported = [line for line in err.splitlines() if "not imported:" in line]
    assert len(not_imported) == 3
    assert "geoFence.circles[2]: inclusion circle" in not_imported[0]
    assert "geoFence.polygons[0]: exclusion polygon (4 vertices)" in not_imported[1]
    assert "mission.items[3] (survey)" in not_imported[2]
    assert "ignored: 1 rally point(s)" in err
    # ... the file records the same, and holds the geodetic mission
    text = out_path.read_text()
    assert text.count("# NOT IMPORTED:") == 3
    data = yaml.safe_load(text)
    assert data["origin_lla"] == [47.3977419, 8.545594, 487.989]
    assert data["altitude_m"] == 25.0  # the last waypoint's altitude above home
    assert data["destination"]["position_lla"] == [47.3992, 8.546]
    assert [ob["center_lla"] for ob in data["obstacles"]] == [
        [47.3984615, 8.5458589],
        [47.3983715, 8.5455675],
    ]
    assert [ob["radius_m"] for ob in data["obstacles"]] == [8.0, 7.0]
    # the final heading is the last leg's bearing (the waypoint has no yaw), compass degrees
    leg = LocalFrame(GeodeticPoint(47.39880, 8.54580), "wgs84").to_ned(47.3992, 8.546, 0.0)
    assert data["destination"]["heading_deg"] == pytest.approx(
        math.degrees(math.atan2(leg[1], leg[0])), abs=0.01
    )
    assert data["start"]["speed_m_s"] == 5.0  # the plan's hoverSpeed (a multirotor)


def test_the_imported_mission_loads_with_obstacles_where_the_plan_put_them(capsys, tmp_path):
    out_path = tmp_path / "mission.yaml"
    assert run(capsys, PLAN, "-o", out_path)[0] == 0
    # WHEN the mission is loaded as check/simulate load it
    mission = load_mission(out_path)
    # THEN each obstacle lies at the plan circle's geodesic distance and bearing from home
    # (math frame: x east, y north), with its radius
    circles = [(47.3984615, 8.5458589), (47.3983715, 8.5455675)]
    for ob, (lat, lon) in zip(mission.obstacles, circles, strict=True):
        assert math.hypot(*ob.center_m) == pytest.approx(
            geodesic_distance_m(HOME, GeodeticPoint(lat, lon)), abs=1e-6
        )
    assert_allclose(mission.obstacles[0].center_m, (20.0, 80.0), atol=0.05)
    assert mission.dim == 2 and mission.altitude_m == 25.0
    assert mission.start.position_m == pytest.approx((0.0, 0.0), abs=1e-9)
    # and the geodetic form is kept, so the daemon can place it about the vehicle's origin
    assert mission.geodetic is not None and mission.geodetic.origin == HOME


def test_check_flies_the_imported_mission_around_the_zones(capsys, tmp_path):
    out_path = tmp_path / "mission.yaml"
    assert run(capsys, PLAN, "-o", out_path)[0] == 0
    code = main(["check", str(out_path)])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "2 obstacle(s)" in out and re.search(r"^flyable: yes", out, re.M)


def test_strict_fails_on_anything_not_imported(capsys, tmp_path):
    code, _, err = run(capsys, PLAN, "--strict", "-o", tmp_path / "m.yaml")
    assert code == 2 and not (tmp_path / "m.yaml").exists()
    assert "3 zone(s)/item(s) cannot be imported" in err.splitlines()[-1]


def test_overrides_origin_start_destination_heading_altitude(capsys, tmp_path):
    code, out, err = run(
        capsys, PLAN, "--origin", "vehicle", "--destination", "47.3995,8.5462",
        "--heading-deg", "270", "--altitude-m", "12", "--speed-m-s", "3", "--name", "site-b",
    )  # fmt: skip
    assert code == 0, err
    data = yaml.safe_load(out)  # no -o: the mission goes to standard output
    assert (data["name"], data["origin_lla"], data["altitude_m"]) == ("site-b", "vehicle", 12.0)
    assert data["destination"] == {"position_lla": [47.3995, 8.5462], "heading_deg": 270.0}
    assert data["start"]["speed_m_s"] == 3.0


def _plan(tmp_path, mutate) -> Path:
    data = json.loads(PLAN.read_text())
    mutate(data)
    path = tmp_path / "edited.plan"
    path.write_text(json.dumps(data))
    return path


def test_a_plan_without_a_destination_or_home_says_what_to_give(capsys, tmp_path):
    no_items = _plan(tmp_path, lambda d: d["mission"].update(items=[]))
    code, _, err = run(capsys, no_items)
    assert code == 2
    assert err.strip().endswith("give --destination LAT,LON")
    no_home = _plan(tmp_path, lambda d: d["mission"].pop("plannedHomePosition"))
    code, _, err = run(capsys, no_home)
    assert code == 2 and "--origin LAT,LON,ALT or --origin vehicle" in err


def test_a_destination_inside_a_zone_is_refused_before_writing(capsys, tmp_path):
    # GIVEN a plan whose last waypoint is inside the first exclusion circle
    def inside(d):
        d["mission"]["items"][4]["params"][4:6] = [47.3984615, 8.5458589]

    out_path = tmp_path / "m.yaml"
    code, _, err = run(capsys, _plan(tmp_path, inside), "-o", out_path)
    assert code == 2 and not out_path.exists()
    assert "destination.position_m" in err and "inside obstacles[0]" in err


def test_malformed_plan_is_one_line_exit_2_as_a_real_process(tmp_path):
    bad = tmp_path / "bad.plan"
    bad.write_text('{"fileType": "Plan", "geoFence": {"circles": [{"circle": {"radius": 5}}]}}')
    result = subprocess.run(
        [sys.executable, "-m", "genex_companion", "import-plan", str(bad)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert result.returncode == 2 and result.stdout == ""
    assert result.stderr.splitlines() == [
        f"genex-companion import-plan: error: {bad}: geoFence.circles[0].circle.center: "
        "expected [latitude, longitude] in degrees, got None"
    ]


def test_origin_vehicle_missions_need_an_origin_offline(capsys, tmp_path):
    # GIVEN a mission imported with `origin_lla: vehicle`
    out_path = tmp_path / "vehicle.yaml"
    assert run(capsys, PLAN, "--origin", "vehicle", "-o", out_path)[0] == 0
    # WHEN checked offline without an origin  THEN one line says what to give
    code = main(["check", str(out_path)])
    _, err = capsys.readouterr()
    assert code == 2
    assert err.strip() == (
        f"genex-companion check: error: {out_path}: origin_lla: expected a point [lat, lon, alt] "
        "for use off the vehicle: `vehicle` is known only once connected "
        "(genex-companion check --origin LAT,LON,ALT)"
    )
    # WHEN given the vehicle's origin and PX4's projection  THEN it plans
    code = main(["check", str(out_path), "--origin", "47.3977419,8.545594,487.989",
                 "--projection", "px4"])  # fmt: skip
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "2 obstacle(s)" in out
