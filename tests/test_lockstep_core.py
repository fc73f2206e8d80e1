"""The distributed run's step logic without DDS: five AgentCore objects (the agent nodes' logic) and
a TeamStepper (the simulator node's), with messages delivered in a shuffled order each step —
events before or after the state, sensing before or after the state, echoes of own events,
duplicates and invalid samples — reproduce the in-process reference run exactly.

The reference is `run_inprocess`, which drives the same objects in the orderly way (one message of
each kind per agent per step); the comparison is bitwise, so delivery order must not matter.
"""

from __future__ import annotations

import random

import numpy as np
import pytest

from lockstep_harness import close_step, deliver, samples_of
from ltl_coord_core.agent_core import AgentCore, InvalidInput, SensingSample, StateSample
from ltl_coord_core.planning import plan_team
from ltl_coord_core.sim.inprocess import run_inprocess
from ltl_coord_core.sim.stepper import TeamStepper

DURATION = 46.0  # [s]: the paper run's first goal event is at 44.48 s


@pytest.fixture(scope="module")
def reference(scenario):
    return run_inprocess(scenario, duration=DURATION)


def _lockstep(scenario, seed: int):
    rng = random.Random(seed)
    plans = plan_team(scenario)
    cores = {a.id: AgentCore.from_scenario(scenario, a.id, plans[a.id]) for a in scenario.agents}
    sim = TeamStepper(scenario, duration=DURATION)
    published = []  # (step, GoalEvent) on the event topic, kept as transient-local history
    drops = 0
    while True:
        k = sim.k
        answers = {}
        deliveries = []
        for r, aid in enumerate(sim.ids):
            state, sensing = samples_of(sim, r)
            deliveries.append((aid, "state", state))
            deliveries.append((aid, "sensing", sensing))
            # every agent sees the whole event history again (duplicates must be harmless)
            deliveries.extend((aid, "event", ev) for ev in published)
        rng.shuffle(deliveries)
        pending = list(deliveries)
        while pending:
            aid, kind, payload = pending.pop(0)
            for out in deliver(cores[aid], kind, payload):
                answers[aid] = out
                if out.event is not None:
                    published.append((out.step, out.event))
                    # the new event reaches the other agents at random later positions
                    for other in sim.ids:
                        pending.insert(rng.randrange(len(pending) + 1), (other, "event", published[-1]))
        # a stale and a wrong-id sample are rejected, never used
        for aid, core in cores.items():
            with pytest.raises(InvalidInput):
                core.offer_state(StateSample(aid, k, np.zeros(3), np.zeros(3), 0))
            with pytest.raises(InvalidInput):
                core.offer_state(StateSample(aid + 100, k + 1, np.zeros(3), np.zeros(3), 0))
            drops += 2
        if close_step(sim, answers):
            break
    for step, ev in published:
        sim.record_event(ev, step)
    assert all(not c.conflicts for c in cores.values())
    return sim, drops


@pytest.mark.parametrize("seed", [1])
def test_shuffled_lockstep_equals_inprocess_run(scenario, reference, seed):
    sim, _ = _lockstep(scenario, seed)
    ref = reference.trajectory
    traj = sim.trajectory()
    assert reference.events, "the reference run must contain the first goal event"
    assert [e.to_json() for e in sim.event_list()] == [e.to_json() for e in reference.events]
    for key in ("x", "v", "u", "a_hat", "mode", "kappa", "plan_index"):
        np.testing.assert_array_equal(traj[key], ref[key], err_msg=key)
    np.testing.assert_allclose(traj["goal_distance"], ref["goal_distance"], rtol=1e-14, atol=0)
    for key in ("pairs", "initial_edges", "time", "agent_ids"):
        np.testing.assert_array_equal(traj[key], ref[key], err_msg=key)
    for key in ("beta_col", "beta_con"):  # derived from x; both sides may round differently
        np.testing.assert_allclose(traj[key], ref[key], rtol=1e-12, atol=1e-15, err_msg=key)
    summary = sim.summary(1.0, plan_team(scenario), {}, backend="inprocess")
    for key in (
        "goals_reached",
        "goal_times",
        "behaviours",
        "first_goal_order",
        "min_clearance",
        "max_edge_ratio",
        "collisions",
        "connectivity_breaks",
        "initial_edges",
        "steps",
    ):
        assert summary[key] == reference.summary[key], key


def _core(scenario, agent_id=2):
    return AgentCore.from_scenario(scenario, agent_id, plan_team(scenario)[agent_id])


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


