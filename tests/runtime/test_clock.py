"""Tick schedule on absolute deadlines and the timing statistics (in memory)."""

from __future__ import annotations

import pytest

from genex_companion.runtime.clock import Samples, TickSchedule


def test_late_ticks_do_not_shift_the_schedule():
    # GIVEN a 20 ms schedule from t = 100 s
    s = TickSchedule(0.02, 100.0)
    # WHEN every tick runs 5 ms late
    deadlines = []
    for _ in range(1000):
        deadlines.append(s.advance(s.deadline_s + 0.005))
    # THEN deadline k is still exactly t0 + k * period (no drift) and none was skipped
    assert deadlines[-1] == pytest.approx(100.0 + 1000 * 0.02, abs=1e-9)
    assert s.missed == 0


def test_a_tick_later_than_a_period_skips_the_missed_deadlines():
    s = TickSchedule(0.01, 0.0)
    # WHEN the tick at t = 0 finishes at 35 ms
    nxt = s.advance(0.035)
    # THEN the next deadline is the first one after now (40 ms), three were skipped
    assert nxt == pytest.approx(0.04)
    assert s.missed == 3


def test_samples_percentiles_nearest_rank():
    x = Samples()
    for v in range(1, 101):
        x.add(float(v))
    assert x.percentile(50) == 50.0 and x.percentile(99) == 99.0
    assert x.summary(scale=2.0)["p99"] == 198.0
    assert Samples().summary() == {"n": 0}


def test_phase_lock_moves_ticks_half_a_period_away_from_the_arrivals():
    from genex_companion.runtime.clock import PhaseLock

    # GIVEN 50 Hz ticks and telemetry arriving 1 ms before each tick (they would collide)
    period = 0.02
    s = TickSchedule(period, 0.0)
    lock = PhaseLock(period)
    steps = []
    for k in range(2000):
        lock.arrival(k * period - 0.001, s)
        step = lock.slew(s)
        steps.append(step)
        s.shift(step)
    # THEN the ticks end up half a period after the arrivals, slewed 50 us at a time at most
    phase_of_arrivals = (-0.001 - s.t0_s) % period
    assert abs(phase_of_arrivals - period / 2) <= 0.1 * period + 1e-4  # within the deadband
    assert max(abs(x) for x in steps) <= 5e-5 + 1e-12


def test_phase_lock_does_nothing_for_arrivals_without_a_stable_phase():
    from genex_companion.runtime.clock import PhaseLock

    s = TickSchedule(0.02, 0.0)
    lock = PhaseLock(0.02)
    for k in range(500):
        lock.arrival(k * 0.0173, s)  # an unrelated rate: the phase wanders
    assert not lock.locked and lock.slew(s) == 0.0


def test_phase_lock_with_a_quarter_offset_puts_the_ticks_just_after_the_arrivals():
    from genex_companion.runtime.clock import PhaseLock

    # GIVEN 50 Hz ticks drained at the tick, telemetry arriving 2 ms after each tick (each
    # sample would wait 18 ms for the next tick)
    period = 0.02
    s = TickSchedule(period, 0.0)
    lock = PhaseLock(period, offset=0.25)
    steps = []
    for k in range(4000):
        lock.arrival(k * period + 0.002, s)
        step = lock.slew(s)
        steps.append(step)
        s.shift(step)
    # THEN each tick ends up a quarter period (5 ms) after the arrival before it, within the
    # deadband, slewed 50 us at a time at most
    tick_after_arrival = (s.t0_s - 0.002) % period
    assert abs(tick_after_arrival - 0.25 * period) <= 0.1 * period + 1e-4
    assert max(abs(x) for x in steps) <= 5e-5 + 1e-12


def test_a_phase_lock_offset_outside_one_period_is_refused():
    from genex_companion.runtime.clock import PhaseLock

    with pytest.raises(ValueError, match="offset"):
        PhaseLock(0.02, offset=1.0)
