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