@pytest.mark.parametrize(
    "bad, kind",
    [
        (lambda: StateSample(2, 0, np.array([np.nan, 0.0, 0.0]), np.zeros(3), 0), "non_finite"),
        (lambda: StateSample(2, 0, np.zeros(2), np.zeros(3), 0), "wrong_size"),
        (lambda: StateSample(3, 0, np.zeros(3), np.zeros(3), 0), "wrong_id"),
        (lambda: StateSample(2, -1, np.zeros(3), np.zeros(3), 0), "invalid"),
        (lambda: _sensing(2, 0, [1, 3], [[0, 0, 0]]), "wrong_size"),
        (lambda: _sensing(2, 0, [1], [[0, np.inf, 0]]), "non_finite"),
        (lambda: _sensing(2, 0, [2], [[0, 0, 0]]), "invalid"),  # itself
        (lambda: _sensing(2, 0, [9], [[0, 0, 0]]), "invalid"),  # unknown agent
        (lambda: _sensing(2, 0, [1, 1], [[0, 0, 0], [1, 1, 1]]), "invalid"),  # duplicate
        (lambda: _sensing(2, 0, [1], [[0, 0, 0]], radii=[0.0]), "invalid"),
    ],
)
def test_invalid_input_is_rejected_and_never_used(scenario, bad, kind):
    core = _core(scenario)
    sample = bad()
    offer = core.offer_state if isinstance(sample, StateSample) else core.offer_sensing
    with pytest.raises(InvalidInput) as err:
        offer(sample)
    assert err.value.kind == kind
    # nothing was buffered: a valid pair of step 0 is answered on its own
    x0 = np.array(scenario.agent(2).initial_position, dtype=float)
    assert core.offer_state(StateSample(2, 0, x0, np.zeros(3), 0)) == []
    outs = core.offer_sensing(_sensing(2, 0, [], []))
    assert [o.step for o in outs] == [0] and np.isfinite(outs[0].u).all()


def test_a_state_waits_for_the_events_it_announces(scenario):
    """turns_completed = 1: u(k) is computed only once the event of an earlier step arrived,
    whether the event comes before or after the state; an event of step k itself waits."""
    from ltl_coord_core.control.hybrid import GoalEvent

    event = GoalEvent(0, 0.5, 1, "c2", frozenset({"b1"}), 0, (-5.0, 0.0, 5.0))
    x0 = np.array(scenario.agent(2).initial_position, dtype=float)
    for event_first in (True, False):
        core = _core(scenario)
        if event_first:
            assert core.offer_event(event, 50) == []
        assert core.offer_state(StateSample(2, 51, x0, np.zeros(3), 1)) == []
        outs = core.offer_sensing(_sensing(2, 51, [], []))
        if not event_first:
            assert outs == []
            outs = core.offer_event(event, 50)
        assert [o.step for o in outs] == [51] and outs[0].active and outs[0].kappa == 2
    # an event emitted at the step being answered is not applied before answering it
    core = _core(scenario)
    core.offer_event(event, 51)
    core.offer_state(StateSample(2, 51, x0, np.zeros(3), 0))
    outs = core.offer_sensing(_sensing(2, 51, [], []))
    assert [o.step for o in outs] == [51] and not outs[0].active and outs[0].kappa == 1


def test_in_process_answer_checks_the_lockstep_contract(scenario):
    """`AgentCore.answer` (the in-process loop's path, no message checks) still refuses a step out
    of order and a step whose announced events it does not hold; with the event it answers exactly
    as the message path does."""
    from ltl_coord_core.control.hybrid import GoalEvent

    event = GoalEvent(0, 0.5, 1, "c2", frozenset({"b1"}), 0, (-5.0, 0.0, 5.0))
    x0 = np.array(scenario.agent(2).initial_position, dtype=float)
    core = _core(scenario)
    with pytest.raises(RuntimeError, match="offered after step -1"):
        core.answer(StateSample(2, 3, x0, np.zeros(3), 0), _sensing(2, 3, [], []))
    with pytest.raises(RuntimeError, match="needs 1 events, 0 applied"):
        core.answer(StateSample(2, 0, x0, np.zeros(3), 1), _sensing(2, 0, [], []))
    fast, slow = _core(scenario), _core(scenario)
    fast.answer(StateSample(2, 0, x0, np.zeros(3), 0), _sensing(2, 0, [], []))
    slow.offer_state(StateSample(2, 0, x0, np.zeros(3), 0))
    slow.offer_sensing(_sensing(2, 0, [], []))
    for c in (fast, slow):
        c.offer_event(event, 0)
    got = fast.answer(StateSample(2, 1, x0, np.zeros(3), 1), _sensing(2, 1, [], []))
    slow.offer_state(StateSample(2, 1, x0, np.zeros(3), 1))
    (want,) = slow.offer_sensing(_sensing(2, 1, [], []))
    assert got.active and got.kappa == 2
    assert np.array_equal(got.u, want.u) and got._replace(u=None) == want._replace(u=None)
