"""`genex-companion campaign` on a handful of seeds (the full campaigns: docs/guidance.md)."""

from __future__ import annotations

import json

import pytest

from genex_companion.cli import main
from genex_companion.commands.campaign import (
    CampaignOptions,
    fly_one,
    mission_text,
    run_campaign,
)
from genex_companion.core.scenarios import MapSpec, draw_scenario
from genex_companion.mission import parse_mission_text


def test_kinematic_campaign_flies_clean_and_writes_its_outputs(tmp_path, capsys):
    # GIVEN four seeded 2D maps / WHEN flown as a kinematic campaign in this process
    js, png, worst = tmp_path / "c.json", tmp_path / "c.png", tmp_path / "worst"
    code = main(["campaign", "--maps", "4", "--workers", "1", "--no-progress", "--json", str(js),
                 "--plot", str(png), "--worst", str(worst)])  # fmt: skip
    out = capsys.readouterr().out
    data = json.loads(js.read_text())
    s = data["summary"]
    # THEN every map is accounted for, none unsafe, every arrival within 0.5 deg
    c = s["counts"]
    assert c["flown"] + c["missed"] + c["held"] + c["refused"] + c["unsafe"] == 4
    assert len(data["flights"]) == 4
    assert c["unsafe"] == 0
    assert s["within_0_5_deg"] == s["arrived"] == c["flown"] + c["missed"]
    assert code == (0 if c["refused_open"] == 0 else 1)
    assert "maps 4:" in out and "flights/s" in out
    # and the picture and the worst maps exist; a worst map is a valid mission for `simulate`
    assert png.stat().st_size > 10_000
    files = sorted(worst.glob("*.yaml"))
    assert files
    assert main(["simulate", str(files[0])]) in (0, 1)


def test_mission_text_is_the_drawn_map():
    # GIVEN a 3D map / WHEN written as a mission and loaded back
    sc = draw_scenario(MapSpec(dim=3), 5)
    m = parse_mission_text(mission_text(sc, 30.0))
    # THEN the start is raised by the altitude, the directions and obstacles are the map's
    assert m.start.position_m == pytest.approx((0.0, 0.0, 30.0))
    assert m.destination.position_m == pytest.approx(
        (sc.destination_m[0], sc.destination_m[1], sc.destination_m[2] + 30.0), abs=1e-5
    )
    assert m.destination.direction == pytest.approx(sc.destination_dir, abs=1e-6)
    assert len(m.obstacles) == len(sc.obstacles)


def test_point_mass_with_wind_and_noise_is_judged_on_the_true_state():
    # GIVEN a 2D map flown by the PX4-like model in 4 m/s wind with gusts and state noise
    opts = CampaignOptions(MapSpec(dim=2), "px4", 4.0, 30.0, 1.0, 0.05, 0.05, 30.0)
    rec = fly_one((opts, 0))
    # THEN it is planned (or refused with a reason) and, when flown, judged: a status, the
    # clearance of the true path, a control effort and a flight time
    assert rec["status"] in ("flown", "missed", "held", "unsafe", "refused")
    if rec["status"] in ("flown", "missed"):
        assert rec["min_clearance_m"] > 0.0 or rec["status"] == "unsafe"
        assert rec["effort_m2_s3"] > 0.0 and rec["flight_time_s"] > 0.0
    if rec["status"] == "held":
        assert rec["reason"]


@pytest.mark.parametrize("model", ["px4", "ardupilot"])
def test_the_autopilot_models_fly_the_daemons_reference_setpoints(model):
    # GIVEN a calm 2D map that has a route / WHEN flown by the PX4-like or ArduPilot-like model
    # with the daemon's default config (tracking.setpoint_mode reference), from a hover
    opts = CampaignOptions(MapSpec(dim=2), model, 0.0, 0.0, 0.0, 0.0, 0.0, 30.0)
    rec = fly_one((opts, 2))
    # THEN the reference mode was flown, the destination reached, nothing touched, and the
    # arrival heading is within the daemon's 5 deg completion bound
    assert rec["setpoint_mode"] == "reference"
    assert rec["status"] == "flown", rec.get("reason")
    assert rec["miss_m"] <= 1.0 and rec["min_clearance_m"] > 0.2
    assert abs(rec["heading_error_deg"]) < 5.0
    assert rec["effort_m2_s3"] > 0.0


