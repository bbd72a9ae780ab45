"""The arrival heading bound at completion (monitor.max_arrival_heading_error_deg), in memory
against the built-in vehicle (tests/runtime/pair.py: the sans-I/O core, genex_sitl's vehicle,
the shared codec, simulated time). The heading is judged from the track the positions draw
(core/arrival.py), never from the reported velocity."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest

from genex_companion.mavlink.autopilot import POLICIES, Autopilot
from genex_sitl.config import Noise
from tests.runtime.memflight import fly_in_memory
from tests.runtime.pair import CorePair, companion_config, vehicle_config

# test_loopback.py's sensor-noise flight: 5 cm / 5 cm/s of white noise on what the vehicle
# reports (the ground truth exact)
NOISE = {"position_std_m": 0.05, "velocity_std_m_s": 0.05}

FLAVORS = [Autopilot.PX4, Autopilot.ARDUPILOT]


def _gust_near_the_destination(p: CorePair, lateral_m_s: float, within_m: float) -> None:
    """Run until the vehicle is within_m of the destination, then push its true velocity
    sideways (perpendicular to the destination's direction) by lateral_m_s: a gust."""
    dest = p.core.mission.destination
    de, dn = dest.position_m[0], dest.position_m[1]

    def near() -> bool:
        b = p.vehicle.body
        return p.state == "guiding" and math.hypot(b.east_m - de, b.north_m - dn) < within_m

    assert p.run(120.0, until=near), p.states()
    ux, uy = dest.direction[0], dest.direction[1]  # math frame: x east, y north
    p.vehicle.body.ve_m_s += -uy * lateral_m_s
    p.vehicle.body.vn_m_s += ux * lateral_m_s


@pytest.mark.parametrize("autopilot", FLAVORS)
def test_a_good_arrival_completes_with_the_track_heading_in_the_summary(autopilot):
    # GIVEN the core and the built-in vehicle, the default bound (2 deg)
    p = CorePair(autopilot)
    # WHEN the flight runs to its end
    p.run(120.0)
    # THEN it completes, exit 0, and the summary gives the track's arrival heading within the
    # bound, and the reported velocity's apart
    assert p.states()[-1] == "complete" and p.finished.exit_code == 0
    s = p.core.summary()
    assert s["arrival_bound_deg"] == 2.0
    assert abs(s["final_heading_error_deg"]) < 2.0
    assert s["velocity_heading_error_deg"] is not None


@pytest.mark.parametrize("autopilot", FLAVORS)
def test_a_gust_that_turns_the_arrival_is_not_complete_and_exits_1(autopilot):
    # GIVEN a flight that a gust pushes sideways 1.2 m before the destination
    p = CorePair(autopilot)
    _gust_near_the_destination(p, lateral_m_s=0.6, within_m=1.2)
    # WHEN it passes the destination and brakes
    p.run(60.0)
    # THEN the destination is still reached within the reach tolerance ...
    s = p.core.summary()
    assert s["miss_distance_m"] < p.cfg.control.reach_tolerance_m
    # ... but the track arrived more than 2 deg off: not "complete", aborted with a hold,
    # exit 1, the reason naming the heading and the bound, in the summary and the log
    assert abs(s["final_heading_error_deg"]) > 2.0
    assert p.states()[-1] == "aborted" and p.finished.exit_code == 1
    assert not p.core.reached()
    assert "arrived off the destination's direction" in s["reason"]
    assert "monitor.max_arrival_heading_error_deg 2 deg" in s["reason"]
    assert p.vehicle.mode == POLICIES[autopilot].hold_mode
    logs = p.events("arrival")
    assert logs and logs[-1].level == "warning" and logs[-1].fields["bound_deg"] == 2.0


def test_the_bound_is_configurable():
    # GIVEN the same gust and a bound wide enough for it (monitor.max_arrival_heading_error_deg)
    cfg = companion_config(monitor={"max_arrival_heading_error_deg": 45.0})
    p = CorePair(Autopilot.PX4, cfg=cfg)
    _gust_near_the_destination(p, lateral_m_s=0.6, within_m=1.2)
    p.run(60.0)
    # THEN the same arrival is complete, exit 0
    s = p.core.summary()
    assert abs(s["final_heading_error_deg"]) > 2.0
    assert p.states()[-1] == "complete" and p.finished.exit_code == 0


def _noisy_vehicle_yaml(tmp_path: Path, seed: int) -> Path:
    text = Path("config/vehicle.yaml").read_text()
    for old, new in (
        ("seed: null", f"seed: {seed}"),
        ("position_std_m: 0.0", "position_std_m: 0.05"),
        ("velocity_std_m_s: 0.0", "velocity_std_m_s: 0.05"),
    ):
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / f"noisy-{seed}.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("seed", [1, 2, 7])
def test_a_good_arrival_with_noisy_telemetry_completes(tmp_path, seed):
    # GIVEN test_loopback's noise flight (PX4 flavor, paper-2d-two, 5 cm / 5 cm/s), in memory;
    # seeds 1 and 2 were judged 3.6 and 2.4 deg off from two samples 0.5 s apart
    vehicle = _noisy_vehicle_yaml(tmp_path, seed)
    # WHEN flown to its end
    f = fly_in_memory("px4", "config/missions/paper-2d-two.yaml", tmp_path / "truth.csv",
                      sitl_extra=["--config", str(vehicle)])  # fmt: skip
    # THEN it completes, exit 0: the track's fitted heading is within the bound, with its
    # standard error in the summary near the configured 0.35 deg
    assert f.exit_code == 0 and f.states[-1] == "complete", f.summary.get("reason")
    s = f.summary
    assert abs(s["final_heading_error_deg"]) < 2.0
    assert 0.0 < s["final_heading_se_deg"] < 0.5


@pytest.mark.parametrize("seed", [1, 7])
def test_a_gust_that_turns_the_arrival_is_caught_through_noisy_telemetry(seed):
    # GIVEN the gust flight, the vehicle reporting 5 cm / 5 cm/s of noise
    vcfg = replace(vehicle_config(), noise=Noise(seed=seed, **NOISE))
    p = CorePair(Autopilot.PX4, vehicle_cfg=vcfg)
    _gust_near_the_destination(p, lateral_m_s=0.6, within_m=1.2)
    # WHEN it passes the destination and brakes
    p.run(60.0)
    # THEN the fit still finds it off: aborted, hold, exit 1
    s = p.core.summary()
    assert abs(s["final_heading_error_deg"]) > 2.0, s
    assert p.states()[-1] == "aborted" and p.finished.exit_code == 1
    assert "arrived off the destination's direction" in s["reason"]
    assert "1 s.e." in s["reason"]
