"""`genex-companion simulate`: outputs, exit codes, and one-line errors for bad input."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys

import pytest

from genex_companion.cli import main
from tests.core.conftest import mission_path

JSON_FIELDS = {"reached", "flight_time_s", "miss_distance_m", "final_heading_error_deg",
               "min_clearance_m", "peak_accel_m_s2", "waypoints"}  # fmt: skip


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "genex_companion", "simulate", *args],
                          capture_output=True, text=True, timeout=120)  # fmt: skip


def test_2d_outputs(tmp_path):
    # GIVEN the paper's 2D two-obstacle mission WHEN simulated in a real process with all outputs
    js, cs, png = tmp_path / "f.json", tmp_path / "f.csv", tmp_path / "f.png"
    r = run_cli(str(mission_path("paper-2d-two")), "--json", str(js), "--csv", str(cs),
                "--plot", str(png))  # fmt: skip
    # THEN exit 0, a summary, and the three files with the documented fields
    assert r.returncode == 0, r.stderr
    assert "paper-2d-two-obstacles: OK" in r.stdout and "gate 1-2" in r.stdout
    s = json.loads(js.read_text())
    assert s.keys() >= JSON_FIELDS and "final_pitch_error_deg" not in s
    assert s["reached"] is True and s["miss_distance_m"] < 0.5 and s["min_clearance_m"] > 0
    gmp, dest = s["waypoints"]
    assert gmp["position_m"] == pytest.approx([14.51, 25.90], abs=0.005)
    assert gmp["gate"] == [1, 2] and gmp["heading_deg"] == pytest.approx(101.31, abs=0.01)
    assert 0 < gmp["reached_at_s"] < dest["reached_at_s"] == pytest.approx(s["flight_time_s"])
    assert dest["position_m"] == [25.0, 45.0]
    with cs.open() as fh:
        rows = list(csv.reader(fh))
    head = rows[0]
    assert head[:7] == ["t_s", "x_m", "y_m", "vx_m_s", "vy_m_s", "ax_m_s2", "ay_m_s2"]
    assert "z_m" not in head and "u_h_m_s2" in head
    assert float(rows[-1][0]) == pytest.approx(s["flight_time_s"])
    assert [float(x) for x in rows[-1][1:3]] == pytest.approx([25.0, 45.0], abs=0.5)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_3d_outputs(tmp_path, capsys):
    js, cs = tmp_path / "f.json", tmp_path / "f.csv"
    rc = main(["simulate", str(mission_path("paper-3d-two")), "--json", str(js), "--csv", str(cs)])
    assert rc == 0
    s = json.loads(js.read_text())
    assert abs(s["final_pitch_error_deg"]) < 1.0 and s["dim"] == 3
    assert len(s["waypoints"][0]["position_m"]) == 3 and "pitch_deg" in s["waypoints"][0]
    head = cs.read_text().splitlines()[0].split(",")
    for col in ("z_m", "vz_m_s", "az_m_s2", "u_v_m_s2", "pitch_deg"):
        assert col in head
    assert "pitch error" in capsys.readouterr().out


def test_no_barrier_flag_on_barrier_walls(tmp_path, capsys):
    # GIVEN the barrier-walls mission WHEN flown without and with the barrier
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    rc_without = main(["simulate", str(mission_path("barrier-walls")), "--no-barrier",
                       "--json", str(a)])  # fmt: skip
    out = capsys.readouterr().out
    rc_with = main(["simulate", str(mission_path("barrier-walls")), "--json", str(b)])
    # THEN without it goes inside an obstacle (a failed flight, exit 1), with it it does not
    sa, sb = json.loads(a.read_text()), json.loads(b.read_text())
    assert rc_without == 1 and sa["min_clearance_m"] < 0 and sa["barrier_enabled"] is False
    assert "INSIDE AN OBSTACLE" in out
    assert rc_with == 0 and sb["min_clearance_m"] > 0


@pytest.mark.parametrize(
    ("text", "field"),
    [("name: x\nstart: {position_m: [0, 0], speed_m_s: 10}\n", "start.heading_deg"),
     ("name: x\nstart: {position_m: [0, 0], speed_m_s: 10, heading_deg: 0}\n"
      "destination: {position_m: [9, 0], heading_deg: 0}\n"
      "obstacles: [{center_m: [5, 0], radius_m: -1}]\n", "obstacles[0].radius_m"),
     ("", "(top level)"),
     ("- a\n- b\n", "(top level)"),
     (b"\xff\xfe\x00\x9c junk", "(file)"),
     ("x: " + "[" * 5000 + "]" * 5000 + "\n", "(file)"),
     ("name: x\nname: y\n", "(file)"),
     ("name: x\nstart: {position_m: [0, 0], speed_m_s: 10, heading_deg: 0}\n"
      "destination: {position_m: [9, 0], heading_deg: 0}\n"
      "obstacles: [{center_m: [5, 3], radius_m: 1e308}]\n", "obstacles[0].radius_m"),
     ("name: x\nstart: {position_m: [0, 0], speed_m_s: 10, heading_deg: 0}\n"
      "destination: {position_m: [9, 0], heading_deg: 0}\n"
      "obstacles: [{center_m: [5, 3], radius_m: 1, safety_radius_m: 1e6}]\n",
      "obstacles[0].safety_radius_m"),
     ("name: x\nstart: {position_m: [0, [0]], speed_m_s: 10, heading_deg: 0}\n",
      "start.position_m[1]"),
     # a slow vehicle over 9 km: hours of 1 ms steps, refused before flying
     ("name: x\nstart: {position_m: [0, 0], speed_m_s: 0.2, heading_deg: 0}\n"
      "destination: {position_m: [9000, 0], heading_deg: 0}\n", "simulation"),
     # a destination walled in by overlapping obstacles: no route, the wall named
     ("name: x\nstart: {position_m: [0, 0], speed_m_s: 10, heading_deg: 0}\n"
      "destination: {position_m: [40, 0], heading_deg: 0}\n"
      "obstacles: [" + ", ".join(
          f"{{center_m: [{40 + 6 * math.cos(a * math.pi / 6):.3f}, "
          f"{6 * math.sin(a * math.pi / 6):.3f}], radius_m: 2.0}}" for a in range(12)
      ) + "]\n", "obstacles")],
)  # fmt: skip
def test_bad_mission_exit_2_one_line_no_traceback(tmp_path, text, field):
    # GIVEN a malformed mission file WHEN simulated in a real process
    path = tmp_path / "bad.yaml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    r = run_cli(str(path))
    # THEN exit 2 and one line on stderr naming the file and the field, no traceback
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert str(path) in lines[0] and field in lines[0] and "expected" in lines[0]
    assert "Traceback" not in r.stderr and r.stdout == ""


def test_blocked_map_is_no_route_exit_2(tmp_path, capsys):
    # GIVEN a destination walled in by a ring of overlapping obstacles
    ring = "\n".join(
        f"  - {{center_m: [{30 + 6 * c:.3f}, {6 * s:.3f}], radius_m: 2.5}}"
        for c, s in [(1, 0), (0.7071, 0.7071), (0, 1), (-0.7071, 0.7071), (-1, 0),
                     (-0.7071, -0.7071), (0, -1), (0.7071, -0.7071)]
    )  # fmt: skip
    path = tmp_path / "ring.yaml"
    path.write_text("name: ring\nstart: {position_m: [0, 0], speed_m_s: 10, heading_deg: 0}\n"
                    "destination: {position_m: [30, 0], heading_deg: 0}\nobstacles:\n" + ring)
    # WHEN simulated THEN exit 2 with a "no route" message on stderr
    rc = main(["simulate", str(path)])
    err = capsys.readouterr().err
    assert rc == 2
    assert "no route" in err and str(path) in err


def test_unwritable_output_exit_1(tmp_path, capsys):
    rc = main(["simulate", str(mission_path("paper-2d-two")), "--json",
               str(tmp_path / "missing-dir" / "x.json")])  # fmt: skip
    assert rc == 1
    assert "cannot write output" in capsys.readouterr().err


def test_bad_dt_exit_2(capsys):
    assert main(["simulate", str(mission_path("paper-2d-two")), "--dt", "0"]) == 2
    assert "--dt" in capsys.readouterr().err


def test_ned_mission_outputs_are_in_ned(tmp_path):
    # GIVEN the paper's 2D two-obstacle mission written in NED (x north, y east, compass yaw)
    path = tmp_path / "ned.yaml"
    path.write_text(
        "name: ned\nframe: ned\n"
        "start: {position_m: [0, 0], speed_m_s: 10, heading_deg: 0}\n"
        "destination: {position_m: [45, 25], heading_deg: 90}\n"
        "obstacles: [{center_m: [27, 20], radius_m: 5}, {center_m: [25, 10], radius_m: 4}]\n"
    )
    js, cs = tmp_path / "o.json", tmp_path / "o.csv"
    # WHEN simulated
    assert main(["simulate", str(path), "--json", str(js), "--csv", str(cs)]) == 0
    s = json.loads(js.read_text())
    # THEN the waypoints are reported back in NED:
    # the approach point 10 m before the destination along its heading (math 0 = east; in NED
    # 10 m less east), heading the destination's way as a compass yaw (90)
    approach = s["waypoints"][-2]
    assert approach["position_m"] == pytest.approx([45.0, 15.0], abs=1e-6)
    assert approach["heading_deg"] == pytest.approx(90.0, abs=1e-6)
    assert s["waypoints"][-1]["position_m"] == [45.0, 25.0]
    last = cs.read_text().splitlines()[-1].split(",")
    assert [float(x) for x in last[1:3]] == pytest.approx([45.0, 25.0], abs=0.5)
    assert abs(s["final_heading_error_deg"]) <= 0.5


def test_destination_heading_reversed_is_flown_and_landed(tmp_path):
    # GIVEN a clear 40 m leg east whose destination heading points back west-north-west (165°)
    path = tmp_path / "reverse.yaml"
    path.write_text("name: reverse\nstart: {position_m: [0, 0], speed_m_s: 10, heading_deg: 0}\n"
                    "destination: {position_m: [40, 0], heading_deg: 165}\n")  # fmt: skip
    js = tmp_path / "o.json"
    # WHEN simulated
    assert main(["simulate", str(path), "--json", str(js)]) == 0
    s = json.loads(js.read_text())
    # THEN the planner adds turn / approach points and the flight lands the heading within 0.5°
    assert len(s["waypoints"]) >= 3
    assert abs(s["final_heading_error_deg"]) <= 0.5