def test_px4_like_in_accel_mode_is_held_by_the_speed_up_limit():
    # GIVEN the PX4-like model (acceleration setpoints are feed-forward, drag uncancelled)
    # WHEN the campaign flies the acceleration-only setpoint mode with the default config
    opts = CampaignOptions(MapSpec(dim=2), "px4", 0.0, 0.0, 0.0, 0.0, 0.0, 30.0, None, "accel")
    rec = fly_one((opts, 0))
    # THEN, as on real PX4, the speed-up cannot reach the handover speed: the daemon holds and
    # the flight is counted as held with the daemon's reason, not as flown
    assert rec["setpoint_mode"] == "accel"
    assert rec["status"] == "held"
    assert rec["reason"].startswith("phase_limit: speed-up")
    assert rec["min_clearance_m"] > 0.0


def test_kinematic_flies_accel_by_default_and_reference_under_the_loops():
    # GIVEN one 3D map / WHEN flown by the kinematic model by default and in reference mode
    default = fly_one((CampaignOptions(MapSpec(dim=3), "kinematic", 0, 0, 0, 0, 0, 30.0), 1))
    ref = fly_one(
        (CampaignOptions(MapSpec(dim=3), "kinematic", 0, 0, 0, 0, 0, 30.0, None, "reference"), 1)
    )
    # THEN the default is the paper's loop (acceleration setpoints) and lands the heading
    # exactly; the reference setpoints are flown through PX4's loops and arrive too
    assert default["setpoint_mode"] == "accel" and ref["setpoint_mode"] == "reference"
    assert default["status"] == "flown" and ref["status"] == "flown"
    assert abs(default["heading_error_deg"]) <= 0.5 and abs(default["pitch_error_deg"]) <= 0.5
    assert abs(ref["heading_error_deg"]) < 5.0 and ref["miss_m"] <= 1.0


def test_process_pool_gives_the_same_flights_as_one_process():
    # GIVEN two maps / WHEN flown on a pool of 2 processes and in this process
    opts = CampaignOptions(MapSpec(dim=2), "kinematic", 0.0, 0.0, 0.0, 0.0, 0.0, 30.0)
    tasks = [(opts, 1), (opts, 2)]
    pooled = run_campaign(tasks, workers=2, progress=False)
    here = run_campaign(tasks, workers=1, progress=False)
    # THEN the records are the same (seeded maps and noise, deterministic flights)
    clocks = ("plan_s", "fly_s")
    strip = [{k: v for k, v in r.items() if k not in clocks} for r in pooled]
    assert strip == [{k: v for k, v in r.items() if k not in clocks} for r in here]



def _flown_setpoints(monkeypatch, opts, seed):
    """fly_one's record and every TickResult the daemon's FlightController gave on the way."""
    from genex_companion.runtime.control import FlightController

    results = []
    step = FlightController.step

    def recording(self, phase, now_s, state):
        res = step(self, phase, now_s, state)
        results.append((phase, now_s, res))
        return res

    monkeypatch.setattr(FlightController, "step", recording)
    rec = fly_one((opts, seed))
    monkeypatch.undo()
    return {k: v for k, v in rec.items() if k not in ("plan_s", "fly_s")}, results


