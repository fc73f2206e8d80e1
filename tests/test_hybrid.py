"""Algorithm 1 state machine (`ltl_coord_core.control.hybrid`).

Expected values come from hand-computed sequences and from an index formula written separately
from `next_plan_index` (closed form over the number of advances)."""

from __future__ import annotations

from dataclasses import dataclass

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ltl_coord_core.control.hybrid import (
    ApplyResult,
    GoalEvent,
    HybridAgent,
    HybridError,
    next_plan_index,
    next_priority,
)


@dataclass(frozen=True)
class Step:
    point: str
    position: tuple[float, float, float]
    services: frozenset[str]


def make_plan(length: int, agent: int = 1) -> tuple[Step, ...]:
    return tuple(
        Step(f"p{k}", (float(10 * k), 0.0, 0.0), frozenset({f"s{agent}_{k}"})) for k in range(length)
    )


def closed_form_index(advances: int, prefix: int, total: int) -> int:
    """Plan index after `advances` goal events: straight through, then the suffix repeated."""
    if advances < total:
        return advances
    return prefix + (advances - prefix) % (total - prefix)


def paper_update_one_based(s: int, prefix: int, total: int) -> int:
    """Algorithm 1 in the paper's 1-based indices, with the parentheses the text needs.

    Valid for L >= 2 only: with L = 1, (L + 1) mod L = 0 would give index l + 0."""
    if s < total:
        return s + 1
    return (s + 1) % total + prefix


def test_hand_computed_index_sequence():
    # l = 2 prefix steps, L = 4 steps in all: 0 1 | 2 3 | 2 3 | 2 ...
    s, seen = 0, [0]
    for _ in range(7):
        s = next_plan_index(s, 2, 4)
        seen.append(s)
    assert seen == [0, 1, 2, 3, 2, 3, 2, 3]


def test_index_without_prefix_loops_whole_plan():
    s, seen = 0, [0]
    for _ in range(5):
        s = next_plan_index(s, 0, 3)
        seen.append(s)
    assert seen == [0, 1, 2, 0, 1, 2]


@given(st.integers(0, 6), st.integers(1, 6), st.integers(0, 40))
def test_index_matches_closed_form_and_paper_formula(prefix, suffix, advances):
    total = prefix + suffix
    paper_applies = total >= 2
    s = 0
    s_paper = 1
    for _ in range(advances):
        s = next_plan_index(s, prefix, total)
        s_paper = paper_update_one_based(s_paper, prefix, total)
    assert s == closed_form_index(advances, prefix, total)
    if paper_applies:
        assert s == s_paper - 1


def test_single_step_plan_stays_on_its_step():
    assert next_plan_index(0, 0, 1) == 0


def test_priority_wraps_n_to_1():
    assert [next_priority(k, 5) for k in range(1, 6)] == [2, 3, 4, 5, 1]
    assert next_priority(1, 1) == 1


def agent(agent_id=1, priority=1, n=3, prefix=1, total=3, priorities=None):
    return HybridAgent(agent_id, priority, n, 1.0, make_plan(total, agent_id), prefix, priorities)


def test_goal_reached_only_when_active_and_strictly_inside():
    a = agent(agent_id=2, priority=2)
    assert not a.active and a.mode == 0
    assert not a.goal_reached((0.0, 0.0, 0.0))  # at the goal but passive
    a.kappa = 2
    assert a.active and a.mode == 1
    assert a.goal_reached((0.0, 0.999, 0.0))
    assert not a.goal_reached((0.0, 1.0, 0.0))  # ||x - c|| < r_i is strict (open sphere)
    assert not a.goal_reached((0.6, 0.6, 0.6))  # distance 1.039


def test_make_event_requires_active_and_goal():
    a = agent(agent_id=2, priority=2)
    with pytest.raises(HybridError, match="agent 2 is passive"):
        a.make_event(0.0, (0.0, 0.0, 0.0))
    a.kappa = 2
    with pytest.raises(HybridError, match="not at its goal p0"):
        a.make_event(0.0, (5.0, 0.0, 0.0))
    ev = a.make_event(1.25, (0.5, 0.0, 0.0))
    assert ev == GoalEvent(0, 1.25, 2, "p0", frozenset({"s2_0"}), 0, (0.5, 0.0, 0.0))


def test_own_event_advances_s_and_kappa():
    a = agent(agent_id=1, priority=1, n=3)
    ev = a.make_event(0.5, (0.0, 0.0, 0.0))
    assert a.apply_event(ev) is ApplyResult.APPLIED
    assert (a.kappa, a.s, a.turn, a.active) == (2, 1, 1, False)
    assert a.goal.point == "p1"


def test_other_agents_event_moves_kappa_only():
    a = agent(agent_id=2, priority=2, n=3)
    ev = GoalEvent(0, 0.5, 1, "c1", frozenset({"r1"}), 0, (0.0, 0.0, 0.0))
    assert a.apply_event(ev) is ApplyResult.APPLIED
    assert (a.kappa, a.s, a.active) == (2, 0, True)


def test_duplicate_ignored_and_conflict_reported():
    a = agent(agent_id=2, priority=2, n=3)
    ev = GoalEvent(0, 0.5, 1, "c1", frozenset({"r1"}), 0, (0.0, 0.0, 0.0))
    assert a.apply_event(ev) is ApplyResult.APPLIED
    assert a.apply_event(ev) is ApplyResult.DUPLICATE
    other = GoalEvent(0, 0.7, 1, "c1", frozenset({"r1"}), 0, (0.0, 0.0, 0.0))
    assert a.apply_event(other) is ApplyResult.CONFLICT
    assert (a.kappa, a.turn) == (2, 1)
    assert a.conflicts[-1].reason == "turn 0 was already applied with another event"
    assert a.conflicts[-1].kept == ev and a.conflicts[-1].rejected == other


