"""One agent's step logic behind the agent node, without ROS: input checks, the lockstep barrier,
the control law, adaptation and Algorithm 1 — the functions of the control core. The agent node
and the in-process reference run (`ltl_coord_sim.inprocess`) both drive these objects.

Step/event timing contract (team brief): u_i(k) is computed only when the agent holds
- the state x_i(t_k), v_i(t_k) and the sensing of step k (they arrive on two topics, in any order);
- every goal event emitted at steps < k, and it has applied those and no event of step >= k.
The simulator's `turns_completed` in the state of step k says how many events were emitted at
steps < k (lockstep), so the agent knows when it holds all of them; events may arrive before or
after the state (both are buffered). An event is applied at most once (idempotent by turn,
`HybridAgent.apply_event`); the agent's own event is queued at once and its echo from the event
topic is recognised as the same event (same step, turn, agent, point, services and plan index;
`position` differs: the agent's own event carries its position x_i(t_k), the GoalReached message
the point's position).

`latest_only` (realtime mode): when several steps are ready, only the newest one is answered;
older ones are skipped (a real robot answers the newest measurement).

Bad input raises :class:`InvalidInput` (the node counts it and warns); it never reaches the
control law.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ltl_coord_agent.control.adaptation import adapt
from ltl_coord_agent.control.control_law import (ControlParams, control_input_and_barriers,
                                                  initial_mask, initial_neighbours)
from ltl_coord_agent.control.hybrid import ApplyResult, GoalEvent, HybridAgent

FloatArray = NDArray[np.float64]


class InvalidInput(ValueError):
    """An incoming sample that must not be used; `kind` is the counter it goes to."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


class StateSample(NamedTuple):
    """The agent's own state at step k (AgentState). Immutable values (NamedTuple: one per agent
    per step, cheaper to build than a frozen dataclass)."""

    agent_id: int
    step: int
    x: FloatArray  # (3,) [m]
    v: FloatArray  # (3,) [m/s]
    turns_completed: int


class SensingSample(NamedTuple):
    """What the agent senses at step k (SensedNeighbors): parallel arrays, one row per neighbour."""

    agent_id: int
    step: int
    ids: tuple[int, ...]
    positions: FloatArray  # (k, 3) [m]
    radii: FloatArray  # (k,) [m]
    d_con: FloatArray  # (k,) [m]


class StepOutput(NamedTuple):
    """Everything the node publishes for one answered step (ControlInput, AgentStatus, event)."""

    step: int
    time: float  # t_k [s]
    u: FloatArray  # (3,) [N]
    active: bool
    event: GoalEvent | None
    a_hat: float  # a_hat_i(t_k), the value u(k) used
    kappa: int
    plan_index: int
    turns_applied: int
    goal_point: str
    goal_position: tuple[float, float, float]  # [m]
    goal_distance: float  # [m]
    min_beta_col: float
    min_beta_con: float
    missing_initial: frozenset[int]  # initial neighbours not sensed at this step