@pytest.mark.parametrize(
    "opts, seed",
    [
        (CampaignOptions(MapSpec(dim=2), "kinematic", 0.0, 0.0, 0.0, 0.0, 0.0, 30.0), 1),
        (CampaignOptions(MapSpec(dim=3), "px4", 2.0, 30.0, 0.5, 0.05, 0.05, 30.0), 2),
    ],
    ids=["kinematic-accel-2d", "px4-reference-3d-wind-noise"],
)
def test_the_compiled_path_projection_leaves_every_setpoint_unchanged(monkeypatch, opts, seed):
    # GIVEN a kinematic flight (acceleration setpoints) and a PX4-like one in wind with noise
    # (reference setpoints), the monitor's path projection compiled (core/reference._project)
    from genex_companion.core import kernel, reference

    if not kernel.JIT:
        pytest.skip("numba is off: the projection runs as its Python source already")
    compiled_rec, compiled = _flown_setpoints(monkeypatch, opts, seed)
    # WHEN the same map is flown with the projection as its plain Python source
    monkeypatch.setattr(reference, "_project", reference._project.py_func)
    plain_rec, plain = _flown_setpoints(monkeypatch, opts, seed)
    # THEN every tick gave the same setpoint, event and command, and the flight is the same
    assert len(compiled) > 500
    assert compiled == plain
    assert compiled_rec == plain_rec


def test_bad_options_exit_2(capsys):
    assert main(["campaign", "--maps", "0"]) == 2
    assert "--maps" in capsys.readouterr().err
    assert main(["campaign", "--maps", "2", "--wind", "-1"]) == 2
    assert main(["campaign", "--maps", "2", "--radius", "3", "1"]) == 2
    with pytest.raises(SystemExit) as exc:
        main(["campaign", "--maps", "2", "--setpoint-mode", "pva"])
    assert exc.value.code == 2


@pytest.mark.parametrize("seed", [377, 326])
def test_the_kinematic_end_game_is_accepted_as_the_controller_flies_it(seed):
    # GIVEN 2D maps whose route's 2 cm fly-out lands within 0.13 deg, while the daemon's 50 Hz
    # controller, fading GENEX over the last 0.5 s, landed them 1.4 / 1.3 deg off at the
    # acceleration-fitted speed
    import dataclasses

    from genex_companion.commands.campaign import START_ALTITUDE_M, mission_mapping
    from genex_companion.mission import parse_mission
    from genex_companion.runtime.config import CompanionConfig
    from genex_companion.runtime.flightplan import prepare_flight

    opts = CampaignOptions(MapSpec(dim=2), "kinematic", 0.0, 0.0, 0.0, 0.0, 0.0, START_ALTITUDE_M)
    # WHEN the campaign plans and flies them in the kinematic model (acceleration setpoints)
    rec = fly_one((opts, seed))
    # THEN they arrive within 0.5 deg of the destination's heading
    assert rec["status"] == "flown" and abs(rec["heading_error_deg"]) <= 0.5
    # AND that is the pre-flight check's doing: the end-game as flown asked for a speed below
    # the acceleration fit
    cfg = CompanionConfig()
    cfg = dataclasses.replace(
        cfg, tracking=dataclasses.replace(cfg.tracking, setpoint_mode="accel")
    )
    mission = parse_mission(mission_mapping(draw_scenario(opts.spec, seed), START_ALTITUDE_M), "m")
    plan = prepare_flight(mission, (*mission.start.position_m, START_ALTITUDE_M), cfg)
    assert plan.cruise_speed_m_s == pytest.approx(rec["cruise_speed_m_s"])
    assert plan.cruise_speed_m_s < 0.9 * plan.fitted_speed_m_s


@pytest.mark.parametrize("dim,seed", [(2, 65), (2, 270), (3, 238)])
def test_px4_like_in_wind_stops_along_the_path_clear_of_the_obstacle(dim, seed):
    # GIVEN maps the PX4-like model in 2 m/s of wind (0.5 gusts, 0.05 noise) flew into an
    # obstacle after the monitor stopped it (0.4-0.9 m inside with the velocity-zero hold)
    opts = CampaignOptions(MapSpec(dim=dim), "px4", 2.0, 30.0, 0.5, 0.05, 0.05, 30.0)
    # WHEN flown: the monitor predicts along the path, the daemon stops along it, then the
    # autopilot's hold mode
    rec = fly_one((opts, seed))
    # THEN the flight is stopped and held, never inside an obstacle
    assert rec["status"] == "held", rec
    assert "along the path" in rec["reason"]
    assert rec["min_clearance_m"] > 0.0
