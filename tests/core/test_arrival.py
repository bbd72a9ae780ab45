"""The arrival judged from the track (core/arrival.py): the daemon's completion check and
tools/judge_tlog.py both use it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from genex_companion.core.arrival import ArrivalTrack, track_arrival


def _line(angle_deg: float, speed_m_s: float = 2.0, rate_hz: float = 50.0, to_s: float = 1.0):
    """Samples of a straight 2D track through (0, 0) at angle_deg from +x, from -3 s to to_s."""
    t = np.arange(-3.0, to_s, 1.0 / rate_hz)
    u = np.array([math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))])
    return t, t[:, None] * speed_m_s * u


def test_a_track_three_degrees_off_arrives_three_degrees_off():
    # GIVEN a straight track through the destination 3 deg left of its direction (+x)
    t, p = _line(3.0)
    # WHEN its arrival is judged
    a = track_arrival(t, p, (0.0, 0.0), (1.0, 0.0), window_s=0.5)
    # THEN it passes on the destination, at t = 0, with the track's 3 deg (pitch 0 in 2D)
    assert a.miss_m < 1e-9 and abs(a.pass_time_s) < 1e-9
    assert math.degrees(a.heading_error_rad) == pytest.approx(3.0, abs=1e-9)
    assert a.pitch_error_rad == 0.0 and a.worst_error_deg == pytest.approx(3.0, abs=1e-9)
    # AND the window is the 0.5 s before the pass at 2 m/s
    assert a.window_m == pytest.approx(1.0, abs=1e-9)


def test_only_the_window_before_the_pass_counts():
    # GIVEN a track that flies the destination's direction exactly over its last 0.5 s but
    # came in 20 deg off before, and brakes sideways after the pass
    t = np.arange(-3.0, 1.0, 0.02)
    p = np.zeros((len(t), 2))
    for i, ti in enumerate(t):
        if ti < -0.5:
            d = -0.5 - ti  # before the window: along a 20 deg line into (-1, 0)
            p[i] = (-1.0 - d * 2.0 * math.cos(math.radians(20)),
                    -d * 2.0 * math.sin(math.radians(20)))  # fmt: skip
        elif ti <= 0.0:
            p[i] = (2.0 * ti, 0.0)
        else:
            p[i] = (0.0, 2.0 * ti)  # after the pass: sideways
    # WHEN judged THEN the heading is the window's: 0
    a = track_arrival(t, p, (0.0, 0.0), (1.0, 0.0), window_s=0.5)
    assert abs(math.degrees(a.heading_error_rad)) < 0.6
    assert a.miss_m < 1e-9


def test_3d_pitch_and_the_pass_between_samples():
    # GIVEN a 3D track at 10 Hz climbing 4 deg above a level destination direction, offset
    # 0.1 m sideways from the destination, samples not on the destination
    t = np.arange(-2.0, 0.5, 0.1) + 0.037
    up = math.radians(4.0)
    p = np.stack([t * math.cos(up), np.full_like(t, 0.1), t * math.sin(up)], axis=1)
    # WHEN judged
    a = track_arrival(t, p, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), window_s=0.5)
    # THEN the miss is the 0.1 m offset (interpolated between samples), the pitch 4 deg
    assert a.miss_m == pytest.approx(0.1, abs=1e-6)
    assert math.degrees(a.pitch_error_rad) == pytest.approx(4.0, abs=1e-6)
    assert abs(a.heading_error_rad) < 1e-9


def test_no_motion_gives_an_undefined_direction_and_bad_input_is_refused():
    # GIVEN a vehicle standing on the destination THEN the direction is undefined (nan)
    t = np.arange(0.0, 1.0, 0.1)
    a = track_arrival(t, np.zeros((len(t), 2)), (0.0, 0.0), (1.0, 0.0))
    assert a.window_m == 0.0 and math.isnan(a.heading_error_rad)
    assert math.isnan(a.worst_error_deg)
    # AND one sample, or mismatched arrays, is a ValueError
    with pytest.raises(ValueError, match=">= 2 samples"):
        track_arrival([0.0], [[0.0, 0.0]], (0.0, 0.0), (1.0, 0.0))
    with pytest.raises(ValueError, match=">= 2 samples"):
        track_arrival([0.0, 1.0, 2.0], [[0.0, 0.0], [1.0, 0.0]], (0.0, 0.0), (1.0, 0.0))


def test_arrival_track_keeps_the_last_seconds_and_stops_after_the_arrival():
    # GIVEN a recorder keeping 1 s, 0.3 s after the arrival
    rec = ArrivalTrack(keep_s=1.0, after_s=0.3)
    t, p = _line(-5.0, to_s=2.0)
    # WHEN the samples come in, a repeated one among them, and the arrival is marked at t=0
    for ti, pi in zip(t, p, strict=True):
        rec.add(float(ti), pi)
        rec.add(float(ti), pi + 10.0)  # same time: not a new sample, ignored
        if abs(ti) < 1e-9:
            rec.arrived(0.0)
    # THEN only the last second before the arrival and 0.3 s after it are kept
    assert rec._t[0] >= -1.0 - 1e-9 and rec._t[-1] <= 0.3 + 1e-9
    # AND the arrival judged from them is the track's -5 deg
    a = rec.arrival((0.0, 0.0), (1.0, 0.0), 0.5)
    assert a is not None and math.degrees(a.heading_error_rad) == pytest.approx(-5.0, abs=1e-6)
    # AND with fewer than two samples there is no arrival
    assert ArrivalTrack().arrival((0.0, 0.0), (1.0, 0.0), 0.5) is None


def _noisy_line(angle_deg: float, seed: int, std_m: float = 0.05):
    """The 50 Hz straight track of _line at 2.7 m/s, each position with std_m of white noise
    (the built-in vehicle's `noise.position_std_m`), braking along the line after the pass."""
    t = np.arange(-3.0, 1.0, 0.02)
    u = np.array([math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))])
    s = np.where(t <= 0.0, 2.7 * t, 2.7 * t - 1.0 * t * t)  # 2 m/s² braking after the pass
    rng = np.random.default_rng(seed)
    return t, s[:, None] * u + rng.normal(0.0, std_m, (len(t), 2))