def test_future_turn_buffered_until_predecessor():
    a = agent(agent_id=3, priority=3, n=3)
    e0 = GoalEvent(0, 0.5, 1, "c1", frozenset(), 0, (0.0, 0.0, 0.0))
    e1 = GoalEvent(1, 0.9, 2, "c2", frozenset(), 0, (0.0, 0.0, 0.0))
    assert a.apply_event(e1) is ApplyResult.BUFFERED
    assert (a.kappa, a.turn, a.pending_turns) == (1, 0, (1,))
    assert a.apply_event(e1) is ApplyResult.DUPLICATE
    assert a.apply_event(e0) is ApplyResult.APPLIED
    assert (a.kappa, a.turn, a.pending_turns, a.active) == (3, 2, (), True)


def test_event_from_wrong_agent_is_conflict_when_priorities_known():
    a = agent(agent_id=2, priority=2, n=3, priorities={1: 1, 2: 2, 3: 3})
    ev = GoalEvent(0, 0.5, 3, "c1", frozenset(), 0, (0.0, 0.0, 0.0))
    assert a.apply_event(ev) is ApplyResult.CONFLICT
    assert (a.kappa, a.turn) == (1, 0)
    assert "event from agent 3" in a.conflicts[0].reason


def test_event_json_round_trip():
    ev = GoalEvent(3, 12.5, 4, "c3", frozenset({"g4", "x"}), 5, (1.0, 2.0, 3.0))
    data = ev.to_json()
    assert data == {
        "turn": 3,
        "time": 12.5,
        "agent": 4,
        "point": "c3",
        "services": ["g4", "x"],
        "plan_index": 5,
        "position": [1.0, 2.0, 3.0],
    }
    assert GoalEvent.from_json(data) == ev


@st.composite
def team_and_deliveries(draw):
    n = draw(st.integers(1, 5))
    ids = draw(st.lists(st.integers(1, 50), min_size=n, max_size=n, unique=True))
    prios = draw(st.permutations(list(range(1, n + 1))))
    plans = {i: (draw(st.integers(0, 3)), draw(st.integers(1, 4))) for i in ids}  # (l, L - l)
    turns = draw(st.integers(0, 25))
    # per receiving agent: a delivery order of event indices, with duplicates
    deliveries = {}
    for i in ids:
        extra = draw(st.lists(st.integers(0, max(turns - 1, 0)), max_size=6)) if turns else []
        order = draw(st.permutations(list(range(turns)) + extra))
        deliveries[i] = order
    return n, ids, dict(zip(ids, prios)), plans, turns, deliveries


@settings(max_examples=200, deadline=None)
@given(team_and_deliveries())
def test_random_interleavings_converge(data):
    n, ids, prio, plans, turns, deliveries = data
    by_priority = {p: i for i, p in prio.items()}
    # reference sequence, written without the state machine: turn t belongs to priority t mod N + 1
    advances = {i: 0 for i in ids}
    events = []
    for t in range(turns):
        owner = by_priority[t % n + 1]
        n_pre, suffix = plans[owner]
        k = closed_form_index(advances[owner], n_pre, n_pre + suffix)
        step = make_plan(n_pre + suffix, owner)[k]
        events.append(GoalEvent(t, 0.1 * t, owner, step.point, step.services, k, (0.0, 0.0, 0.0)))
        advances[owner] += 1
    agents = {i: HybridAgent(i, prio[i], n, 1.0, make_plan(sum(plans[i]), i), plans[i][0], prio) for i in ids}
    for i, order in deliveries.items():
        for e in order:
            assert agents[i].apply_event(events[e]) is not ApplyResult.CONFLICT
    expected_kappa = turns % n + 1
    assert {a.kappa for a in agents.values()} == {expected_kappa}
    assert sum(a.active for a in agents.values()) == 1
    for i, a in agents.items():
        n_pre, suffix = plans[i]
        assert a.turn == turns and not a.conflicts and a.pending_turns == ()
        assert a.s == closed_form_index(advances[i], n_pre, n_pre + suffix)


@settings(max_examples=50, deadline=None)
@given(st.integers(2, 5), st.integers(1, 30))
def test_team_emitting_through_make_event(n, turns):
    """Each turn the active agent makes the event itself (at its goal); all agents apply it."""
    plans = {i: make_plan(4, i) for i in range(1, n + 1)}
    agents = [HybridAgent(i, i, n, 1.0, plans[i], 1) for i in range(1, n + 1)]
    order = []
    for _ in range(turns):
        active = [a for a in agents if a.active]
        assert len(active) == 1
        a = active[0]
        ev = a.make_event(0.0, a.goal.position)
        assert ev.services == a.goal.services
        order.append((a.agent_id, ev.plan_index))
        for b in reversed(agents):
            assert b.apply_event(ev) is ApplyResult.APPLIED
    # priorities 1..n in turn, each agent's plan index 0 1 2 3 1 2 3 ... (l = 1, L = 4)
    expected = []
    count = {i: 0 for i in range(1, n + 1)}
    for t in range(turns):
        i = t % n + 1
        expected.append((i, ([0] + [1, 2, 3] * 10)[count[i]]))
        count[i] += 1
    assert order == expected
