"""Agent input validation: messages with NaN/Inf, wrong agent ids, steps from
the past, wrong array sizes and malformed events are rejected by `AgentCore` (the node counts each
`InvalidInput.kind` and warns, `agent_node._drop`), and a team run with such messages injected at
many steps is bit-identical to the in-process reference run (`run_inprocess`, a separate
implementation of the same contract)."""

from __future__ import annotations

import math
import random
from collections import Counter

import numpy as np
import pytest

from lockstep_harness import close_step, deliver, samples_of
from ltl_coord_core.agent_core import AgentCore, InvalidInput, SensingSample, StateSample
from ltl_coord_core.control.hybrid import GoalEvent
from ltl_coord_core.sim.inprocess import run_inprocess
from ltl_coord_core.sim.stepper import TeamStepper

DURATION = 46.0  # [s]: covers the paper run's first goal event (44.48 s)
NAN, INF = float("nan"), float("inf")


def _core(scenario, plans, agent_id=2):
    return AgentCore.from_scenario(scenario, agent_id, plans[agent_id])


def _sensing(aid, step, ids, positions, radii=None, d_con=None):
    k = len(ids)
    return SensingSample(
        aid,
        step,
        tuple(ids),
        np.asarray(positions, dtype=float).reshape(-1, 3),
        np.full(k, 1.0) if radii is None else np.asarray(radii, dtype=float),
        np.full(k, 4.0) if d_con is None else np.asarray(d_con, dtype=float),
        np.zeros((k, 3)),
    )


def _event(turn=0, time=0.5, agent=1, plan_index=0, position=(-5.0, 0.0, 5.0)):
    return GoalEvent(turn, time, agent, "c2", frozenset({"b1"}), plan_index, position)


# Cases tests/test_lockstep_core.py does not have; each with the counter it must go to.
STATE_CASES = [
    ("velocity NaN", lambda: StateSample(2, 0, np.zeros(3), np.array([0.0, NAN, 0.0]), 0), "non_finite"),
    ("velocity -Inf", lambda: StateSample(2, 0, np.zeros(3), np.array([0.0, 0.0, -INF]), 0), "non_finite"),
    ("position +Inf", lambda: StateSample(2, 0, np.array([INF, 0.0, 0.0]), np.zeros(3), 0), "non_finite"),
    ("velocity size 4", lambda: StateSample(2, 0, np.zeros(3), np.zeros(4), 0), "wrong_size"),
    ("position (1,3)", lambda: StateSample(2, 0, np.zeros((1, 3)), np.zeros(3), 0), "wrong_size"),
    ("negative turns", lambda: StateSample(2, 0, np.zeros(3), np.zeros(3), -1), "invalid"),
    ("unknown id", lambda: StateSample(99, 0, np.zeros(3), np.zeros(3), 0), "wrong_id"),
]
SENSING_CASES = [
    ("wrong id", lambda: _sensing(1, 0, [3], [[0, 0, 0]]), "wrong_id"),
    ("negative step", lambda: _sensing(2, -3, [], []), "invalid"),
    ("radius NaN", lambda: _sensing(2, 0, [1], [[0, 0, 0]], radii=[NAN]), "non_finite"),
    ("d_con Inf", lambda: _sensing(2, 0, [1], [[0, 0, 0]], d_con=[INF]), "non_finite"),
    ("d_con zero", lambda: _sensing(2, 0, [1], [[0, 0, 0]], d_con=[0.0]), "invalid"),
    ("radii too short", lambda: _sensing(2, 0, [1, 3], [[0, 0, 0], [1, 1, 1]], radii=[1.0]), "wrong_size"),
    ("d_con too long", lambda: _sensing(2, 0, [1], [[0, 0, 0]], d_con=[4.0, 4.0]), "wrong_size"),
    (
        "positions (k,2)",
        lambda: SensingSample(2, 0, (1,), np.zeros((1, 2)), np.ones(1), np.full(1, 4.0), np.zeros((1, 3))),
        "wrong_size",
    ),
    (
        "velocities (k,2)",
        lambda: SensingSample(2, 0, (1,), np.zeros((1, 3)), np.ones(1), np.full(1, 4.0), np.zeros((1, 2))),
        "wrong_size",
    ),
    (
        "velocities for 2 of 1",
        lambda: SensingSample(2, 0, (1,), np.zeros((1, 3)), np.ones(1), np.full(1, 4.0), np.zeros((2, 3))),
        "wrong_size",
    ),
    (
        "velocity NaN",
        lambda: SensingSample(
            2, 0, (1,), np.zeros((1, 3)), np.ones(1), np.full(1, 4.0), np.array([[0.0, NAN, 0.0]])
        ),
        "non_finite",
    ),
]
EVENT_CASES = [
    ("unknown agent", lambda: (_event(agent=42), 50), "invalid"),
    ("negative turn", lambda: (_event(turn=-1), 50), "invalid"),
    ("negative step", lambda: (_event(), -1), "invalid"),
    ("negative plan index", lambda: (_event(plan_index=-2), 50), "invalid"),
    ("position NaN", lambda: (_event(position=(NAN, 0.0, 0.0)), 50), "non_finite"),
    ("time Inf", lambda: (_event(time=INF), 50), "non_finite"),
]