def test_noisy_positions_are_fitted_over_a_longer_span_within_the_standard_error():
    # GIVEN a track 1 deg off the destination's direction, positions with 5 cm of noise
    errors, two_sample, ses = [], [], []
    for seed in range(60):
        t, p = _noisy_line(1.0, seed)
        # WHEN judged by the fit, and by the two-sample displacement (no fit span)
        a = track_arrival(t, p, (0.0, 0.0), (1.0, 0.0), window_s=0.5, max_se_deg=0.35)
        errors.append(math.degrees(a.heading_error_rad))
        ses.append(a.error_se_deg)
        assert a.fit_span_s[0] > 0.5  # noise: a span longer than the window
        lo = int(np.searchsorted(t, a.pass_time_s - 0.5))
        d = p[a.pass_index + 1] - p[lo]
        two_sample.append(math.degrees(math.atan2(d[1], d[0])))
    errors, two_sample = np.array(errors), np.array(two_sample)
    # THEN the fit finds the 1 deg within its standard error (about 0.35 deg) on average, and
    # never 2 deg off (the bound) where two samples are 3 deg off at 1 sigma
    assert abs(errors.mean() - 1.0) < 0.15
    assert abs(errors - 1.0).max() < 1.0
    assert errors.std() == pytest.approx(np.mean(ses), rel=0.35)
    assert two_sample.std() > 2.0


def test_a_noisy_track_three_degrees_off_is_still_three_degrees_off():
    # GIVEN the same noise on a track 3 deg off  WHEN judged  THEN it is beyond the 2 deg bound
    for seed in range(20):
        t, p = _noisy_line(3.0, seed)
        a = track_arrival(t, p, (0.0, 0.0), (1.0, 0.0), window_s=0.5, max_se_deg=0.35)
        assert a.worst_error_deg > 2.0


def test_smooth_positions_use_the_window_itself():
    # GIVEN a noise-free curved track (turning 10 deg/s through the pass)
    t = np.arange(-3.0, 1.0, 0.02)
    rate = math.radians(10.0)
    p = np.stack([np.sin(rate * t) / rate, (1.0 - np.cos(rate * t)) / rate], axis=1) * 2.0
    # WHEN judged THEN the fit spans the 0.5 s window alone, its error the chord's: the mean
    # direction over the window is 2.5 deg (half the 5 deg turned in it)
    a = track_arrival(t, p, (0.0, 0.0), (1.0, 0.0), window_s=0.5)
    assert a.fit_span_s == (0.5, 0.0) and a.error_se_deg < 0.01
    assert math.degrees(a.heading_error_rad) == pytest.approx(-2.5, abs=0.01)
