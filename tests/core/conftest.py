"""Shared helpers for the core tests: the paper's missions, planned and flown once per session."""

from __future__ import annotations

from pathlib import Path

import pytest

MISSIONS_DIR = Path(__file__).resolve().parents[2] / "config" / "missions"
PAPER_MISSIONS = ("paper-2d-two", "paper-2d-five", "paper-3d-two", "paper-3d-eight",
                  "barrier-walls")  # fmt: skip


def mission_path(name: str) -> Path:
    return MISSIONS_DIR / f"{name}.yaml"


@pytest.fixture(scope="session")
def flown_missions():
    """name -> (mission, waypoints, flight) for the five shipped missions, as `simulate` flies
    them (planner unless the file fixes the route, barrier on, the mission's dt)."""
    from genex_companion.commands.simulate import plan_waypoints
    from genex_companion.core.simulator import fly
    from genex_companion.mission import load_mission

    out = {}
    for name in PAPER_MISSIONS:
        m = load_mission(mission_path(name))
        wps, _ = plan_waypoints(m, m.guidance)
        sim = m.simulation
        f = fly(m.start.position_m, m.start.velocity_m_s, wps, m.obstacles, m.guidance,
                dt_s=sim.dt_s, reach_tolerance_m=sim.reach_tolerance_m)  # fmt: skip
        out[name] = (m, wps, f)
    return out