def _answers_step0_like_a_fresh_core(scenario, plans, core) -> None:
    """After a rejection the core answers step 0 exactly as a core that never saw bad input."""
    x0 = np.array(scenario.agent(2).initial_position, dtype=float)
    fresh = _core(scenario, plans)
    expected = fresh.offer_state(StateSample(2, 0, x0, np.zeros(3), 0)) + fresh.offer_sensing(
        _sensing(2, 0, [], [])
    )
    got = core.offer_state(StateSample(2, 0, x0, np.zeros(3), 0)) + core.offer_sensing(_sensing(2, 0, [], []))
    assert len(got) == len(expected) == 1
    np.testing.assert_array_equal(got[0].u, expected[0].u)
    assert got[0]._replace(u=None) == expected[0]._replace(u=None)


@pytest.mark.parametrize("what, bad, kind", STATE_CASES, ids=[c[0] for c in STATE_CASES])
def test_bad_state_is_rejected_with_its_counter(scenario, plans, what, bad, kind):
    core = _core(scenario, plans)
    with pytest.raises(InvalidInput) as err:
        core.offer_state(bad())
    assert err.value.kind == kind and str(err.value)
    _answers_step0_like_a_fresh_core(scenario, plans, core)


@pytest.mark.parametrize("what, bad, kind", SENSING_CASES, ids=[c[0] for c in SENSING_CASES])
def test_bad_sensing_is_rejected_with_its_counter(scenario, plans, what, bad, kind):
    core = _core(scenario, plans)
    with pytest.raises(InvalidInput) as err:
        core.offer_sensing(bad())
    assert err.value.kind == kind and str(err.value)
    _answers_step0_like_a_fresh_core(scenario, plans, core)


@pytest.mark.parametrize("what, bad, kind", EVENT_CASES, ids=[c[0] for c in EVENT_CASES])
def test_bad_event_is_rejected_and_not_applied(scenario, plans, what, bad, kind):
    core = _core(scenario, plans)
    event, step = bad()
    with pytest.raises(InvalidInput) as err:
        core.offer_event(event, step)
    assert err.value.kind == kind
    # the rejected event was not buffered: a state announcing one completed turn keeps waiting
    x0 = np.array(scenario.agent(2).initial_position, dtype=float)
    assert core.offer_state(StateSample(2, 51, x0, np.zeros(3), 1)) == []
    assert core.offer_sensing(_sensing(2, 51, [], [])) == []
    assert core.hybrid.turn == 0


def test_messages_from_the_past_are_stale(scenario, plans):
    core = _core(scenario, plans)
    x0 = np.array(scenario.agent(2).initial_position, dtype=float)
    for step in (0, 1):
        core.offer_state(StateSample(2, step, x0, np.zeros(3), 0))
        assert len(core.offer_sensing(_sensing(2, step, [], []))) == 1
    for step in (0, 1):
        with pytest.raises(InvalidInput) as err:
            core.offer_state(StateSample(2, step, x0, np.zeros(3), 0))
        assert err.value.kind == "stale"
        with pytest.raises(InvalidInput) as err:
            core.offer_sensing(_sensing(2, step, [], []))
        assert err.value.kind == "stale"


