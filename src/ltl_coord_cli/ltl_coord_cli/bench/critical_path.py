"""The computation on a lockstep step's critical path, measured with the classes the nodes drive.

A lockstep step cannot be faster than its messaging (the floor of `bench messaging`) plus what
must be computed between the messages: the simulator's admission of the commands, the
integration of eq. (1) over the hold and the invariant monitors (`TeamSession.offer_command`), and
each agent's control step (`AgentSession.answer`: eq. (3)-(4), the hybrid switching and the
sample-time request). `measure` runs the in-process team (`InProcessTeam`, the same sessions)
for a number of steps and times those two parts with `time.perf_counter`; the agents compute in
parallel in a distributed run, so the slowest one is on the critical path when every process has
a core of its own, and all of them share the cores when they do not.

`run_cpu_per_step` is the other side: the CPU time all the processes of a distributed run spent,
per step (`resource.getrusage(RUSAGE_CHILDREN)` around it, start-up included).
"""

from __future__ import annotations

import resource
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

from ltl_coord_core.scenario import Scenario
from ltl_coord_core.sim.inprocess import InProcessTeam

_R = TypeVar("_R")


@dataclass(frozen=True)
class CriticalPath:
    steps: int
    simulator_us: float  # [us] per step: command admission, integration and monitors
    agent_us: tuple[float, ...]  # [us] per step of each agent's control step, in scenario order

    @property
    def slowest_agent_us(self) -> float:
        return max(self.agent_us, default=0.0)

    @property
    def agents_total_us(self) -> float:
        return sum(self.agent_us)

    def as_dict(self) -> dict[str, Any]:
        return {
            "steps": self.steps,
            "simulator_us": self.simulator_us,
            "agent_us": list(self.agent_us),
            "slowest_agent_us": self.slowest_agent_us,
            "agents_total_us": self.agents_total_us,
        }


def _timed(fn: Callable[..., _R], acc: list[float], i: int) -> Callable[..., _R]:
    def wrapper(*args: Any) -> _R:
        t0 = time.perf_counter()
        try:
            return fn(*args)
        finally:
            acc[i] += time.perf_counter() - t0

    return wrapper


def measure(scenario: Scenario, steps: int) -> CriticalPath:
    """Time `steps` lockstep steps of the in-process team of `scenario` (fewer when it ends)."""
    period = scenario.simulation.control_period
    team = InProcessTeam(scenario, duration=steps * period)
    agents = [0.0] * len(team.agents)
    simulator = [0.0]
    for i, agent in enumerate(team.agents):
        agent.answer = _timed(agent.answer, agents, i)  # type: ignore[method-assign]
    session = team.session
    session.offer_command = _timed(session.offer_command, simulator, 0)  # type: ignore[method-assign]
    while team.running and team.sim.k < steps:
        team.step()
    done = max(team.sim.k, 1)
    return CriticalPath(done, simulator[0] / done * 1e6, tuple(a / done * 1e6 for a in agents))


def children_cpu() -> float:
    """CPU time [s] (user + system) of the reaped child processes of this process so far."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime
