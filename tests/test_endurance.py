"""The paper team runs its infinite task for 20,000 s in-process (20 times the paper's run): no
invariant breaks, every estimate stays within its bound, the goal cadence of the last 5,000 s is
within 1.5x of the first 5,000 s, and trajectory.npz stays under its size bound.

Slow (opt-in): 2 million control steps take about 15 min on a quiet 2-core machine. Before the
bounded adaptation law this run broke an edge at t = 7302 s."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from ltl_coord_core.sim import rundir
from ltl_coord_core.sim.inprocess import run_inprocess
from ltl_coord_core.sim.record_plan import RECORD_MAX_BYTES

DURATION = 20_000.0  # [s]
SPAN = 5_000.0  # [s] the first and the last part compared


def _mean_gap(times: list[float], lo: float, hi: float) -> float:
    """Mean time between consecutive goal events whose later event lies in [lo, hi) [s]."""
    gaps = [b - a for a, b in itertools.pairwise(times) if lo <= b < hi]
    assert len(gaps) >= 10, (lo, hi, len(gaps))
    return float(np.mean(gaps))


@pytest.mark.slow
def test_the_paper_team_runs_20000_s(scenario, plans, tmp_path):
    result = run_inprocess(scenario, duration=DURATION, out_dir=tmp_path, plans=plans)
    s = result.summary
    assert s["ok"], result.message
    assert not (s["collisions"] or s["connectivity_breaks"] or s["non_finite"] or s["hybrid_violations"])
    assert s["sim_time"] == pytest.approx(DURATION)
    bars = {a.id: a.a_bar for a in scenario.agents}
    assert s["a_hat_max"] <= max(bars.values())
    for agent, a_hat in s["a_hat_final"].items():
        assert a_hat <= bars[int(agent)]
    times = [e.time for e in result.events]
    first = _mean_gap(times, 0.0, SPAN)
    last = _mean_gap(times, DURATION - SPAN, DURATION)
    assert last <= 1.5 * first and first <= 1.5 * last, (first, last)
    assert (tmp_path / rundir.TRAJECTORY_FILE).stat().st_size <= RECORD_MAX_BYTES
    assert s["record"]["decimated"]
