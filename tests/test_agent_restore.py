"""`AgentCore.restore` (agent crash and restart), without ROS: a team of AgentCore objects
driven in lockstep against a TeamStepper; at chosen steps an agent's core is replaced by a new one
that gets only what a restarted agent node gets (the event history, its last step, the a_hat its
last command carried and N0 from the scenario). Oracle: the fault-free run of the same team —
every output from the restart on must be identical (bitwise), events included."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lockstep_harness import close_step, deliver, samples_of
from ltl_coord_core.agent_core import AgentCore, scenario_initial_neighbours
from ltl_coord_core.sim.stepper import TeamStepper

# The paper run: agent 1 (active) reaches c2 at step 4448 (t = 44.48 s), then agent 2 is active.
STEPS = 4600
RESTARTS = {
    1000: 3,  # a passive agent, before any event
    2000: 1,  # the active agent, before any event
    4460: 1,  # agent 1 again, after its own goal: kappa_1 and s_1 come from the history
    4500: 2,
}  # the newly active agent, after the hand-over


def _team_run(scenario, plans, restarts: dict[int, int]):
    """Outputs per agent per step; `restarts`: step K -> agent restarted before answering step K."""
    cores = {a.id: AgentCore.from_scenario(scenario, a.id, plans[a.id]) for a in scenario.agents}
    sim = TeamStepper(scenario, duration=STEPS * scenario.simulation.control_period)
    published = []  # (step, GoalEvent): the event topic's history
    outputs: dict[int, list] = {a.id: [] for a in scenario.agents}
    while True:
        k = sim.k
        if k in restarts:
            aid = restarts[k]
            old = cores[aid]
            new = AgentCore.from_scenario(scenario, aid, plans[aid])
            for step, event in published:  # transient-local history, the agent's own events included
                assert new.offer_event(event, step) == []
            # what the last command the simulator accepted carried: step k - 1, its stamp and
            # a_hat_next (the a_hat the old core holds after answering it)
            stamp_ns = round(outputs[aid][-1].time * 1e9)
            assert new.restore(k - 1, old.a_hat, scenario_initial_neighbours(scenario, aid), stamp_ns) == []
            cores[aid] = new
        answers = {}
        for r, aid in enumerate(sim.ids):
            state, sensing = samples_of(sim, r)
            for out in deliver(cores[aid], "state", state) + deliver(cores[aid], "sensing", sensing):
                answers[aid] = out
        for aid, out in answers.items():
            outputs[aid].append(out)
            if out.event is not None:
                published.append((out.step, out.event))
                for other, core in cores.items():
                    if other != aid:
                        core.offer_event(out.event, out.step)
        if close_step(sim, answers):
            break
    assert all(not c.conflicts for c in cores.values())
    return outputs, published


def _same(a, b) -> bool:
    """Two StepOutputs field by field, arrays bitwise."""
    return all(np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y for x, y in zip(a, b))


def test_restored_agents_answer_exactly_as_in_the_fault_free_run(scenario, plans):
    reference, ref_events = _team_run(scenario, plans, {})
    restarted, events = _team_run(scenario, plans, RESTARTS)
    assert [(s, e.turn, e.agent) for s, e in ref_events] == [(4448, 0, 1)]  # the goal is in the window
    assert [(s, e) for s, e in events] == [(s, e) for s, e in ref_events]
    for aid in reference:
        assert len(restarted[aid]) == len(reference[aid]) == STEPS + 1
        bad = [o.step for o, r in zip(restarted[aid], reference[aid]) if not _same(o, r)]
        assert bad == [], f"agent {aid} differs from step {bad[:1]}"
    # the restart after the goal really had to rebuild the hybrid state from the history
    assert reference[1][4460].plan_index != reference[1][0].plan_index
    assert reference[2][4500].active and not reference[2][0].active


def test_initial_neighbours_from_the_scenario_equal_the_first_sensing(scenario, plans):
    sim = TeamStepper(scenario, duration=1.0)
    for r, a in enumerate(scenario.agents):
        core = AgentCore.from_scenario(scenario, a.id, plans[a.id])
        state, sensing = samples_of(sim, r)
        core.offer_state(state)
        core.offer_sensing(sensing)
        assert core.n0 == scenario_initial_neighbours(scenario, a.id)
    # E(x(0)) of the paper scenario has 5 edges (the README's figure)
    assert sum(len(scenario_initial_neighbours(scenario, a.id)) for a in scenario.agents) == 2 * 5


def test_restore_refuses_what_a_restart_cannot_be(scenario, plans):
    core = AgentCore.from_scenario(scenario, 2, plans[2])
    with pytest.raises(ValueError, match="agent 2: restore to negative step -1"):
        core.restore(-1, 0.0, frozenset())
    with pytest.raises(ValueError, match="non-finite a_hat"):
        core.restore(5, math.nan, frozenset())
    with pytest.raises(ValueError, match=r"N0 names unknown agents \[2, 9\]"):
        core.restore(5, 0.0, frozenset({1, 2, 9}))
    sim = TeamStepper(scenario, duration=1.0)
    state, sensing = samples_of(sim, 1)
    core.offer_state(state)
    assert len(core.offer_sensing(sensing)) == 1
    with pytest.raises(ValueError, match="restore after step 0 was answered"):
        core.restore(5, 0.0, frozenset())


def test_restore_drops_buffered_samples_of_answered_steps(scenario, plans):
    core = AgentCore.from_scenario(scenario, 4, plans[4])
    sim = TeamStepper(scenario, duration=1.0)
    state, sensing = samples_of(sim, 3)  # step 0; the previous process answered steps 0..2
    core.offer_state(state)
    assert core.restore(2, 0.25, scenario_initial_neighbours(scenario, 4)) == []
    assert core.last_step == 2 and core.a_hat == 0.25
    assert core.offer_sensing(sensing._replace(step=3)) == []  # state 0 was dropped, not used


def _without(sensing, agent_id: int):
    """`sensing` as if agent `agent_id` were out of range."""
    keep = [n for n, j in enumerate(sensing.ids) if j != agent_id]
    return sensing._replace(
        ids=tuple(sensing.ids[n] for n in keep),
        positions=sensing.positions[keep],
        radii=sensing.radii[keep],
        d_con=sensing.d_con[keep],
        velocities=sensing.velocities[keep],
    )


def test_fresh_start_takes_n0_from_the_scenario_not_from_the_first_sensing(scenario, plans):
    """A process that first sees step 5 (it missed step 0) with an initial neighbour out of range:
    after `fresh_start` that neighbour is reported missing; without it, N0 would be built from
    that sensing and nothing would be missing (the oracle: the scenario's N0 by its own rule)."""
    aid = 1
    n0 = scenario_initial_neighbours(scenario, aid)
    gone = min(n0)
    sim = TeamStepper(scenario, duration=1.0)
    modes = np.array([1 if a == aid else 0 for a in sim.ids], dtype=np.int8)  # agent 1 active at t0
    for _ in range(5):
        assert sim.advance(np.zeros((len(sim.ids), 3)), modes, 0) == ""
    state, sensing = samples_of(sim, sim.ids.index(aid))
    assert state.step == 5 and gone in sensing.ids
    outputs = {}
    for fresh in (True, False):
        core = AgentCore.from_scenario(scenario, aid, plans[aid], latest_only=True)
        if fresh:
            core.fresh_start(n0)
        core.offer_state(state)
        (outputs[fresh],) = core.offer_sensing(_without(sensing, gone))
        assert core.n0 == (n0 if fresh else n0 - {gone})
    assert gone in outputs[True].missing_initial and not outputs[False].missing_initial


def test_fresh_start_refuses_what_a_fresh_start_cannot_be(scenario, plans):
    core = AgentCore.from_scenario(scenario, 2, plans[2])
    with pytest.raises(ValueError, match=r"agent 2: fresh start: N0 names unknown agents \[9\]"):
        core.fresh_start(frozenset({1, 9}))
    sim = TeamStepper(scenario, duration=1.0)
    state, sensing = samples_of(sim, 1)
    core.offer_state(state)
    assert len(core.offer_sensing(sensing)) == 1
    with pytest.raises(ValueError, match="fresh start after step 0 was answered"):
        core.fresh_start(scenario_initial_neighbours(scenario, 2))
