"""In-process reference run: the whole team in one process, through the distributed run's objects.

One :class:`~ltl_coord_core.sim.stepper.TeamStepper` (the simulator node's state, sensing, integration,
invariant monitor, record and run directory) and one :class:`~ltl_coord_core.agent_core.AgentCore`
per agent (the agent node's validation, event barrier, control law, adaptation and Algorithm 1).
This module is only the message loop a lockstep distributed run performs over DDS: at step k
every agent is offered its `StateSample` and `SensingSample` of step k (the AgentState and
SensedNeighbors messages) and answers with its `StepOutput`; the simulator records the answers and
holds every u_i(k) over [t_k, t_{k+1}) (t_{k+1} - t_k = T, or T / 2^j by the adaptive
sample-and-hold rule of `ltl_coord_core.sim.sample_hold`; the sample carries t_k); each goal event of step k is then offered to every agent
(the event topic, the emitter's echo included) before step k + 1. So both backends compute every
number with the same functions (step/event timing contract: team brief and `agent_core`).

The run stops early at the first invariant violation (collision, connectivity break, non-finite
state or input, not exactly one active agent, hybrid conflict); the run directory is still
written and `RunResult.ok` is False. `summary.json` keys: `TeamStepper.summary` (backend
"inprocess").
"""

from __future__ import annotations

import time as wallclock
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ltl_coord_core.agent_core import AgentCore, SensingSample, StateSample, StepOutput
from ltl_coord_core.control.hybrid import GoalEvent
from ltl_coord_core.ltl.budget import Budget
from ltl_coord_core.scenario import Scenario
from ltl_coord_core.sim.monitors import Violation
from ltl_coord_core.sim.stepper import TeamStepper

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

    @property
    def message(self) -> str:
        """One line naming the first violation ('' when the run is fine)."""
        if not self.violations:
            return ""
        v = self.violations[0]
        who = ", ".join(str(a) for a in v.agents)
        return f"{v.kind.replace('_', ' ')} at t = {v.time:.4f} s (agents {who}, value {v.value:.6g})"


def plan_team(scenario: Scenario, budget: Budget | None = None) -> dict[int, Any]:
    """Each agent's plan from its own formula, labels and start (the planner of the LTL layer),
    each translation within `budget` (default `Budget()`)."""
    from ltl_coord_core.ltl.planner import plan_for_formula

    points = {name: (float(p[0]), float(p[1]), float(p[2])) for name, p in scenario.points.items()}
    plans = {}
    for a in scenario.agents:
        start = (float(a.initial_position[0]), float(a.initial_position[1]),
                 float(a.initial_position[2]))
        plans[a.id] = plan_for_formula(a.formula, points, a.labels, start, beta=scenario.gains.beta,
                                       services=a.services, agent_id=a.id, budget=budget)
    return plans


def _answer_all(cores: list[AgentCore], sim: TeamStepper) -> list[StepOutput]:
    """Every agent's answer to step k, from the AgentState and SensedNeighbors of step k (as
    samples built from the simulator's arrays: `AgentCore.answer`, no message checks)."""
    k = sim.k
    x, v = sim.state
    turns = sim.events_emitted
    t_ns = sim.t_ns
    return [core.answer(StateSample(aid, k, xr, vr, turns, t_ns),
                        SensingSample(aid, k, s.ids, s.positions, s.radii, s.d_con))
            for core, aid, xr, vr, s in zip(cores, sim.ids, x, v, sim.sensed_all())]


def run_inprocess(
    scenario: Scenario,
    duration: float | None = None,
    out_dir: str | Path | None = None,
    plans: Mapping[int, Any] | None = None,
    progress: ProgressFn | None = None,
    progress_interval: float = 1.0,
) -> RunResult:
    """Simulate `scenario` for `duration` [s] (default: the scenario's) and write `out_dir`."""
    wall0 = wallclock.perf_counter()
    sim = TeamStepper(scenario, duration=duration)
    if out_dir is not None:
        sim.stream_to(out_dir)  # bounded memory however long the run
    if plans is None:
        plans = plan_team(scenario)
    cores = [AgentCore.from_scenario(scenario, aid, plans[aid]) for aid in sim.ids]
    last_report = wall0
    last_event: GoalEvent | None = None
    while True:
        k = sim.k
        answers = _answer_all(cores, sim)
        sim.record_statuses(k, answers)
        if sim.finished:
            break
        step_events = [o.event for o in answers if o.event is not None]
        sim.advance(np.array([o.u for o in answers]), np.array([int(o.active) for o in answers]),
                    len(step_events))
        if sim.k == k:  # stopped before integrating (no single active agent, non-finite input)
            break
        for event in step_events:
            sim.record_event(event, k)
            last_event = event
            for r, core in enumerate(cores):
                before = len(core.conflicts)
                core.offer_event(event, k)
                if len(core.conflicts) > before:
                    sim.hybrid_violations.append(Violation("hybrid_conflict", event.time,
                                                           (sim.ids[r], event.agent), float(event.turn)))
                    sim.stop(f"agent {sim.ids[r]} could not apply the event of turn {event.turn}: "
                             f"{core.conflicts[-1]}")
        if progress is not None and sim.k % 100 == 0:
            now = wallclock.perf_counter()
            if now - last_report >= progress_interval:
                last_report = now
                progress(Progress(sim.time, sim.duration, len(sim.events), last_event, now - wall0))

    wall_time = wallclock.perf_counter() - wall0
    out_path = Path(out_dir) if out_dir is not None else None
    if out_path is not None:
        summary = sim.write(out_path, wall_time, plans, {}, backend="inprocess")
    else:
        summary = sim.summary(wall_time, plans, {}, backend="inprocess")
    trajectory = sim.trajectory()
    mon = sim.monitor
    violations = mon.collisions + mon.connectivity_breaks + mon.non_finite + sim.hybrid_violations
    violations.sort(key=lambda v: v.time)
    return RunResult(bool(summary["ok"]), summary, sim.event_list(), violations, out_path, trajectory)
