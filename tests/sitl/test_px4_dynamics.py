"""The PX4 flavor's dynamics against the real PX4 1.17 SIH recording, and what they mean for a
companion that speeds up with acceleration setpoints.

The recording (tests/data/px4-1.17-sih-offboard-1.tlog, trimmed by tools/trim_tlog.py from
shared/reference/traces/) holds two acceleration-only steps from a hover at 10 m: 1.5 m/s² north
for 2 s and 20 m/s² north for 1 s. Both are measured with tools/px4_response.py, on the
recording and on the model, sampled at 50 Hz like LOCAL_POSITION_NED.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest

from genex_companion.mavlink.autopilot import Autopilot
from genex_sitl.config import VehicleConfig
from genex_sitl.dynamics import BodyState, FeedForwardMultirotor, FeedForwardParams
from genex_sitl.tlog import read_tlog
from tests.sitl.harness import Pair, config
from tools.px4_response import accel_response

TLOG = Path(__file__).resolve().parents[1] / "data/px4-1.17-sih-offboard-1.tlog"
DT = 0.005


def _recorded_step(afx: float) -> tuple[list[tuple[float, float]], float]:
    """vx samples (t from the first setpoint) and the duration of the recorded step."""
    recs = read_tlog(TLOG)
    sps = [
        r
        for r in recs
        if r.msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
        and r.msg.type_mask == 3135
        and r.msg.coordinate_frame == 1
        and r.msg.afx == afx
    ]
    a, b = sps[0].t_s, sps[-1].t_s + 0.02
    samples = [
        (r.t_s - a, r.msg.vx)
        for r in recs
        if r.msg.get_type() == "LOCAL_POSITION_NED" and a - 0.5 <= r.t_s <= b + 0.5
    ]
    return samples, b - a


def _model_step(afx: float, duration_s: float, params: FeedForwardParams) -> tuple[list, float]:
    m = FeedForwardMultirotor(params, BodyState(down_m=-10.0, on_ground=False))
    samples, pitch_min, t = [], 0.0, -0.5
    for i in range(round((duration_s + 1.0) / DT)):
        demand = (afx, 0.0, 0.0) if 0.0 <= t < duration_s else (0.0, 0.0, 0.0)
        m.step(DT, demand, 0.0, motors_on=True, tilt_max_rad=math.radians(45.0))
        t += DT
        if i % 4 == 3:  # 50 Hz, like LOCAL_POSITION_NED here
            samples.append((t, m.s.vn_m_s))
        pitch_min = min(pitch_min, m.s.pitch_rad)
    return samples, math.degrees(pitch_min)


# (demand, saturated, tolerances: t50 s, peak m/s², peak time s, dv m/s)
STEPS = [(1.5, False, (0.06, 0.1, 0.1, 0.06)), (20.0, True, (0.06, 0.4, 0.1, 0.3))]


@pytest.mark.parametrize(("afx", "saturated", "tol"), STEPS)
def test_px4_model_answers_an_acceleration_step_like_the_recording(afx, saturated, tol):
    # GIVEN the recorded step, measured
    samples, duration = _recorded_step(afx)
    real = accel_response(samples, afx, duration, saturated=saturated)
    # WHEN the model with its default (fitted) parameters gets the same demand
    model_samples, _ = _model_step(afx, duration, FeedForwardParams())
    ours = accel_response(model_samples, afx, duration, saturated=saturated)
    # THEN the 50 % time, the peak, its time and the velocity gained agree within `tol`
    for name, t in zip(("t50_s", "peak_m_s2", "peak_t_s", "dv_m_s"), tol, strict=True):
        assert getattr(ours, name) == pytest.approx(getattr(real, name), abs=t), (name, real, ours)


def test_recorded_step_shows_feed_forward_not_closed_loop():
    # GIVEN the recording's 1.5 m/s² step  THEN it gained far less than 1.5 * 2 s: PX4 closes no
    # loop on acceleration (and the model's undragged twin would gain nearly all of it)
    samples, duration = _recorded_step(1.5)
    real = accel_response(samples, 1.5, duration)
    assert real.dv_m_s < 0.5 * 1.5 * duration
    no_drag, _ = _model_step(1.5, duration, FeedForwardParams(drag_per_s=0.0))
    assert accel_response(no_drag, 1.5, duration).dv_m_s > 0.85 * 1.5 * duration


def test_saturated_demand_tilts_to_the_limit():
    # WHEN 20 m/s² is asked with MPC_TILTMAX_AIR 45  THEN the pitch reaches -45° (recording 44.08°)
    _, pitch_min = _model_step(20.0, 1.0, FeedForwardParams())
    assert pitch_min == pytest.approx(-45.0, abs=1.0)


@pytest.mark.parametrize("drag", [0.0, 0.6, 2.4])
def test_drag_is_a_parameter_and_sets_the_terminal_speed(drag):
    # GIVEN a chosen drag (0: none)  WHEN 1.5 m/s² for 10 s
    p = FeedForwardParams(drag_per_s=drag)
    samples, _ = _model_step(1.5, 10.0, p)
    v10 = min(samples, key=lambda s: abs(s[0] - 10.0))[1]
    # THEN v follows a/k (1 - exp(-k (t - delay - lag))), which is a (t - delay - lag) for k = 0
    t = 10.0 - p.delay_s - p.lag_s
    want = 1.5 * t if drag == 0 else 1.5 / drag * (1.0 - math.exp(-drag * t))
    assert v10 == pytest.approx(want, rel=0.02)


def test_lag_is_a_parameter():
    # GIVEN no drag and a chosen lag  WHEN a 1.5 m/s² step
    for lag in (0.05, 0.3):
        p = FeedForwardParams(lag_s=lag, drag_per_s=0.0)
        r = accel_response(_model_step(1.5, 2.0, p)[0], 1.5, 2.0)
        # THEN the acceleration reaches half the demand after the dead time + lag·ln 2
        assert r.t50_s == pytest.approx(p.delay_s + lag * math.log(2), abs=0.03)


def _speed_up(ap: Autopilot, cruise_m_s: float, seconds: float, cfg: VehicleConfig) -> list:
    """Drive the built-in vehicle with the daemon's speed-up law (flight code at main 173a519,
    runtime/control.py `_accelerate`): acceleration-only setpoints along the start direction,
    a = min(1.5, 1.0 (V - v)), 50 Hz. Returns the speed along the direction, once per second."""
    p = Pair(ap, cfg)
    p.airborne(10.0)
    p.stream(1.2)
    if ap is Autopilot.PX4:
        assert p.set_mode("OFFBOARD").result == 0
    speeds = []

    def every(t: float) -> None:
        if round(t * 100) % 2 == 0:
            along_v = p.body.vn_m_s
            a = max(-1.5, min(1.5, 1.0 * (cruise_m_s - along_v)))
            p.setpoint(acc=(a, 0.0, 0.0))
        if round(t * 100) % 100 == 0:
            speeds.append(p.body.vn_m_s)

    p.run(seconds, every=every)
    return speeds


@pytest.mark.parametrize("cruise_m_s", [5.0, 10.0])
def test_the_daemons_speed_up_law_is_stuck_on_px4_and_reaches_speed_on_ardupilot(cruise_m_s):
    # GIVEN the daemon's speed-up law (it hands over to GENEX at 0.9 V, so it must get there)
    # WHEN it flies the PX4 model with default (fitted) drag for 40 s
    px4 = _speed_up(Autopilot.PX4, cruise_m_s, 40.0, config())
    # THEN the speed plateaus far below 0.9 V, where 1.5 m/s² equals the drag (real PX4 did the
    # same: daemon-on-real-px4/paper-2d-two-default-drag.tlog flew 400 m north at ~1.2 m/s)
    k = FeedForwardParams().drag_per_s
    assert max(px4) < 0.9 * cruise_m_s
    assert px4[-1] == pytest.approx(1.5 / k, rel=0.1)
    assert abs(px4[-1] - px4[-10]) < 0.05  # a plateau, not a slow climb
    # WHEN the same law flies the ArduPilot model  THEN it reaches 0.9 V (GUIDED closes the loop)
    ap = _speed_up(Autopilot.ARDUPILOT, cruise_m_s, 40.0, config())
    assert max(ap) >= 0.9 * cruise_m_s
    # and the PX4 model without drag reaches it too: it is the uncompensated drag that stops it
    no_drag = replace(config(), feedforward=FeedForwardParams(drag_per_s=0.0))
    assert max(_speed_up(Autopilot.PX4, cruise_m_s, 40.0, no_drag)) >= 0.9 * cruise_m_s
