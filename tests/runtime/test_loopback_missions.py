"""The five shipped missions end to end on the built-in vehicle, judged from its ground truth.

The default configuration (tracking.setpoint_mode reference), engage auto; PX4's flavor with the
fitted drag and with none (`--drag 0`), and ArduPilot's. Acceptance bounds: destination within
0.5 m, clearance above 0.1 m from every obstacle, heading (and pitch in 3D) within 2 degrees.

Every flavor x mission is flown in memory (tests/runtime/memflight.py: the daemon's core, the
vehicle `genex-sitl` builds from the same flags, its truth CSV; seconds of CPU each). The
real-process path (`genex-sitl`, `genex-companion run` over loopback sockets, wall clock) flies
each flavor once, on the three missions tests/runtime/test_loopback.py does not fly as real
processes, against the same bounds.
"""

from __future__ import annotations

import pytest

from genex_companion import flightlog
from genex_companion.mission import load_mission
from genex_companion.runtime.config import CompanionConfig
from genex_companion.runtime.flightplan import prepare_flight
from tests.runtime.harness import states
from tests.runtime.memflight import fly_in_memory
from tests.runtime.test_loopback import _closest_approach, flight_factory  # noqa: F401
from tools.loopback import wait_for

MISS_M, CLEARANCE_M, ANGLE_DEG = 0.5, 0.1, 2.0
FLAVORS = {"px4-fitted-drag": ("px4", ()), "px4-no-drag": ("px4", ("--drag", "0")),
           "ardupilot": ("ardupilot", ())}  # fmt: skip
MISSION_FILES = [
    "paper-2d-two.yaml",
    "paper-2d-five.yaml",
    "barrier-walls.yaml",
    "paper-3d-two.yaml",
    "paper-3d-eight.yaml",
]
ALL_CASES = [
    pytest.param(*FLAVORS[fid], mission, id=f"{fid}-{mission[:-5]}")
    for fid in FLAVORS
    for mission in MISSION_FILES
]
# One real-process flight per flavor, each on a mission test_loopback.py does not fly.
REAL_CASES = [
    pytest.param(*FLAVORS[fid], mission, id=f"{fid}-{mission[:-5]}")
    for fid, mission in (
        ("px4-fitted-drag", "paper-3d-eight.yaml"),
        ("px4-no-drag", "barrier-walls.yaml"),
        ("ardupilot", "paper-2d-five.yaml"),
    )
]


def _meets_the_acceptance_bounds(code, state_list, summary, truth, mission) -> None:
    # it completes, exit 0
    assert code == 0, (state_list, summary.get("reason"))
    assert state_list[-1] == "complete"
    # by the vehicle's ground truth: destination within 0.5 m, heading (pitch) within 2 deg,
    # more than 0.1 m from every obstacle
    miss, h_err, p_err = _closest_approach(truth, mission)
    assert miss < MISS_M
    assert abs(h_err) < ANGLE_DEG and abs(p_err) < ANGLE_DEG
    assert flightlog.min_clearance_m(truth, mission.obstacles, mission.dim) > CLEARANCE_M
    # the summary reports the commanded and the achieved peak acceleration apart, and no bound
    # was left
    s = summary
    assert s["setpoint_mode"] == "reference" and s["stop_reason"] is None
    assert s["commanded_peak_accel_m_s2"] > 0.0 and s["achieved_peak_accel_m_s2"] > 0.0
    assert not s["clearance_breached"]


@pytest.mark.parametrize("autopilot,extra,mission_name", ALL_CASES)
def test_shipped_mission_meets_the_acceptance_bounds_in_memory(tmp_path, autopilot, extra,
                                                               mission_name):  # fmt: skip
    # GIVEN the built-in vehicle (this flavor, this drag) and the daemon's core with engage
    # auto, in memory on one clock
    # WHEN the core flies the mission (at most 240 s of flight, the real-process test's limit)
    f = fly_in_memory(autopilot, f"config/missions/{mission_name}", tmp_path / "truth.csv",
                      sitl_extra=extra, timeout_s=240.0)  # fmt: skip
    # THEN it completes within the acceptance bounds, by the vehicle's ground truth
    _meets_the_acceptance_bounds(f.exit_code, f.states, f.summary, f.truth, f.mission)


@pytest.mark.loopback
@pytest.mark.parametrize("autopilot,extra,mission_name", REAL_CASES)
def test_shipped_mission_meets_the_acceptance_bounds(flight_factory, autopilot, extra,  # noqa: F811
                                                     mission_name):  # fmt: skip
    # GIVEN the built-in vehicle (this flavor, this drag) and the daemon with engage auto, as
    # real processes over loopback
    f = flight_factory(autopilot, mission_name)
    f.extra_sitl = list(extra)
    f.start_vehicle()
    f.start_daemon()
    # WHEN the daemon flies the mission
    code = f.wait_exit(240)
    # THEN it completes within the acceptance bounds, by the vehicle's ground truth
    _meets_the_acceptance_bounds(code, states(f.log), f.summary(), f.truth_log(),
                                 load_mission(f.mission))  # fmt: skip


@pytest.mark.loopback
def test_px4_that_cannot_reach_the_cruise_speed_holds_and_exits_1(flight_factory):  # noqa: F811
    # GIVEN the PX4 model with ten times the fitted drag (it cannot fly the cruise speed)
    f = flight_factory("px4", "paper-2d-two.yaml")
    f.extra_sitl = ["--drag", "12"]
    f.start_vehicle()
    f.start_daemon()
    # WHEN the daemon flies THEN it stops in the speed-up with the reason, exit 1
    code = f.wait_exit(120)
    assert code == 1
    s = f.summary()
    assert s["final_event"] == "phase_limit" and s["reason"].startswith("speed-up:")
    assert states(f.log)[-2:] == ["accelerating", "aborted"]
    # AND never a fly-away: by the ground truth the vehicle ends near the start line, held
    log = f.truth_log()
    north = log.position_ned_m[:, 0]
    cfg = CompanionConfig()
    line_m = prepare_flight(load_mission(f.mission), (0.0, 0.0, 0.0), cfg).reference.s_handover_m
    # the speed-up line, its margin and the braking from the low speed it reached
    assert north.max() < line_m + cfg.monitor.phase_distance_margin_m + 1.0
    assert wait_for(lambda: f.truth_log().mode[-1] == "AUTO.LOITER", 3.0)  # CSV flushed ~1 Hz
