"""One agent's step logic behind the agent node, without ROS: input checks, the lockstep barrier,
the control law, adaptation and Algorithm 1 — the functions of the control core. The agent node
and the in-process reference run (`ltl_coord_core.sim.inprocess`) both drive these objects.

Step/event timing contract (team brief): u_i(k) is computed only when the agent holds
- the state x_i(t_k), v_i(t_k) and the sensing of step k (they arrive on two topics, in any order);
- every goal event emitted at steps < k, and it has applied those and no event of step >= k.
t_k is the sample's own time (`StateSample.time_ns`, the AgentState stamp; ns / 1e9 in both
backends): it is k T only while no hold was shortened. Each answer requests the hold of u_i(k)
(`StepOutput.hold_ns`) by the agent's own sample-time rule (`ltl_coord_core.control.sample_time`:
from its state, u_i(k), its model and what it senses); the simulator holds the team's inputs for
the smallest request of the step. Events carry t_k; eq. (4) integrates over t_k - t_last.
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
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ltl_coord_core.commands import EventConflict
from ltl_coord_core.control.adaptation import AdaptationLaw, ProjectionBounds
from ltl_coord_core.control.control_law import (
    ControlParams,
    PairCache,
    control_input_and_barriers,
    initial_mask,
    initial_neighbours,
)
from ltl_coord_core.control.failsafe import ZERO_LAW, FailsafeDesign, FailsafeLaw
from ltl_coord_core.control.hybrid import ApplyResult, GoalEvent, HybridAgent
from ltl_coord_core.control.sample_time import SampleTimeRule
from ltl_coord_core.sim.overload import HELD_AGE_MAX

if TYPE_CHECKING:
    from ltl_coord_core.ltl.planner import Plan
    from ltl_coord_core.scenario import Scenario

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
    # sample time t_k [ns] (AgentState.header.stamp); None: k T. The simulator's adaptive hold
    # makes t_k = k T only while no hold was shortened.
    time_ns: int | None = None


class SensingSample(NamedTuple):
    """What the agent senses at step k (SensedNeighbors): parallel arrays, one row per neighbour."""

    agent_id: int
    step: int
    ids: tuple[int, ...]
    positions: FloatArray  # (k, 3) [m]
    radii: FloatArray  # (k,) [m]
    d_con: FloatArray  # (k,) [m]
    velocities: FloatArray  # (k, 3) [m/s]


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
    hold_ns: int  # requested hold T_k^i from t_k [ns] (`sample_time.SampleTimeRule`)
    hold_saturated: bool = False  # even the shortest hold T / 2^J breaks the agent's rule
    failsafe: FailsafeLaw = ZERO_LAW  # the onboard law carried with u (`control.failsafe`)


@dataclass
class AgentCore:
    """Per-agent state between messages; see the module doc."""

    agent_id: int
    params: ControlParams
    hybrid: HybridAgent
    known_ids: frozenset[int]
    control_period: float  # T [s]
    a_hat: float
    adaptation: AdaptationLaw  # eq. (4) or the projection law (`control.adaptation`)
    hold_rule: SampleTimeRule  # the requested hold of each answer
    failsafe: FailsafeDesign | None = None  # the failsafe law of each answer (None: ZERO_LAW)
    latest_only: bool = False
    n0: frozenset[int] | None = None
    last_step: int = -1
    last_time_ns: int = 0  # t of the last answered step [ns]
    conflicts: list[EventConflict] = field(default_factory=list)  # events it could not apply
    _states: dict[int, StateSample] = field(default_factory=dict, repr=False)
    _sensing: dict[int, SensingSample] = field(default_factory=dict, repr=False)
    _events: dict[int, tuple[int, GoalEvent]] = field(default_factory=dict, repr=False)
    _fed: set[int] = field(default_factory=set, repr=False)
    # sensed ids -> (N0(i) mask over them, initial neighbours not among them); N0 is fixed once found
    _masks: dict[tuple[int, ...], tuple[NDArray[np.bool_], frozenset[int]]] = field(
        default_factory=dict, repr=False
    )
    _pairs: PairCache = field(default_factory=PairCache, repr=False)
    # plan index -> c as (3,) array [m], list and tuple, and its point name
    _goals: dict[int, tuple[FloatArray, list[float], tuple[float, float, float], str]] = field(
        default_factory=dict, repr=False
    )

    @classmethod
    def from_scenario(
        cls,
        scenario: Scenario,
        agent_id: int,
        plan: Plan,
        latest_only: bool = False,
        held_age_max: float = HELD_AGE_MAX,
    ) -> AgentCore:
        spec = next((a for a in scenario.agents if a.id == agent_id), None)
        if spec is None:
            known = ", ".join(str(a.id) for a in scenario.agents)
            raise ValueError(f"agent id {agent_id} is not in the scenario (ids: {known})")
        n = len(scenario.agents)
        priorities = {a.id: a.priority for a in scenario.agents}
        hybrid = HybridAgent.from_plan(spec.id, spec.priority, n, spec.radius, plan, priorities)
        return cls(
            agent_id=spec.id,
            params=ControlParams.from_spec(spec, scenario.gains),
            hybrid=hybrid,
            known_ids=frozenset(a.id for a in scenario.agents),
            control_period=scenario.simulation.control_period,
            a_hat=float(scenario.simulation.a_hat0),
            adaptation=adaptation_law(scenario, spec.id),
            hold_rule=SampleTimeRule(
                scenario.simulation.control_period,
                spec.radius,
                spec.d_con,
                spec.inertia,
                spec.gravity,
                spec.alpha,
            ),
            failsafe=FailsafeDesign(
                spec.inertia,
                spec.gravity,
                spec.alpha,
                held_age_max,
                scenario.simulation.control_period,
                scenario.simulation.integration_step,
            ),
            latest_only=latest_only,
        )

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
        if sample.time_ns is not None and (
            sample.time_ns < 0 or (self.last_step >= 0 and sample.time_ns <= self.last_time_ns)
        ):
            raise InvalidInput(
                "invalid",
                f"state of step {sample.step} stamped {sample.time_ns} ns, "
                f"not after step {self.last_step} ({self.last_time_ns} ns)",
            )
        grid = self.hold_rule.grid
        if sample.time_ns is not None and sample.time_ns % grid.hold_ns(grid.halvings) != 0:
            raise InvalidInput(
                "invalid",
                f"state of step {sample.step} stamped {sample.time_ns} ns, not a multiple of the "
                f"shortest hold {grid.hold_ns(grid.halvings)} ns",
            )
        self._states[sample.step] = sample
        return self._advance()

    def offer_sensing(self, sample: SensingSample) -> list[StepOutput]:
        if sample.agent_id != self.agent_id:
            raise InvalidInput("wrong_id", f"sensing of agent {sample.agent_id}, I am {self.agent_id}")
        self._check_step(sample.step, "sensing")
        k = len(sample.ids)
        if sample.positions.shape != (k, 3) or sample.radii.shape != (k,) or sample.d_con.shape != (k,):
            raise InvalidInput(
                "wrong_size",
                f"sensing arrays of step {sample.step} differ in length "
                f"({k} ids, positions {sample.positions.shape}, radii "
                f"{sample.radii.shape}, sensing radii {sample.d_con.shape})",
            )
        if sample.velocities.shape != (k, 3):
            raise InvalidInput(
                "wrong_size",
                f"sensed velocities of step {sample.step} have shape {sample.velocities.shape}, "
                f"{k} ids need ({k}, 3)",
            )
        radii = sample.radii.tolist()
        d_con = sample.d_con.tolist()
        if not _all_finite(
            sample.positions.ravel().tolist() + sample.velocities.ravel().tolist() + radii + d_con
        ):
            raise InvalidInput("non_finite", f"non-finite sensing at step {sample.step}")
        ids = set(sample.ids)
        if len(ids) != k or self.agent_id in ids or not ids <= self.known_ids:
            raise InvalidInput(
                "invalid",
                f"sensing of step {sample.step} lists ids {list(sample.ids)} "
                f"(duplicates, myself or unknown agents)",
            )
        if k and not (min(radii) > 0 and min(d_con) > 0):
            raise InvalidInput("invalid", f"sensing of step {sample.step} has non-positive radii")
        self._sensing[sample.step] = sample
        return self._advance()

    def offer_event(self, event: GoalEvent, step: int) -> list[StepOutput]:
        """A goal event from the event topic (emitted at control step `step`)."""
        if event.agent not in self.known_ids:
            raise InvalidInput("invalid", f"event of turn {event.turn} from unknown agent {event.agent}")
        if event.turn < 0 or step < 0 or event.plan_index < 0:
            raise InvalidInput(
                "invalid",
                f"event with negative turn/step/plan index ({event.turn}, {step}, {event.plan_index})",
            )
        if not (all(math.isfinite(c) for c in event.position) and math.isfinite(event.time)):
            raise InvalidInput("non_finite", f"non-finite event of turn {event.turn}")
        seen = self._events.get(event.turn)
        if seen is not None:
            if _identity(*seen) != _identity(step, event):
                self.conflicts.append(
                    EventConflict(
                        event.turn,
                        event.agent,
                        event.time,
                        f"turn {event.turn}: {event} differs from {seen[1]} (step {seen[0]})",
                    )
                )
            return []
        self._events[event.turn] = (step, event)
        return self._advance()

    def _check_step(self, step: int, what: str) -> None:
        if step < 0:
            raise InvalidInput("invalid", f"{what} with negative step {step}")
        if step <= self.last_step:
            raise InvalidInput(
                "stale", f"{what} of step {step} arrived after step {self.last_step} was answered"
            )
        # Lockstep: the simulator sends step k + 1 only after every answer to step k, so once
        # step k is answered nothing beyond k + 1 can be genuine.
        if not self.latest_only and self.last_step >= 0 and step > self.last_step + 1:
            raise InvalidInput("future", f"{what} of step {step} arrived, step {self.last_step + 1} is next")

    def answer(self, state: StateSample, sensing: SensingSample) -> StepOutput:
        """Answer step k from input produced in this process (the in-process run's lockstep loop).

        The same result as :meth:`offer_state` + :meth:`offer_sensing` of step k when both pass
        their checks and every event of steps < k has been offered: the checks and the buffers of
        the message path are skipped (the input is the simulator's own arrays, not a message), the
        events are applied and u_i(k) is computed by the same :meth:`_compute`. Raises
        `RuntimeError` if the lockstep contract is broken (a step out of order, events missing).
        """
        k = state.step
        if k != self.last_step + 1 or sensing.step != k:
            raise RuntimeError(
                f"agent {self.agent_id}: step {k} (sensing {sensing.step}) offered "
                f"after step {self.last_step}"
            )
        if len(self._fed) != len(self._events):
            self._feed_events_before(k)
        if self.hybrid.turn < state.turns_completed:
            raise RuntimeError(
                f"agent {self.agent_id}: step {k} needs {state.turns_completed} "
                f"events, {self.hybrid.turn} applied"
            )
        return self._compute(state, sensing)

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
                c = self.hybrid.conflicts[-1]
                self.conflicts.append(
                    EventConflict(c.rejected.turn, c.rejected.agent, c.rejected.time, c.reason)
                )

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
        period = self.control_period
        t_ns = state.time_ns
        if t_ns is None:
            t_ns = k * round(period * 1e9)
        t = t_ns / 1e9  # t_k [s], as in the simulator (ns / 1e9 in both backends)
        x = state.x
        v = state.v
        ids = sensing.ids
        if self.n0 is None:
            # N0(i): what the agent senses in its first sensing message
            self.n0 = initial_neighbours(x, self.params.d_con, ids, sensing.positions, sensing.d_con)
        h = self.hybrid
        s = h.s
        active = h.kappa == h.priority  # md_i (HybridAgent.active)
        known = self._goals.get(s)
        if known is None:
            step = h.goal
            c = np.asarray(step.position, dtype=float)
            known = self._goals[s] = (c, c.tolist(), tuple(c.tolist()), step.point)
        goal, goal_list, goal_tuple, goal_point = known
        nb = self._masks.get(ids)
        if nb is None:
            nb = self._masks[ids] = (initial_mask(self.n0, ids), self.n0.difference(ids))
        a_hat = self.a_hat
        # eq. (3): u_i(c_{i s_i}, md_i) from own state and the agents sensed at t_k
        u, col, con = control_input_and_barriers(
            self.params,
            x,
            v,
            a_hat,
            goal,
            active,
            sensing.positions,
            sensing.radii,
            sensing.d_con,
            nb[0],
            self._pairs,
        )
        # the hold of u_i(k) this agent requests (sample_time: own state, u, model, sensing at t_k)
        hold = self.hold_rule.request(
            t_ns, x, v, u, sensing.positions, sensing.velocities, sensing.radii, sensing.d_con, nb[0]
        )
        # the onboard failsafe law sent with u_i(k) (failsafe: gains from own model and margin)
        # (the margin and A_i the hold rule just computed: the same numbers, not computed twice)
        law = ZERO_LAW
        if self.failsafe is not None:
            rule = self.hold_rule
            accel = rule.last_accel
            if accel is None:
                accel = rule.accel_bound(x.tolist(), v.tolist(), u.tolist())
            law = self.failsafe.law(x, v, accel, rule.last_margin)
        xl = x.tolist()
        event = h.make_event(t, xl) if active and h.goal_reached(xl) else None
        if event is not None:
            self._events[event.turn] = (k, event)
        # the interval since the last answered sample [s] (T before the first)
        elapsed = period if self.last_step < 0 else (t_ns - self.last_time_ns) / 1e9
        # eq. (4) (or its projection), once per answered sample from the state sampled at t_k
        self.a_hat = self.adaptation.step(a_hat, xl, v.tolist(), elapsed)
        self.last_time_ns = t_ns
        self.last_step = k
        # positional, in field order (step, time, u, active, event, a_hat, kappa, plan_index,
        # turns_applied, goal_point, goal_position, goal_distance, min_beta_col, min_beta_con,
        # missing_initial, hold_ns, hold_saturated)
        return StepOutput(
            k,
            t,
            u,
            active,
            event,
            a_hat,
            h.kappa,
            s,
            h.turn,
            goal_point,
            goal_tuple,
            math.dist(xl, goal_list),
            col,
            con,
            nb[1],
            hold.hold_ns,
            hold.saturated,
            law,
        )

    # -- restart -----------------------------------------------------------------------------

    def restore(
        self, last_step: int, a_hat: float, n0: frozenset[int], last_time_ns: int | None = None
    ) -> list[StepOutput]:
        """Resume a restarted agent where its previous process stopped (issue 8, fault 1).

        `last_step` is the last step the simulator accepted a command of this agent for,
        `a_hat` the a_hat_i(t_{last_step + 1}) that command carried (eq. (4) applied after the
        step), `n0` the agent's N0(i) and `last_time_ns` the sample time of `last_step` [ns] (that
        command's stamp; None: last_step T, as for a state without stamp). kappa_i and s_i are
        not arguments: they are rebuilt by applying the event history (`offer_event`), as in the
        fault-free run. Must come before any step is answered; buffered samples of steps <=
        `last_step` are dropped. Returns the steps that became ready (buffered ones after it).
        """
        if self.last_step >= 0:
            raise ValueError(f"agent {self.agent_id}: restore after step {self.last_step} was answered")
        if last_step < 0:
            raise ValueError(f"agent {self.agent_id}: restore to negative step {last_step}")
        if not math.isfinite(a_hat):
            raise ValueError(f"agent {self.agent_id}: restore with non-finite a_hat {a_hat}")
        bounds = self.adaptation.bounds
        if bounds is not None and not bounds.low <= a_hat <= bounds.bar:
            raise ValueError(
                f"agent {self.agent_id}: restore with a_hat {a_hat} outside [{bounds.low}, {bounds.bar}]"
            )
        self._set_n0(n0, "restore")
        self.last_step = int(last_step)
        self.last_time_ns = (
            int(last_time_ns)
            if last_time_ns is not None
            else self.last_step * round(self.control_period * 1e9)
        )
        self.a_hat = float(a_hat)
        for table in (self._states, self._sensing):
            for k in [k for k in table if k <= last_step]:
                del table[k]
        return self._advance()

    def fresh_start(self, n0: frozenset[int]) -> None:
        """A process whose first step comes after time started while the simulator accepted no
        command of this agent (it may not see the state of step 0): N0(i) is the scenario's,
        `n0`, not what the first sensing it sees would give. Must come before any answer."""
        if self.last_step >= 0:
            raise ValueError(f"agent {self.agent_id}: fresh start after step {self.last_step} was answered")
        self._set_n0(n0, "fresh start")

    def _set_n0(self, n0: frozenset[int], what: str) -> None:
        unknown = set(n0) - (self.known_ids - {self.agent_id})
        if unknown:
            raise ValueError(f"agent {self.agent_id}: {what}: N0 names unknown agents {sorted(unknown)}")
        self.n0 = frozenset(int(j) for j in n0)
        self._masks.clear()


def _all_finite(values: list[float]) -> bool:
    """No NaN/inf among `values` (plain floats: cheaper than numpy for a handful)."""
    return all(map(math.isfinite, values))


def _identity(step: int, event: GoalEvent) -> tuple[int, int, int, str, frozenset[str], int]:
    """What two copies of one event must share (not `position`, see the module doc)."""
    return (step, event.turn, event.agent, event.point, event.services, event.plan_index)


def adaptation_law(scenario: Scenario, agent_id: int) -> AdaptationLaw:
    """Agent `agent_id`'s adaptation law as the scenario says (`gains.adaptation`, `a_bar`)."""
    spec = scenario.agent(agent_id)
    bounds = None if spec.a_bar is None else ProjectionBounds(scenario.simulation.a_hat0, spec.a_bar)
    return AdaptationLaw(float(scenario.gains.mu_a), float(spec.fbar_scale), bounds)


def scenario_initial_neighbours(scenario: Scenario, agent_id: int) -> frozenset[int]:
    """N0(i) of a restarted agent: what it sensed at t0 (the simulator's state at t0 is every
    agent's `initial_position`, and it senses the agents within its d_con), through the same
    `initial_neighbours` as the agent's first sensing message."""
    spec = next(a for a in scenario.agents if a.id == agent_id)
    others = [a for a in scenario.agents if a.id != agent_id]
    positions = np.array([a.initial_position for a in others], dtype=float).reshape(-1, 3)
    x = np.asarray(spec.initial_position, dtype=float)
    # sensing rule at t0: ||x_i - x_j|| <= d_con,i (a superset of N0(i), which also needs d_con,j)
    sensed = [r for r, q in enumerate(positions) if float(np.linalg.norm(q - x)) <= spec.d_con]
    return initial_neighbours(
        x, spec.d_con, [others[r].id for r in sensed], positions[sensed], [others[r].d_con for r in sensed]
    )
