"""`ltl_coord_core.sim.kappa_divergence`: turns applied recovered from the recorded kappa, the largest
divergence between agents and the steps with two active agents.

Ground truth is drawn first (each agent's number of applied turns per step, fewer than N new turns
between two of its answers, some steps unanswered) and the record is derived from it
(kappa = turns mod N + 1, 0 where the agent did not answer); the functions must recover it.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from ltl_coord_core.sim.kappa_divergence import divergence_summary, turns_applied


def test_a_hand_example():
    # N = 3; agent 1 emits turn 0 at step 1 and applies it at once (kappa 2 at step 2), agent 2
    # receives it two steps late, agent 3 does not answer steps 2..3 (0 in the record)
    kappa = np.array([[1, 1, 1], [1, 1, 1], [2, 1, 0], [2, 1, 0], [2, 2, 2], [3, 3, 3]])
    mode = np.array([[1, 0, 0], [1, 0, 0], [0, 0, 0], [0, 0, 0], [0, 1, 0], [0, 0, 1]])
    assert turns_applied(kappa, 3).tolist() == [
        [0, 0, 0],
        [0, 0, 0],
        [1, 0, 0],
        [1, 0, 0],
        [1, 1, 1],
        [2, 2, 2],
    ]
    assert divergence_summary(kappa, mode, 0.01) == {
        "kappa_divergence": 1,
        "kappa_divergence_time": 0.02,
        "active_overlap_steps": 0,
        "longest_no_active_steps": 2,
    }


def test_wrap_around_and_overlap():
    # N = 2: kappa 1, 2, 1, 2 is 0, 1, 2, 3 turns; agent 2 lags two turns at step 2
    kappa = np.array([[1, 1], [2, 1], [1, 1], [2, 2], [2, 2]])
    mode = np.array([[1, 0], [0, 0], [1, 0], [1, 1], [1, 1]])
    assert turns_applied(kappa, 2)[:, 0].tolist() == [0, 1, 2, 3, 3]
    out = divergence_summary(kappa, mode, 0.5)
    assert out["kappa_divergence"] == 2 and out["kappa_divergence_time"] == 1.0
    assert out["active_overlap_steps"] == 2 and out["longest_no_active_steps"] == 1


def test_lockstep_record_has_no_divergence():
    kappa = np.repeat(np.array([1, 1, 2, 2, 3, 1, 1])[:, None], 4, axis=1)
    mode = np.zeros_like(kappa)
    mode[:, 0] = 1
    out = divergence_summary(kappa, mode, 0.01)
    assert out == {
        "kappa_divergence": 0,
        "kappa_divergence_time": None,
        "active_overlap_steps": 0,
        "longest_no_active_steps": 0,
    }


def test_an_agent_that_never_answered_is_left_out():
    kappa = np.array([[1, 0], [2, 0]])
    assert turns_applied(kappa, 2).tolist() == [[0, -1], [1, -1]]
    assert divergence_summary(kappa, np.zeros((2, 2)), 0.01)["kappa_divergence"] == 0


@settings(max_examples=200, deadline=None)
@given(data=st.data(), n=st.integers(1, 6), steps=st.integers(1, 40))
def test_turns_are_recovered_from_the_kappa_record(data, n, steps):
    truth = np.zeros((steps, n), dtype=np.int64)
    answered = np.zeros((steps, n), dtype=bool)
    for c in range(n):
        t = data.draw(st.integers(0, n - 1))  # turns applied at the first answer (step 0)
        for k in range(steps):
            answered[k, c] = data.draw(st.booleans()) or k == 0
            if answered[k, c] and k > 0:
                t += data.draw(st.integers(0, n - 1))  # fewer than N new turns between answers
            truth[k, c] = t
    kappa = np.where(answered, truth % n + 1, 0)
    got = turns_applied(kappa, n)
    assert got.tolist() == truth.tolist()
    expected = max(int(truth[k].max() - truth[k].min()) for k in range(steps))
    assert divergence_summary(kappa, np.zeros((steps, n)), 0.01)["kappa_divergence"] == expected


@settings(max_examples=200, deadline=None)
@given(rows=st.lists(st.lists(st.integers(0, 1), min_size=3, max_size=3), min_size=1, max_size=30))
def test_overlap_and_longest_gap_by_brute_force(rows):
    mode = np.array(rows)
    counts = [sum(r) for r in rows]
    longest = run = 0
    for c in counts:
        run = run + 1 if c == 0 else 0
        longest = max(longest, run)
    out = divergence_summary(np.ones_like(mode), mode, 0.01)
    assert out["active_overlap_steps"] == sum(c >= 2 for c in counts)
    assert out["longest_no_active_steps"] == longest