@dataclass
class AgentCore:
    """Per-agent state between messages; see the module doc."""

    agent_id: int
    params: ControlParams
    hybrid: HybridAgent
    known_ids: frozenset[int]
    control_period: float  # T [s]
    a_hat: float
    mu_a: float
    latest_only: bool = False
    n0: frozenset[int] | None = None
    last_step: int = -1
    conflicts: list[str] = field(default_factory=list)
    _states: dict[int, StateSample] = field(default_factory=dict, repr=False)
    _sensing: dict[int, SensingSample] = field(default_factory=dict, repr=False)
    _events: dict[int, tuple[int, GoalEvent]] = field(default_factory=dict, repr=False)
    _fed: set[int] = field(default_factory=set, repr=False)
    # sensed ids -> N0(i) mask over them (N0 is fixed once found)
    _masks: dict[tuple[int, ...], NDArray[np.bool_]] = field(default_factory=dict, repr=False)
    # plan index -> c as (3,) array [m], list and tuple
    _goals: dict[int, tuple[FloatArray, list[float], tuple[float, float, float]]] = field(
        default_factory=dict, repr=False)

    @classmethod
    def from_scenario(cls, scenario, agent_id: int, plan, latest_only: bool = False) -> AgentCore:
        spec = next((a for a in scenario.agents if a.id == agent_id), None)
        if spec is None:
            known = ", ".join(str(a.id) for a in scenario.agents)
            raise ValueError(f"agent id {agent_id} is not in the scenario (ids: {known})")
        n = len(scenario.agents)
        priorities = {a.id: a.priority for a in scenario.agents}
        hybrid = HybridAgent.from_plan(spec.id, spec.priority, n, spec.radius, plan, priorities)
        return cls(agent_id=spec.id, params=ControlParams.from_spec(spec, scenario.gains),
                   hybrid=hybrid, known_ids=frozenset(a.id for a in scenario.agents),
                   control_period=scenario.simulation.control_period,
                   a_hat=float(scenario.simulation.a_hat0), mu_a=float(scenario.gains.mu_a),
                   latest_only=latest_only)

    # -- inputs ------------------------------------------------------------------------------

    def offer_state(self, sample: StateSample) -> list[StepOutput]:
        if sample.agent_id != self.agent_id:
            raise InvalidInput("wrong_id", f"state for agent {sample.agent_id}, I am {self.agent_id}")
        self._check_step(sample.step, "state")
        if sample.x.shape != (3,) or sample.v.shape != (3,):
            raise InvalidInput("wrong_size", "state position/velocity must have 3 components")
        if not _all_finite(sample.x.tolist() + sample.v.tolist()):
            raise InvalidInput("non_finite", f"non-finite state at step {sample.step}")
        if sample.turns_completed < 0:
            raise InvalidInput("invalid", f"negative turns_completed {sample.turns_completed}")
        self._states[sample.step] = sample
        return self._advance()

    def offer_sensing(self, sample: SensingSample) -> list[StepOutput]:
        if sample.agent_id != self.agent_id:
            raise InvalidInput("wrong_id", f"sensing of agent {sample.agent_id}, I am {self.agent_id}")
        self._check_step(sample.step, "sensing")
        k = len(sample.ids)
        if sample.positions.shape != (k, 3) or sample.radii.shape != (k,) or sample.d_con.shape != (k,):
            raise InvalidInput("wrong_size", f"sensing arrays of step {sample.step} differ in length "
                                             f"({k} ids, positions {sample.positions.shape}, radii "
                                             f"{sample.radii.shape}, sensing radii {sample.d_con.shape})")
        radii = sample.radii.tolist()
        d_con = sample.d_con.tolist()
        if not _all_finite(sample.positions.ravel().tolist() + radii + d_con):
            raise InvalidInput("non_finite", f"non-finite sensing at step {sample.step}")
        ids = set(sample.ids)
        if len(ids) != k or self.agent_id in ids or not ids <= self.known_ids:
            raise InvalidInput("invalid", f"sensing of step {sample.step} lists ids {list(sample.ids)} "
                                          f"(duplicates, myself or unknown agents)")
        if k and not (min(radii) > 0 and min(d_con) > 0):
            raise InvalidInput("invalid", f"sensing of step {sample.step} has non-positive radii")
        self._sensing[sample.step] = sample
        return self._advance()

    def offer_event(self, event: GoalEvent, step: int) -> list[StepOutput]:
        """A goal event from the event topic (emitted at control step `step`)."""
        if event.agent not in self.known_ids:
            raise InvalidInput("invalid", f"event of turn {event.turn} from unknown agent {event.agent}")
        if event.turn < 0 or step < 0 or event.plan_index < 0:
            raise InvalidInput("invalid", f"event with negative turn/step/plan index ({event.turn}, "
                                          f"{step}, {event.plan_index})")
        if not (all(math.isfinite(c) for c in event.position) and math.isfinite(event.time)):
            raise InvalidInput("non_finite", f"non-finite event of turn {event.turn}")
        seen = self._events.get(event.turn)
        if seen is not None:
            if _identity(*seen) != _identity(step, event):
                self.conflicts.append(f"turn {event.turn}: {event} differs from {seen[1]} (step {seen[0]})")
            return []
        self._events[event.turn] = (step, event)
        return self._advance()

    def _check_step(self, step: int, what: str) -> None:
        if step < 0:
            raise InvalidInput("invalid", f"{what} with negative step {step}")
        if step <= self.last_step:
            raise InvalidInput("stale", f"{what} of step {step} arrived after step {self.last_step} was answered")
        # Lockstep: the simulator sends step k + 1 only after every answer to step k, so once
        # step k is answered nothing beyond k + 1 can be genuine.
        if not self.latest_only and self.last_step >= 0 and step > self.last_step + 1:
            raise InvalidInput("future", f"{what} of step {step} arrived, step {self.last_step + 1} is next")

    # -- stepping ----------------------------------------------------------------------------

    def _feed_events_before(self, step: int) -> None:
        """Hand every buffered event emitted at a step < `step` to Algorithm 1 (once each)."""
        if len(self._fed) == len(self._events):
            return
        for turn in sorted(self._events):
            if turn in self._fed:
                continue
            ev_step, event = self._events[turn]
            if ev_step >= step:
                continue
            self._fed.add(turn)
            result = self.hybrid.apply_event(event)
            if result is ApplyResult.CONFLICT:
                self.conflicts.append(self.hybrid.conflicts[-1].reason)

    def _advance(self) -> list[StepOutput]:
        outputs: list[StepOutput] = []
        while True:
            if not (self._states and self._sensing):
                return outputs
            ready = sorted(self._states.keys() & self._sensing.keys())
            if not ready:
                return outputs
            if self.latest_only:
                chosen = None
                for k in reversed(ready):
                    self._feed_events_before(k)
                    if self.hybrid.turn >= self._states[k].turns_completed:
                        chosen = k
                        break
                if chosen is None:
                    return outputs
            else:
                chosen = ready[0]
                self._feed_events_before(chosen)
                if self.hybrid.turn < self._states[chosen].turns_completed:
                    return outputs
            outputs.append(self._compute(self._states[chosen], self._sensing[chosen]))
            for table in (self._states, self._sensing):
                if len(table) == 1:  # the usual case: only the step just answered
                    table.clear()
                else:
                    for k in [k for k in table if k <= chosen]:
                        del table[k]

    def _compute(self, state: StateSample, sensing: SensingSample) -> StepOutput:
        k = state.step
        t = k * self.control_period  # t_k [s], as in the in-process run
        x = state.x
        v = state.v
        ids = sensing.ids
        if self.n0 is None:
            # N0(i): what the agent senses in its first sensing message
            self.n0 = initial_neighbours(x, self.params.d_con, ids, sensing.positions, sensing.d_con)
        h = self.hybrid
        active = h.active
        step = h.goal
        known = self._goals.get(h.s)
        if known is None:
            c = np.asarray(step.position, dtype=float)
            known = self._goals[h.s] = (c, c.tolist(), tuple(c.tolist()))
        goal, goal_list, goal_tuple = known
        mask = self._masks.get(ids)
        if mask is None:
            mask = self._masks[ids] = initial_mask(self.n0, ids)
        a_hat = self.a_hat
        # eq. (3): u_i(c_{i s_i}, md_i) from own state and the agents sensed at t_k
        u, col, con = control_input_and_barriers(self.params, x, v, a_hat, goal, active,
                                                 sensing.positions, sensing.radii, sensing.d_con, mask)
        event = h.make_event(t, x) if active and h.goal_reached(x) else None
        if event is not None:
            self._events[event.turn] = (k, event)
        elapsed = self.control_period if self.last_step < 0 else (k - self.last_step) * self.control_period
        # eq. (4), once per control period from the state sampled at t_k
        xl = x.tolist()
        self.a_hat = adapt(a_hat, self.mu_a, self.params.fbar_scale, xl, v.tolist(), elapsed)
        self.last_step = k
        # positional, in field order (step, time, u, active, event, a_hat, kappa, plan_index,
        # turns_applied, goal_point, goal_position, goal_distance, min_beta_col, min_beta_con,
        # missing_initial)
        return StepOutput(k, t, u, active, event, a_hat, h.kappa, h.s, h.turn, step.point, goal_tuple,
                          math.dist(xl, goal_list), col, con, self.n0.difference(ids))


def _all_finite(values: list[float]) -> bool:
    """No NaN/inf among `values` (plain floats: cheaper than numpy for a handful)."""
    return all(map(math.isfinite, values))


def _identity(step: int, event: GoalEvent) -> tuple:
    """What two copies of one event must share (not `position`, see the module doc)."""
    return (step, event.turn, event.agent, event.point, event.services, event.plan_index)