def _bad_messages(aid: int, k: int, rng: random.Random) -> list[tuple[str, object]]:
    """A few invalid messages addressed to agent `aid` at step k (never valid for it)."""
    other = aid % 5 + 1
    pool = [
        ("state", StateSample(aid, k, np.array([NAN, 0.0, 0.0]), np.zeros(3), 0)),
        ("state", StateSample(aid, k, np.zeros(3), np.array([0.0, INF, 0.0]), 0)),
        ("state", StateSample(other, k, np.zeros(3), np.zeros(3), 0)),
        ("state", StateSample(aid, k, np.zeros(2), np.zeros(3), 0)),
        ("sensing", _sensing(aid, k, [other], [[NAN, 0, 0]])),
        ("sensing", _sensing(aid, k, [other, other], [[0, 0, 0], [1, 1, 1]])),
        ("sensing", _sensing(aid, k, [99], [[0, 0, 0]])),
        (
            "sensing",
            SensingSample(aid, k, (other,), np.zeros((2, 3)), np.ones(1), np.full(1, 4.0), np.zeros((1, 3))),
        ),
        ("event", (k, _event(agent=77))),
        ("event", (k, _event(turn=-1))),
        ("event", (k, _event(position=(0.0, NAN, 0.0)))),
    ]
    if k > 0:  # the past: the step this agent already answered
        pool.append(("state", StateSample(aid, k - 1, np.zeros(3), np.zeros(3), 0)))
        pool.append(("sensing", _sensing(aid, k - 1, [], [])))
    return rng.sample(pool, 2)


def test_team_run_with_injected_bad_messages_equals_reference(scenario, plans):
    reference = run_inprocess(scenario, duration=DURATION, plans=plans)
    assert reference.events, "the horizon must contain a goal event"
    rng = random.Random(8)
    cores = {a.id: AgentCore.from_scenario(scenario, a.id, plans[a.id]) for a in scenario.agents}
    sim = TeamStepper(scenario, duration=DURATION)
    published: list[tuple[int, GoalEvent]] = []
    dropped: Counter[str] = Counter()  # what agent_node._drop counts
    injected = 0
    while True:
        k = sim.k
        answers = {}
        for r, aid in enumerate(sim.ids):
            core = cores[aid]
            bad = _bad_messages(aid, k, rng) if k % 7 == 0 else []
            injected += len(bad)
            state, sensing = samples_of(sim, r)
            good = [("event", ev) for ev in published] + [("state", state), ("sensing", sensing)]
            queue = good + bad
            rng.shuffle(queue)
            for kind, payload in queue:
                try:
                    outs = deliver(core, kind, payload)
                except InvalidInput as exc:
                    dropped[exc.kind] += 1
                    continue
                for out in outs:
                    answers[aid] = out
        for out in answers.values():
            if out.event is not None:
                published.append((out.step, out.event))
        if close_step(sim, answers):
            break
    for step, ev in published:
        sim.record_event(ev, step)
    assert sum(dropped.values()) == injected > 1000
    assert set(dropped) == {"non_finite", "wrong_id", "wrong_size", "invalid", "stale"}
    assert all(not c.conflicts for c in cores.values())
    traj = sim.trajectory()
    assert [e.to_json() for e in sim.event_list()] == [e.to_json() for e in reference.events]
    for key in ("x", "v", "u", "a_hat", "kappa", "plan_index"):
        np.testing.assert_array_equal(traj[key], reference.trajectory[key], err_msg=key)


def test_a_state_from_the_future_is_not_used(scenario, plans):
    """Lockstep: after answering step k, only step k + 1 can legitimately arrive; a state claiming
    step k + 1 must not survive to be paired with the real sensing of k + 1."""
    core = _core(scenario, plans)
    x0 = np.array(scenario.agent(2).initial_position, dtype=float)
    core.offer_state(StateSample(2, 0, x0, np.zeros(3), 0))
    core.offer_sensing(_sensing(2, 0, [], []))
    bogus = StateSample(2, 5, x0 + 100.0, np.zeros(3), 0)
    try:
        core.offer_state(bogus)
    except InvalidInput as exc:
        assert exc.kind in ("future", "invalid")
    for step in range(1, 5):
        core.offer_state(StateSample(2, step, x0, np.zeros(3), 0))
        core.offer_sensing(_sensing(2, step, [], []))
    outs = core.offer_sensing(_sensing(2, 5, [], []))  # the real state of step 5 is late
    assert outs == [] or math.dist(outs[0].goal_position, x0.tolist()) == pytest.approx(outs[0].goal_distance)
