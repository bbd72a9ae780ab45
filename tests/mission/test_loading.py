"""Mission files: the shipped five load; every kind of bad file gives one clear message."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from genex_companion.mission import MissionError, load_mission, parse_mission_text

MISSIONS_DIR = Path(__file__).resolve().parents[2] / "config" / "missions"
PAPER_MISSIONS = ("paper-2d-two", "paper-2d-five", "paper-3d-two", "paper-3d-eight",
                  "barrier-walls")  # fmt: skip


def mission_path(name: str) -> Path:
    return MISSIONS_DIR / f"{name}.yaml"


GOOD_2D = """
name: t
start: {position_m: [0, 0], speed_m_s: 10, heading_deg: 90}
destination: {position_m: [25, 45], heading_deg: 0}
obstacles:
  - {center_m: [20, 27], radius_m: 5}
  - {center_m: [10, 25], radius_m: 4}
"""
GOOD_3D = """
name: t3
start: {position_m: [0, 0, 0], speed_m_s: 10, heading_deg: 20, pitch_deg: 20}
destination: {position_m: [15, 45, 25], heading_deg: 45, pitch_deg: 45}
obstacles:
  - {center_m: [20, 30, 20], radius_m: 7}
"""


def edit(text: str, change) -> str:
    data = yaml.safe_load(text)
    change(data)
    return yaml.safe_dump(data)


@pytest.mark.parametrize("name", PAPER_MISSIONS)
def test_shipped_missions_load(name):
    m = load_mission(mission_path(name))
    assert m.dim in (2, 3)
    assert m.start.speed_m_s > 0 and m.obstacles
    assert m.guidance.n == 1.0


def test_values_and_defaults():
    # GIVEN the paper's 2D mission text WHEN loaded THEN degrees become radians, defaults apply
    m = parse_mission_text(GOOD_2D, "x.yaml")
    assert m.dim == 2 and m.frame == "enu"
    assert m.start.heading_rad == pytest.approx(math.pi / 2)
    assert m.start.velocity_m_s == pytest.approx((0.0, 10.0))
    assert m.destination.direction == pytest.approx((1.0, 0.0))
    assert m.altitude_m == 10.0
    assert m.vehicle.min_gap_m == pytest.approx(0.8)
    assert m.route is None
    assert m.guidance.t_go_mode == "path_corrected" and m.guidance.barrier_enabled


def test_per_mission_parameters():
    text = GOOD_2D + """
guidance: {n: 2, t_go_mode: range_over_speed, accel_limit_m_s2: 15}
barrier: {enabled: false, rho: 3, reference_speed_m_s: null}
vehicle: {width_m: 0.3, margin_m: 0.1}
simulation: {dt_s: 0.002}
altitude_m: 25
route: [[1, 2]]
"""
    m = parse_mission_text(text, "x.yaml")
    g = m.guidance
    assert (g.n, g.t_go_mode, g.accel_limit_m_s2) == (2.0, "range_over_speed", 15.0)
    assert (g.barrier_enabled, g.barrier_rho, g.barrier_reference_speed_m_s) == (False, 3.0, None)
    assert m.vehicle.min_gap_m == pytest.approx(0.4)
    assert m.simulation.dt_s == 0.002 and m.altitude_m == 25.0
    assert [(gt.i, gt.j) for gt in m.route] == [(0, 1)]


def test_ned_file_is_the_same_mission():
    # GIVEN the same mission written in NED (x north, y east, z down; compass headings)
    ned = """
name: t3
frame: ned
start: {position_m: [0, 0, 0], speed_m_s: 10, heading_deg: 70, pitch_deg: 20}
destination: {position_m: [45, 15, -25], heading_deg: 45, pitch_deg: 45}
obstacles:
  - {center_m: [30, 20, -20], radius_m: 7}
