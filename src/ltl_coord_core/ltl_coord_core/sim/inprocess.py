"""In-process reference run: the whole team in one process, through the distributed run's objects.

One :class:`~ltl_coord_core.sim.stepper.TeamStepper` (the simulator node's state, sensing, integration,
invariant monitor, record and run directory) and one :class:`~ltl_coord_core.agent_core.AgentCore`
per agent (the agent node's validation, event barrier, control law, adaptation and Algorithm 1).
This module is only the message loop a lockstep distributed run performs over DDS: at step k
every agent is offered its `StateSample` and `SensingSample` of step k (the AgentState and
SensedNeighbors messages) and answers with its `StepOutput`; the simulator records the answers and
holds every u_i(k) over [t_k, t_{k+1}) (t_{k+1} - t_k = T, or T / 2^j: the smallest hold the
agents' commands request, `ltl_coord_core.control.sample_time`; the sample carries t_k); each goal event of
step k is then offered to every agent
(the event topic, the emitter's echo included) before step k + 1. So both backends compute every
number with the same functions (step/event timing contract: team brief and `agent_core`).

The loop drives the classes the nodes drive: one `TeamSession` (lockstep: command admission, the
barrier, event relay, the hybrid-conflict policy, the outcome) and one `AgentSession` per agent
(the agent node's session). The run stops early at the first invariant violation (collision,
connectivity break, non-finite state or input, not exactly one active agent, an event conflict an
agent reports); the run directory is still written and `RunResult.ok` is False. `summary.json`
keys: `TeamStepper.summary` plus `team_session.SESSION_KEYS` (backend "inprocess").
"""

from __future__ import annotations

import time as wallclock
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ltl_coord_core.agent_core import SensingSample, StateSample
from ltl_coord_core.agent_session import AgentReply, AgentSession
from ltl_coord_core.clock import Clock, SteadyClock
from ltl_coord_core.control.hybrid import GoalEvent
from ltl_coord_core.exit_codes import ExitCode
from ltl_coord_core.ltl.planner import Plan
from ltl_coord_core.planning import plan_team
from ltl_coord_core.scenario import Scenario
from ltl_coord_core.sim.monitors import Violation
from ltl_coord_core.sim.record_plan import RECORD_MAX_BYTES
from ltl_coord_core.sim.stepper import TeamStepper
from ltl_coord_core.sim.team_session import Outcome, SessionConfig, TeamSession

ProgressFn = Callable[["Progress"], None]


@dataclass(frozen=True)
class Progress:
    """Reported to the progress callback at a modest rate (about once per wall second)."""

    sim_time: float  # [s]
    duration: float  # [s]
    goals_reached: int
    last_event: GoalEvent | None
    wall_time: float  # [s]


@dataclass
class RunResult:
    ok: bool
    summary: dict[str, Any]
    events: list[GoalEvent]
    violations: list[Violation]
    out_dir: Path | None
    trajectory: Mapping[str, np.ndarray] = field(repr=False, default_factory=dict)
    exit_code: ExitCode = ExitCode.OK

    @property
    def message(self) -> str:
        """One line naming the first violation ('' when the run is fine)."""
        if not self.violations:
            return ""
        v = self.violations[0]
        who = ", ".join(str(a) for a in v.agents)
        return f"{v.kind.replace('_', ' ')} at t = {v.time:.4f} s (agents {who}, value {v.value:.6g})"


