"""Replay the companion side of the real ArduCopter 4.7 recording against the built-in vehicle.

Every fact in `sitl.fidelity` (ACK results per command, HEARTBEAT states, parameter replies,
stream rates, take-off, acceleration tracking and saturation, GUID_TIMEOUT, odd frames, GCS
mode change, landing) is measured the same way on the recording and on the replay, and must
agree within the stated tolerance. docs/sitl-fidelity.md is the same table.
"""

from __future__ import annotations

import pytest

from tools import fidelity


@pytest.fixture(scope="module")
def facts() -> dict[str, fidelity.Fact]:
    return {f.name: f for f in fidelity.compare()}


def test_every_fact_of_the_recording_is_measured(facts):
    # GIVEN the recording  WHEN replayed  THEN all facts are there (nothing silently skipped)
    assert len(facts) == 3 + len(fidelity.TOLERANCES)


@pytest.mark.parametrize(
    "name",
    [
        "ACK (link, command, result) for every command",
        "HEARTBEAT (custom_mode, base_mode, system_status) sequence",
        "PARAM_VALUE per PARAM_REQUEST_READ (None: no reply)",
        *fidelity.TOLERANCES,
    ],
)
def test_fact_matches_the_real_autopilot(facts, name):
    # GIVEN the recorded companion inputs  WHEN replayed on the built-in ArduPilot vehicle
    # THEN the built-in value agrees with the recorded one within the tolerance
    f = facts[name]
    assert f.ok, f"{name}: trace {f.trace}, built-in {f.builtin}, tolerance {f.tolerance}"


def test_the_replay_detects_a_wrong_vehicle():
    # GIVEN a vehicle with a different GUID_TIMEOUT and lean angle
    from dataclasses import replace

    records = fidelity.read_tlog(fidelity.DEFAULT_TLOG)
    cfg, _ = fidelity.replay_config(records)
    wrong = replace(
        cfg, ardupilot=replace(cfg.ardupilot, params={"GUID_TIMEOUT": 1.0, "ANGLE_MAX": 4500})
    )
    inputs = fidelity.trace_inputs(records)
    m = fidelity._measure(fidelity.Series(fidelity.replay(records, wrong)), inputs)
    # THEN the comparison would fail on those facts (the test can fail)
    _, check = fidelity.TOLERANCES["guid_timeout_peak_time_s"]
    assert not check(3.38, m["guid_timeout_peak_time_s"])
    _, check = fidelity.TOLERANCES["accel_20_min_pitch_deg"]
    assert not check(-30.09, m["accel_20_min_pitch_deg"])
