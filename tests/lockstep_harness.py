"""Driving the distributed run's pure step logic by hand (no DDS), shared by the lockstep tests.

The tests deliver messages to AgentCore objects (the agent nodes' logic) in orders of their own
choosing; these helpers do the parts that are the same for all of them: hand one message to a core,
and close a step once every agent has answered — through the simulator's `TeamSession` (the
lockstep barrier of both backends) on the test's TeamStepper.
"""

from __future__ import annotations

import weakref

from ltl_coord_core.agent_core import AgentCore, SensingSample, StateSample, StepOutput
from ltl_coord_core.agent_session import command_of
from ltl_coord_core.clock import ManualClock
from ltl_coord_core.sim.stepper import TeamStepper
from ltl_coord_core.sim.team_session import SessionConfig, TeamSession

_SESSIONS: weakref.WeakKeyDictionary[TeamStepper, TeamSession] = weakref.WeakKeyDictionary()


def session_of(sim: TeamStepper) -> TeamSession:
    """The lockstep TeamSession driving `sim` (started at the first call)."""
    session = _SESSIONS.get(sim)
    if session is None:
        session = _SESSIONS[sim] = TeamSession(sim, SessionConfig(backend="inprocess"), ManualClock())
        session.start()
    return session


def samples_of(sim: TeamStepper, r: int) -> tuple[StateSample, SensingSample]:
    """Row r's state and sensing samples of the current step, as the simulator's Observation carries them."""
    k = sim.k
    aid = sim.ids[r]
    s = sim.sensed(r)
    state = StateSample(aid, k, sim.state[0][r].copy(), sim.state[1][r].copy(), sim.events_emitted, sim.t_ns)
    sensing = SensingSample(
        aid, k, s.ids, s.positions.copy(), s.radii.copy(), s.d_con.copy(), s.velocities.copy()
    )
    return state, sensing


def deliver(core: AgentCore, kind: str, payload) -> list[StepOutput]:
    """One message to `core`: kind "state", "sensing" or "event" (payload `(step, GoalEvent)`)."""
    if kind == "state":
        return core.offer_state(payload)
    if kind == "sensing":
        return core.offer_sensing(payload)
    return core.offer_event(payload[1], payload[0])


def close_step(sim: TeamStepper, answers: dict[int, StepOutput]) -> bool:
    """Every agent's answer to the current step, as commands to the session (which records them
    and, at the last, integrates); True when the run is over."""
    k = sim.k
    missing = set(sim.ids) - set(answers)
    assert not missing, f"step {k}: agents {missing} did not answer"
    session = session_of(sim)
    for r, aid in enumerate(sim.ids):
        o = answers[aid]
        session.offer_command(r, command_of(aid, o, o.a_hat))
    assert not sim.stop_reason, sim.stop_reason
    return session.finishing
