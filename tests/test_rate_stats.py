"""Rate statistics of `topic hz` (pure): analytic values for regular and alternating intervals,
the sliding window, and the figures against an independent numpy computation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ltl_coord_cli.outputs.rate_stats import RateStats


def test_no_report_before_two_messages():
    s = RateStats()
    assert s.report() is None
    s.add(1.0)
    assert s.report() is None


def test_regular_50_hz():
    s = RateStats()
    for k in range(101):
        s.add(10.0 + k * 0.02)
    r = s.report()
    assert r.rate == pytest.approx(50.0, rel=1e-9)
    assert r.min_interval == pytest.approx(0.02) and r.max_interval == pytest.approx(0.02)
    assert r.std_interval == pytest.approx(0.0, abs=1e-12)
    assert r.window == 100 and s.count == 101


def test_alternating_intervals():
    # intervals 0.1, 0.3, 0.1, 0.3: mean 0.2 s -> 5 Hz, population std 0.1 s
    s = RateStats()
    t = 0.0
    s.add(t)
    for d in (0.1, 0.3, 0.1, 0.3):
        t += d
        s.add(t)
    r = s.report()
    assert r.rate == pytest.approx(5.0)
    assert (r.min_interval, r.max_interval) == (pytest.approx(0.1), pytest.approx(0.3))
    assert r.std_interval == pytest.approx(0.1)


def test_window_forgets_old_intervals():
    s = RateStats(window=3)
    for t in (0.0, 1.0, 2.0, 2.1, 2.2, 2.3):  # last three intervals are 0.1 s
        s.add(t)
    r = s.report()
    assert r.window == 3 and r.rate == pytest.approx(10.0) and r.max_interval == pytest.approx(0.1)


def test_bad_window():
    with pytest.raises(ValueError, match="window"):
        RateStats(window=0)


@settings(max_examples=100, deadline=None)
@given(
    st.lists(st.floats(min_value=1e-4, max_value=10.0), min_size=1, max_size=60),
    st.integers(min_value=1, max_value=80),
)
def test_matches_numpy(intervals, window):
    s = RateStats(window=window)
    stamps = np.concatenate([[0.0], np.cumsum(intervals)])
    for t in stamps:
        s.add(float(t))
    d = np.diff(stamps)[-window:]
    r = s.report()
    assert r.window == len(d)
    assert r.rate == pytest.approx(1.0 / d.mean(), rel=1e-9)
    assert r.min_interval == pytest.approx(d.min(), rel=1e-9)
    assert r.max_interval == pytest.approx(d.max(), rel=1e-9)
    assert r.std_interval == pytest.approx(d.std(), rel=1e-6, abs=1e-9)
