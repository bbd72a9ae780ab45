"""Replay the real ArduCopter 4.7 and PX4 1.17 recordings against the built-in vehicle.

Every fact in `sitl.fidelity` (ACK results per command, HEARTBEAT states, parameter replies,
stream rates, take-off, acceleration tracking and saturation, GUID_TIMEOUT, odd frames, GCS
mode change, landing) is measured the same way on the recording and on the replay, and must
agree within the stated tolerance. The same for the three PX4 1.17 SIH recordings
(`tools.fidelity_px4`: ACKs, HEARTBEAT states, STATUSTEXTs, stream and interval rates, the
acceleration response, type_mask variants, OFFBOARD entry, offboard loss, landing).
docs/sitl-fidelity.md is the same table.
"""

from __future__ import annotations

import pytest

from tools import fidelity, fidelity_px4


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


@pytest.fixture(scope="module")
def px4_facts() -> dict[tuple[int, str], fidelity_px4.Fact]:
    return {(f.recording, f.name): f for n in (1, 2, 3) for f in fidelity_px4.compare(n)}


def test_every_fact_of_the_px4_recordings_is_measured(px4_facts):
    # GIVEN the three recordings  WHEN replayed  THEN every listed fact was measured
    for n in (1, 2, 3):
        names = {name for rec, name in px4_facts if rec == n}
        assert set(fidelity_px4.SEQUENCES) <= names
        assert set(fidelity_px4.TOLERANCES[n]) <= names
    assert len([k for k in px4_facts if k[0] == 3]) == 3 + 3  # three failsafes in recording 3
    assert not any(f.real != f.real for f in px4_facts.values())  # no NaN: nothing missing


def test_px4_facts_match_the_real_autopilot(px4_facts):
    # GIVEN the recorded companion and GCS inputs  WHEN replayed on the built-in PX4 vehicle
    # THEN each fact agrees with what PX4 1.17 did, within its tolerance
    bad = [
        f"rec {f.recording} {f.name}: real {f.real}, built-in {f.builtin}, {f.tolerance}"
        for f in px4_facts.values()
        if not f.ok
    ]
    assert not bad, "\n".join(bad)


def test_the_px4_replay_detects_a_wrong_vehicle():
    # GIVEN a PX4 vehicle without drag that wants 1 s of setpoints before OFFBOARD (the old
    # built-in rule)
    from dataclasses import replace

    from genex_sitl.dynamics import FeedForwardParams

    records = fidelity_px4.read_tlog(fidelity_px4.tlog_path(1))
    cfg = fidelity_px4.replay_config(records)
    wrong = replace(
        cfg,
        feedforward=FeedForwardParams(drag_per_s=0.0),
        px4=replace(cfg.px4, offboard_min_stream_s=1.0),
    )
    facts = {f.name: f for f in fidelity_px4.compare(1, cfg=wrong)}
    # THEN the comparison fails on the acceleration response and on the HEARTBEAT states
    assert not facts["accel_1p5_dv_m_s"].ok
    assert not facts["HEARTBEAT states"].ok
