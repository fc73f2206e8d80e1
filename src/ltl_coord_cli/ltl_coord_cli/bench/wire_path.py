"""The nodes' per-step Python, hot: the in-process team answering through the nodes' bytes.

`measure` runs the in-process team (`InProcessTeam`) with every exchange going through what the
nodes do with each message, in one process, caches hot and no DDS: the simulator encodes and
signs each Observation (`cdr_wire.encode_observation`, `MessageAuth.sign`), the agent checks its
tag, decodes its samples (`conversions.observation_samples_of_bytes`), offers them to its
`AgentSession` (`offer_state`, `offer_sensing`) and encodes and signs its command
(`conversions.command_bytes`); the simulator checks and decodes the command
(`cdr_wire.decode_control_input_flat`, `conversions.command_of`) and admits it
(`TeamSession.offer_command`). Thread CPU of each side, per step. Set beside the run's split
(`ltl_coord_ros.cpu_split`), it says how much of the nodes' Python is the work itself and how much
is the same work done in a process that shares its cores with five others. Not included: the
observer topics (every 10th step), statuses, logging.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass
from typing import Any

from ltl_coord_core.agent_session import AgentReply, AgentSession
from ltl_coord_core.auth import tags
from ltl_coord_core.auth.keyfile import TeamKey
from ltl_coord_core.auth.tags import MessageAuth
from ltl_coord_core.scenario import Scenario
from ltl_coord_core.sim.inprocess import InProcessTeam
from ltl_coord_ros import cdr_wire, conversions
from ltl_coord_ros.stamps import split_ns


@dataclass(frozen=True)
class WirePath:
    steps: int
    agent_us: float  # [us] per step, mean agent: tag check, decode, session, encode, sign
    simulator_us: (
        float  # [us] per step: N observations encoded and signed, N commands checked, decoded, admitted
    )

    def as_dict(self) -> dict[str, Any]:
        return {"steps": self.steps, "agent_us": self.agent_us, "simulator_us": self.simulator_us}


def measure(scenario: Scenario, steps: int) -> WirePath:
    """Time `steps` lockstep steps of the in-process team of `scenario` through the bytes."""
    seed = hashlib.sha256(b"ltl-coord bench key").digest()
    auth = MessageAuth(TeamKey(seed, seed[:16]))
    period = scenario.simulation.control_period
    team = InProcessTeam(scenario, duration=steps * period)
    clock = time.thread_time_ns
    spent = {"agent": 0, "simulator": 0}
    radii = {a.id: (float(a.radius), float(a.d_con)) for a in scenario.agents}

    def through_bytes(agent: AgentSession) -> Any:
        def answer(state: Any, sensing: Any) -> AgentReply:
            t0 = clock()
            sec, nanosec = split_ns(state.time_ns)
            radius, d_con = radii[state.agent_id]
            observation = auth.sign(
                tags.OBSERVATION,
                cdr_wire.encode_observation(
                    sec,
                    nanosec,
                    b"world",
                    state.agent_id,
                    state.step,
                    state.x.tolist(),
                    state.v.tolist(),
                    radius,
                    d_con,
                    state.turns_completed,
                    sensing.ids,
                    sensing.positions.ravel().tolist(),
                    sensing.velocities.ravel().tolist(),
                    sensing.radii.tolist(),
                    sensing.d_con.tolist(),
                ),
            )
            t1 = clock()
            if auth.check(tags.OBSERVATION, observation) is not None:
                raise RuntimeError("wire_path: the observation's tag does not check")
            st, se = conversions.observation_samples_of_bytes(observation)
            reply = agent.offer_state(st)
            reply.extend(agent.offer_sensing(se))
            sent = [auth.sign(tags.CONTROL, conversions.command_bytes(c)) for c in reply.commands]
            t2 = clock()
            for n, buf in enumerate(sent):
                if auth.check(tags.CONTROL, buf) is not None:
                    raise RuntimeError("wire_path: the command's tag does not check")
                reply.commands[n] = conversions.command_of(cdr_wire.decode_control_input_flat(buf))
            t3 = clock()
            spent["simulator"] += (t1 - t0) + (t3 - t2)
            spent["agent"] += t2 - t1
            return reply

        return answer

    for agent in team.agents:
        agent.answer = through_bytes(agent)  # type: ignore[method-assign]
    offer = team.session.offer_command

    def admitted(r: int, command: Any) -> bool:
        t0 = clock()
        try:
            return offer(r, command)
        finally:
            spent["simulator"] += clock() - t0

    team.session.offer_command = admitted  # type: ignore[method-assign,assignment]
    while team.running and team.sim.k < steps:
        team.step()
    done = max(team.sim.k, 1)
    return WirePath(done, spent["agent"] / done / len(team.agents) / 1e3, spent["simulator"] / done / 1e3)