class InProcessTeam:
    """The whole team in this process: a lockstep `TeamSession` and one `AgentSession` per agent,
    exchanging samples instead of messages. `step` runs one exchange; `relay` is the event topic."""

    def __init__(
        self,
        scenario: Scenario,
        duration: float | None = None,
        plans: Mapping[int, Plan] | None = None,
        clock: Clock | None = None,
    ) -> None:
        clock = clock if clock is not None else SteadyClock()
        self.sim = TeamStepper(scenario, duration=duration)
        self.plans = dict(plans) if plans is not None else plan_team(scenario)
        self.session = TeamSession(self.sim, SessionConfig(backend="inprocess"), clock)
        self.agents = [
            AgentSession.from_scenario(scenario, aid, self.plans[aid], clock) for aid in self.sim.ids
        ]
        self.session.start()

    @property
    def running(self) -> bool:
        return not self.session.finishing

    def step(self) -> list[GoalEvent]:
        """Every agent answers step k (`AgentSession.answer`), the session admits the commands
        (the last one closes the barrier and integrates), then the step's events are relayed to
        every agent; returns those events."""
        sim = self.sim
        session = self.session
        k = sim.k
        x, v = sim.state
        turns = sim.events_emitted
        t_ns = sim.t_ns
        events: list[GoalEvent] = []
        try:
            replies = [
                agent.answer(
                    StateSample(aid, k, xr, vr, turns, t_ns),
                    SensingSample(aid, k, s.ids, s.positions, s.radii, s.d_con, s.velocities),
                )
                for agent, aid, xr, vr, s in zip(self.agents, sim.ids, x, v, sim.sensed_all())
            ]
        except RuntimeError:
            if not sim.stop_reason:
                raise
            session.end()  # stopped (an event conflict): an agent cannot answer the last step
            return events
        for r, reply in enumerate(replies):
            self._report(r, reply)
            session.offer_command(r, reply.commands[0])
            event = reply.outputs[0].event
            if event is not None:
                events.append(event)
        if sim.k == k:
            return []
        for event in events:
            self.relay(event, k)
        return events

    def relay(self, event: GoalEvent, step: int) -> None:
        """`event` (emitted at `step`) on the event topic: the simulator and every agent get it."""
        self.session.offer_event(event, step)
        for r, agent in enumerate(self.agents):
            self._report(r, agent.offer_event(event, step))

    def _report(self, r: int, reply: AgentReply) -> None:
        for conflict in reply.conflicts:
            self.session.offer_conflict(r, conflict)

    def finish(
        self, out_dir: str | Path | None = None, trajectory: Mapping[str, np.ndarray] | None = None
    ) -> Outcome:
        return self.session.finish(self.plans, out_dir, trajectory)


def run_inprocess(
    scenario: Scenario,
    duration: float | None = None,
    out_dir: str | Path | None = None,
    plans: Mapping[int, Any] | None = None,
    progress: ProgressFn | None = None,
    progress_interval: float = 1.0,
    record_bytes: int | None = RECORD_MAX_BYTES,
) -> RunResult:
    """Simulate `scenario` for `duration` [s] (default: the scenario's) and write `out_dir`, its
    trajectory.npz under about `record_bytes` (None: every exchange; `record_plan`)."""
    wall0 = wallclock.perf_counter()
    team = InProcessTeam(scenario, duration, plans)
    sim = team.sim
    if out_dir is not None:
        sim.stream_to(out_dir, max_bytes=record_bytes)  # bounded memory and disk however long the run
    last_report = wall0
    last_event: GoalEvent | None = None
    while team.running:
        events = team.step()
        if events:
            last_event = events[-1]
        if progress is not None and sim.k % 100 == 0:
            now = wallclock.perf_counter()
            if now - last_report >= progress_interval:
                last_report = now
                progress(Progress(sim.time, sim.duration, len(sim.events), last_event, now - wall0))
    return result_of(team, out_dir)


def result_of(team: InProcessTeam, out_dir: str | Path | None = None) -> RunResult:
    """The finished team's summary (written to `out_dir` when given), events and violations."""
    sim = team.sim
    out_path = Path(out_dir) if out_dir is not None else None
    if sim.streaming:  # a streamed record is readable once written
        summary, code = team.finish(out_path)
        trajectory = sim.trajectory()
    else:
        trajectory = sim.trajectory()
        summary, code = team.finish(out_path, trajectory)
    mon = sim.monitor
    violations = mon.collisions + mon.connectivity_breaks + mon.non_finite + sim.hybrid_violations
    violations.sort(key=lambda v: v.time)
    return RunResult(bool(summary["ok"]), summary, sim.event_list(), violations, out_path, trajectory, code)
