"""Telemetry validation: NaN, jumps, foreign ids and reordering are rejected and counted."""

from __future__ import annotations

import math

import pytest

from genex_companion.mavlink.autopilot import Autopilot, custom_mode_for
from genex_companion.runtime.config import TelemetryConfig
from genex_companion.runtime.telemetry import TelemetryFilter, status_from_heartbeat


def _filter() -> TelemetryFilter:
    # one sample is trusted at once here; the start-up confirmation has its own tests
    return TelemetryFilter(
        TelemetryConfig(stale_s=0.5, trust_samples=1), system_id=1, component_id=1
    )


def test_ned_sample_becomes_math_frame_state():
    # GIVEN a LOCAL_POSITION_NED 10 m north, 2 m east, 5 m up, flying north at 3 m/s
    f = _filter()
    st = f.offer(1, 1, 1000, (10.0, 2.0, -5.0), (3.0, 0.0, 0.0), now_s=7.0)
    # THEN the state is x east, y north, z up
    assert st.position_m == (2.0, 10.0, 5.0) and st.velocity_m_s == (0.0, 3.0, 0.0)
    assert st.received_s == 7.0 and f.accepted == 1


@pytest.mark.parametrize(
    ("src", "pos", "vel", "reason"),
    [
        ((2, 1), (0.0, 0.0, -5.0), (0.0, 0.0, 0.0), "foreign_source"),
        ((1, 191), (0.0, 0.0, -5.0), (0.0, 0.0, 0.0), "foreign_source"),
        ((1, 1), (math.nan, 0.0, -5.0), (0.0, 0.0, 0.0), "not_finite"),
        ((1, 1), (0.0, 0.0, -5.0), (0.0, math.inf, 0.0), "not_finite"),
        ((1, 1), (4.0, 0.0, -5.0), (0.0, 0.0, 0.0), "position_jump"),
        ((1, 1), (0.0, 0.0, -5.0), (5.0, 0.0, 0.0), "velocity_jump"),
    ],
)
def test_bad_samples_are_rejected_counted_and_do_not_replace_the_state(src, pos, vel, reason):
    # GIVEN a trusted hover sample at 5 m
    f = _filter()
    good = f.offer(1, 1, 1000, (0.0, 0.0, -5.0), (0.0, 0.0, 0.0), 0.0)
    # WHEN a bad sample arrives 20 ms later
    out = f.offer(*src, 1020, pos, vel, 0.02)
    # THEN it is dropped with its reason counted, and the trusted state is unchanged
    assert out is None
    assert f.rejected[reason] == 1
    assert f.last is good


def test_older_or_repeated_samples_are_rejected():
    f = _filter()
    f.offer(1, 1, 1000, (0.0, 0.0, -5.0), (0.0, 0.0, 0.0), 0.0)
    assert f.offer(1, 1, 1000, (0.0, 0.0, -5.0), (0.0, 0.0, 0.0), 0.01) is None
    assert f.offer(1, 1, 980, (0.0, 0.0, -5.0), (0.0, 0.0, 0.0), 0.02) is None
    assert f.rejected["out_of_order"] == 2


def test_a_moving_vehicle_is_predicted_so_fast_flight_is_not_a_jump():
    # GIVEN 10 m/s north; WHEN the next sample is 0.2 m further after 20 ms THEN accepted
    f = _filter()
    f.offer(1, 1, 0, (0.0, 0.0, -5.0), (10.0, 0.0, 0.0), 0.0)
    assert f.offer(1, 1, 20, (0.2, 0.0, -5.0), (10.0, 0.0, 0.0), 0.02) is not None


def test_state_goes_stale_after_the_limit():
    f = _filter()
    f.offer(1, 1, 0, (0.0, 0.0, -5.0), (0.0, 0.0, 0.0), 10.0)
    assert f.fresh(10.49) is not None
    assert f.fresh(10.51) is None


def test_heartbeat_status_decodes_flavor_mode_and_armed_bit():
    st = status_from_heartbeat(12, 128 | 1, custom_mode_for(Autopilot.PX4, "OFFBOARD"), 4, 1.0)
    assert st.autopilot is Autopilot.PX4 and st.mode == "OFFBOARD" and st.armed
    ap = status_from_heartbeat(3, 89, 4, 3, 1.0)
    assert ap.autopilot is Autopilot.ARDUPILOT and ap.mode == "GUIDED" and not ap.armed
    assert status_from_heartbeat(8, 0, 0, 4, 1.0) is None  # a GCS / companion heartbeat
