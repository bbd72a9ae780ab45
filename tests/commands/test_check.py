"""`genex-companion check`: route report, flyability within the configured limits, exit codes."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from genex_companion.cli import main

ROOT = Path(__file__).resolve().parents[2]
MISSIONS = ROOT / "config" / "missions"


def check(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(["check", *map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


def _fitted_speed(out: str) -> float:
    return float(re.search(r"fits the budget up to ([\d.]+) m/s", out).group(1))


def test_forced_route_reports_the_papers_gate(capsys):
    # GIVEN the mission whose route is forced through the paper's two-obstacle gate
    code, out, _ = check(capsys, MISSIONS / "barrier-walls.yaml")
    # THEN the gate is reported with the paper's closed-form numbers (GAP 1.198 m,
    # GMP (14.51, 25.90), final heading 101.31 deg) and the destination's heading
    assert code == 0
    assert "gate between obstacles 1 and 2: GAP 1.198 m, GMP (14.51, 25.90), " \
           "final heading 101.31°" in out  # fmt: skip
    assert "destination (25.00, 45.00), final heading 0.00°" in out
    assert re.search(r"^flyable: yes, at [\d.]+ m/s", out, re.M)


def test_ned_missions_are_reported_in_ned_with_compass_headings(capsys, tmp_path):
    # GIVEN the same mission written in NED (x north, y east, compass headings)
    text = (MISSIONS / "barrier-walls.yaml").read_text()
    ned = tmp_path / "walls-ned.yaml"
    swapped = re.sub(r"\[(-?[\d.]+), (-?[\d.]+)\]", r"[\2, \1]", text)
    swapped = swapped.replace("frame: enu", "frame: ned").replace(
        "route: [[2, 1]]", "route: [[1, 2]]"
    )
    swapped = swapped.replace("heading_deg: 90}", "heading_deg: 0}", 1)  # start: north
    swapped = swapped.replace("heading_deg: 0}\nobstacles", "heading_deg: 90}\nobstacles")  # east
    ned.write_text(swapped)
    code, out, err = check(capsys, ned)
    # THEN the GMP comes out as (north, east) and the gate heading as a compass bearing:
    # 101.31 deg from east counter-clockwise = 348.69 deg from north clockwise
    assert code == 0, err
    assert "GMP (25.90, 14.51), final heading 348.69°" in out
    assert "destination (45.00, 25.00), final heading 90.00°" in out


def test_planner_route_and_flyable_speed_scale_with_the_budget(capsys, tmp_path):
    # GIVEN the paper's five-obstacle mission and two budgets four times apart
    def fitted(budget: float) -> tuple[float, str]:
        cfg = tmp_path / f"budget-{budget}.yaml"
        cfg.write_text(f"speed: {{guidance_accel_budget_m_s2: {budget}}}\n"
                       "vehicle: {max_accel_horizontal_m_s2: 20.0}\n")  # fmt: skip
        code, out, err = check(capsys, MISSIONS / "paper-2d-five.yaml", "--config", cfg)
        assert code == 0, err
        return _fitted_speed(out), out

    slow, out = fitted(1.0)
    fast, _ = fitted(4.0)
    # THEN the planner's gates are listed ...
    assert len(re.findall(r"gate between obstacles \d and \d: GAP [\d.]+ m", out)) >= 1
    # ... and the speed at which the route fits scales like sqrt(budget) (command ~ V^2),
    # within what the barrier and the metre/second floors allow
    assert fast / slow == pytest.approx(math.sqrt(4.0), rel=0.15)
    flown = float(re.search(r"^flyable: yes, at ([\d.]+) m/s", out, re.M).group(1))
    assert flown <= slow * 1.001


def test_refuse_policy_exits_2_with_the_speed_that_would_fit(capsys, tmp_path):
    cfg = tmp_path / "refuse.yaml"
    cfg.write_text("speed: {policy: refuse}\n")
    code, out, err = check(capsys, MISSIONS / "paper-2d-two.yaml", "--config", cfg)
    assert code == 2 and out == ""
    (line,) = [line for line in err.splitlines() if "not flyable" in line]
    assert "paper-2d-two.yaml" in line and "speed.policy: refuse" in line
    assert re.search(r"start.speed_m_s <= [\d.]+", line)


def test_no_route_is_one_line_and_exit_2(capsys, tmp_path):
    # GIVEN a destination walled in by a ring of overlapping obstacles
    ring = "\n".join(
        f"  - {{center_m: [{30 + 8 * math.cos(a):.3f}, {30 + 8 * math.sin(a):.3f}], radius_m: 2.5}}"
        for a in [2 * math.pi * k / 12 for k in range(12)]
    )
    mission = tmp_path / "walled.yaml"
    mission.write_text(
        "name: walled\nstart: {position_m: [0, 0], speed_m_s: 5, heading_deg: 45}\n"
        f"destination: {{position_m: [30, 30], heading_deg: 0}}\nobstacles:\n{ring}\n"
    )
    code, out, err = check(capsys, mission)
    assert code == 2 and out == ""
    assert "walled.yaml" in err and "no route" in err


def test_bad_mission_and_bad_config_are_one_line(capsys, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nstart: {position_m: [0, 0], speed_m_s: -1, heading_deg: 0}\n"
                   "destination: {position_m: [9, 9], heading_deg: 0}\n")  # fmt: skip
    code, out, err = check(capsys, bad)
    assert code == 2 and out == ""
    assert err.strip().splitlines() == [
        f"genex-companion check: error: {bad}: start.speed_m_s: expected a number > 0, got -1"
    ]
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("vehicle: {max_speed_m_s: fast}\n")
    code, _, err = check(capsys, MISSIONS / "paper-2d-two.yaml", "--config", cfg)
    assert code == 2
    assert err.strip() == f"genex-companion check: error: {cfg}: vehicle.max_speed_m_s: " \
                          "expected a number, got 'fast'"  # fmt: skip