"""
    a, b = parse_mission_text(GOOD_3D, "a"), parse_mission_text(ned, "b")
    # THEN it converts to the same math-frame mission
    assert b.start.position_m == pytest.approx(a.start.position_m)
    assert b.start.direction == pytest.approx(a.start.direction)
    assert b.destination.position_m == pytest.approx(a.destination.position_m)
    assert b.destination.direction == pytest.approx(a.destination.direction)
    assert b.obstacles[0].center_m == pytest.approx(a.obstacles[0].center_m)


BAD = [
    # (description, text transform, field named, expectation words)
    ("missing key", lambda d: d.pop("destination"), "destination", "present"),
    ("missing nested key", lambda d: d["start"].pop("speed_m_s"), "start.speed_m_s", "present"),
    ("wrong type", lambda d: d["start"].update(speed_m_s="fast"), "start.speed_m_s", "a number"),
    ("bool is not a number", lambda d: d["start"].update(heading_deg=True), "start.heading_deg",
     "a number"),
    ("zero speed", lambda d: d["start"].update(speed_m_s=0), "start.speed_m_s", "> 0"),
    ("wrong dimension", lambda d: d["destination"].update(position_m=[1, 2, 3]),
     "destination.position_m", "2 numbers"),
    ("obstacle dimension", lambda d: d["obstacles"][1].update(center_m=[1, 2, 3]),
     "obstacles[1].center_m", "2 numbers"),
    ("1D position", lambda d: d["start"].update(position_m=[1]), "start.position_m", "2 or 3"),
    ("negative radius", lambda d: d["obstacles"][0].update(radius_m=-5), "obstacles[0].radius_m",
     "> 0"),
    ("NaN", lambda d: d["obstacles"][0].update(center_m=[float("nan"), 1]),
     "obstacles[0].center_m[0]", "finite"),
    ("infinite", lambda d: d["start"].update(heading_deg=float("inf")), "start.heading_deg",
     "finite"),
    ("unknown key", lambda d: d.update(obstacels=[]), "obstacels", "known key"),
    ("unknown nested key", lambda d: d["start"].update(yaw_deg=3), "start.yaw_deg", "known key"),
    ("start inside", lambda d: d["start"].update(position_m=[19, 27]), "start.position_m",
     "inside obstacles[0]"),
    ("destination inside", lambda d: d["destination"].update(position_m=[10, 26]),
     "destination.position_m", "inside obstacles[1]"),
    ("pitch in 2D", lambda d: d["start"].update(pitch_deg=3), "start.pitch_deg", "2D"),
    ("bad frame", lambda d: d.update(frame="ecef"), "frame", "enu, ned"),
    ("obstacles not a list", lambda d: d.update(obstacles={"a": 1}), "obstacles", "a list"),
    ("bad n", lambda d: d.update(guidance={"n": -1}), "guidance.n", "[0, 10]"),
    ("n too large", lambda d: d.update(guidance={"n": 11}), "guidance.n", "[0, 10]"),
    ("huge radius", lambda d: d["obstacles"][0].update(radius_m=1e308), "obstacles[0].radius_m",
     "magnitude <= 1e+06"),
    ("far coordinate", lambda d: d["obstacles"][1].update(center_m=[2e5, 1]),
     "obstacles[1].center_m[0]", "within 100000 m"),
    ("leg too long", lambda d: d["destination"].update(position_m=[2e4, 1]),
     "destination.position_m", "within 10000 m of start"),
    ("huge safety radius", lambda d: d["obstacles"][0].update(safety_radius_m=5000),
     "obstacles[0].safety_radius_m", "<= 1000"),
    ("speed below the steering minimum", lambda d: d["start"].update(speed_m_s=0.01),
     "start.speed_m_s", "min_speed_m_s"),
    ("bad mode", lambda d: d.update(guidance={"t_go_mode": "x"}), "guidance.t_go_mode",
     "path_corrected"),
    ("bad barrier flag", lambda d: d.update(barrier={"enabled": "yes"}), "barrier.enabled",
     "true or false"),
    ("unknown barrier key", lambda d: d.update(barrier={"mu1": 2}), "barrier.mu1", "known key"),
    ("route out of range", lambda d: d.update(route=[[1, 7]]), "route[0]", "between 1 and 2"),
    ("route too narrow", lambda d: d.update(route=[[1, 2]], vehicle={"width_m": 1.5}),
     "route[0]", "wider than"),
    ("name missing", lambda d: d.pop("name"), "name", "present"),
    ("same start and destination", lambda d: d["destination"].update(position_m=[0, 0]),
     "destination.position_m", "different"),
    ("negative width", lambda d: d.update(vehicle={"width_m": -1}), "vehicle.width_m", ">= 0"),
]  # fmt: skip


@pytest.mark.parametrize(("what", "change", "field", "expect"), BAD, ids=[b[0] for b in BAD])
def test_bad_mission_message_names_file_field_and_expectation(what, change, field, expect):
    # GIVEN a mission with one defect WHEN loaded
    text = edit(GOOD_2D, change)
    with pytest.raises(MissionError) as info:
        parse_mission_text(text, "missions/bad.yaml")
    # THEN one line: the file, the field and what was expected
    msg = str(info.value)
    assert msg.startswith("missions/bad.yaml: ")
    assert f": {field}: expected" in msg
    assert expect in msg
    assert "\n" not in msg
    assert info.value.field == field


@pytest.mark.parametrize(
    ("change", "field"),
    [(lambda d: d["start"].pop("pitch_deg"), "start.pitch_deg"),
     (lambda d: d["destination"].update(pitch_deg=95), "destination.pitch_deg"),
     (lambda d: d.update(altitude_m=5), "altitude_m")],
)  # fmt: skip
def test_bad_3d_mission(change, field):
    with pytest.raises(MissionError, match=rf"^m3\.yaml: {field}: expected"):
        parse_mission_text(edit(GOOD_3D, change), "m3.yaml")


def test_not_yaml_and_missing_file(tmp_path):
    with pytest.raises(MissionError, match=r"^x\.yaml: \(file\): expected valid YAML.*at line 3"):
        parse_mission_text("name: a\nstart: [1, 2\n", "x.yaml")
    with pytest.raises(MissionError, match="expected a mapping"):
        parse_mission_text("- 1\n- 2\n", "x.yaml")
    missing = tmp_path / "nope.yaml"
    with pytest.raises(MissionError, match="cannot read the file"):
        load_mission(missing)


def test_yaml_pitfalls_are_caught_or_read_as_meant():
    # GIVEN a key written twice WHEN loaded THEN an error naming it (YAML keeps the last silently)
    with pytest.raises(MissionError, match=r"^d\.yaml: \(file\): .*duplicate key 'name' at line"):
        parse_mission_text(GOOD_2D + "name: other\n", "d.yaml")
    # GIVEN absurdly deep nesting WHEN loaded THEN one line, no RecursionError
    with pytest.raises(MissionError, match="nested too deeply"):
        parse_mission_text("x: " + "[" * 5000 + "]" * 5000 + "\n", "deep.yaml")
    # GIVEN a number written 1e-3 / 2e1 (a string to PyYAML's YAML 1.1 rules)
    # WHEN loaded THEN it is that number
    m = parse_mission_text(GOOD_2D + "simulation: {dt_s: 1e-3, t_max_s: 2e1}\n", "e.yaml")
    assert m.simulation.dt_s == 1e-3 and m.simulation.t_max_s == 20.0
