"""Driving the distributed run's pure step logic by hand (no DDS), shared by the lockstep tests.

The tests deliver messages to AgentCore objects (the agent nodes' logic) in orders of their own
choosing; these helpers do the parts that are the same for all of them: hand one message to a core,
and close a step on the TeamStepper (the simulator node's logic) once every agent has answered.
"""

from __future__ import annotations

import numpy as np

from ltl_coord_core.agent_core import AgentCore, SensingSample, StateSample, StepOutput
from ltl_coord_core.sim.stepper import TeamStepper


def samples_of(sim: TeamStepper, r: int) -> tuple[StateSample, SensingSample]:
    """Row r's AgentState and SensedNeighbors of the current step, as the simulator publishes them."""
    k = sim.k
    aid = sim.ids[r]
    s = sim.sensed(r)
    state = StateSample(aid, k, sim.state[0][r].copy(), sim.state[1][r].copy(), sim.events_emitted,
                        sim.t_ns)
    sensing = SensingSample(aid, k, s.ids, s.positions.copy(), s.radii.copy(), s.d_con.copy())
    return state, sensing


def deliver(core: AgentCore, kind: str, payload) -> list[StepOutput]:
    """One message to `core`: kind "state", "sensing" or "event" (payload `(step, GoalEvent)`)."""
    if kind == "state":
        return core.offer_state(payload)
    if kind == "sensing":
        return core.offer_sensing(payload)
    return core.offer_event(payload[1], payload[0])


def close_step(sim: TeamStepper, answers: dict[int, StepOutput]) -> bool:
    """Record every agent's answer to the current step and integrate it; True when the run is over."""
    k = sim.k
    missing = set(sim.ids) - set(answers)
    assert not missing, f"step {k}: agents {missing} did not answer"
    for r, aid in enumerate(sim.ids):
        o = answers[aid]
        sim.record_status(r, k, int(o.active), o.a_hat, o.kappa, o.plan_index, o.goal_distance)
    if sim.finished:
        return True
    u = np.array([answers[aid].u for aid in sim.ids])
    modes = np.array([int(answers[aid].active) for aid in sim.ids])
    reason = sim.advance(u, modes, sum(answers[aid].event is not None for aid in sim.ids))
    assert not reason, reason
    return False
