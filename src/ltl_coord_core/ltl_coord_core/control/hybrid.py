"""Hybrid switching strategy of the paper (section III-C, Algorithm 1) as a pure state machine.

Each agent i keeps the cycle counter kappa_i (1..N, starts at 1), its plan index s_i (0-based here:
prefix steps 0..l-1, then suffix steps l..L-1, the suffix looping) and the number of goal events
it has applied (`turn`). Agent i is active (md_i = 1) iff kappa_i == pr_i. Only the active agent
checks its goal (Definition 1: ||x_i - c|| < r_i); when reached it provides the services of that
plan step and emits a `GoalEvent` numbered by the turn. Every agent (the emitter included) applies
every event exactly once, in turn order:

- kappa_i <- kappa_i mod N + 1   (the paper's `(kappa + 1) mod N` is off by one for 1..N: N -> 1)
- the owner advances s: s + 1 while s + 1 < L, else the first suffix step l (the paper's
  `(s + 1) mod L + l` with the parentheses it needs, in 1-based indices).

Delivery may duplicate, reorder or delay events: an event for a future turn is buffered until the
turns before it are applied; an event for an applied turn is ignored if identical, and reported as
a conflict if it differs (two different goal events cannot share a turn).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ApplyResult",
    "Conflict",
    "GoalEvent",
    "HybridAgent",
    "HybridError",
    "next_plan_index",
    "next_priority",
]


class HybridError(RuntimeError):
    """A call that breaks the protocol (e.g. an event made by a passive agent)."""


@dataclass(frozen=True)
class GoalEvent:
    """The active agent reached plan step `plan_index` at `time` and provided `services`."""

    turn: int  # 0-based number of this event in the team's event sequence
    time: float  # t_k [s]
    agent: int  # emitting agent id
    point: str  # point of interest of that plan step
    services: frozenset[str]  # services provided there
    plan_index: int  # 0-based index into prefix + suffix
    position: tuple[float, float, float]  # x_agent(t_k) [m]

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict (services sorted) — one line of `events.jsonl`."""
        return {
            "turn": self.turn,
            "time": self.time,
            "agent": self.agent,
            "point": self.point,
            "services": sorted(self.services),
            "plan_index": self.plan_index,
            "position": list(self.position),
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> GoalEvent:
        pos = data["position"]
        return cls(
            turn=int(data["turn"]),
            time=float(data["time"]),
            agent=int(data["agent"]),
            point=str(data["point"]),
            services=frozenset(str(s) for s in data["services"]),
            plan_index=int(data["plan_index"]),
            position=(float(pos[0]), float(pos[1]), float(pos[2])),
        )


class ApplyResult(Enum):
    APPLIED = "applied"  # this event (and possibly buffered successors) were applied
    BUFFERED = "buffered"  # future turn, kept until its predecessors arrive
    DUPLICATE = "duplicate"  # already applied or buffered, identical content
    CONFLICT = "conflict"  # same turn as an applied/buffered event, different content


@dataclass(frozen=True)
class Conflict:
    """Two different events claiming the same turn (the first one seen wins)."""

    kept: GoalEvent
    rejected: GoalEvent
    reason: str


def goal_distance(
    x: Sequence[float] | NDArray[np.float64], c: Sequence[float] | NDArray[np.float64]
) -> float:
    """||x_i - c|| [m] of Definition 1 (agent i is at c iff it is below r_i), in plain floats."""
    d0 = float(x[0]) - float(c[0])
    d1 = float(x[1]) - float(c[1])
    d2 = float(x[2]) - float(c[2])
    return math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)


def next_priority(kappa: int, num_agents: int) -> int:
    """Algorithm 1, kappa update for priorities 1..N: kappa mod N + 1 (N wraps to 1)."""
    return kappa % num_agents + 1


def next_plan_index(s: int, prefix_length: int, total_length: int) -> int:
    """Algorithm 1, s update (0-based): next step, after the last suffix step the first suffix step."""
    if s + 1 < total_length:
        return s + 1
    return prefix_length


@dataclass
class HybridAgent:
    """Algorithm 1 for one agent. `plan_steps` = prefix + suffix (objects with `.point`,
    `.position`, `.services`, e.g. planner `PlanStep`s); `prefix_length` = l.

    `priorities` (agent id -> normalised priority), when given, lets the agent check that each
    event comes from the agent whose turn it is; a mismatch is a conflict.
    """

    agent_id: int
    priority: int
    num_agents: int
    radius: float  # r_i [m]
    plan_steps: Sequence[Any]
    prefix_length: int
    priorities: Mapping[int, int] | None = None
    kappa: int = 1
    s: int = 0
    turn: int = 0  # number of events applied = turn number of the next event
    conflicts: list[Conflict] = field(default_factory=list)
    _applied: dict[int, GoalEvent] = field(default_factory=dict, repr=False)
    _pending: dict[int, GoalEvent] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        if self.num_agents < 1:
            raise ValueError(f"num_agents must be >= 1, got {self.num_agents}")
        if not 1 <= self.priority <= self.num_agents:
            raise ValueError(f"priority must be in 1..{self.num_agents}, got {self.priority}")
        if not self.plan_steps:
            raise ValueError("plan has no steps")
        if not 0 <= self.prefix_length < len(self.plan_steps):
            raise ValueError(
                f"prefix length {self.prefix_length} must be in 0..{len(self.plan_steps) - 1} "
                "(the suffix needs at least one step)"
            )
        self.plan_steps = tuple(self.plan_steps)

    @classmethod
    def from_plan(
        cls,
        agent_id: int,
        priority: int,
        num_agents: int,
        radius: float,
        plan: Any,
        priorities: Mapping[int, int] | None = None,
    ) -> HybridAgent:
        """From a planner `Plan` (fields `prefix`, `suffix`)."""
        steps = tuple(plan.prefix) + tuple(plan.suffix)
        return cls(
            agent_id,
            priority,
            num_agents,
            radius,
            steps,
            len(plan.prefix),
            dict(priorities) if priorities is not None else None,
        )

    # -- queries -------------------------------------------------------------------------

    @property
    def active(self) -> bool:
        """md_i = 1 iff kappa_i == pr_i."""
        return self.kappa == self.priority

    @property
    def mode(self) -> int:
        return 1 if self.active else 0

    @property
    def goal(self) -> Any:
        """Current plan step c_{i s_i} (point, position, services)."""
        return self.plan_steps[self.s]

    @property
    def pending_turns(self) -> tuple[int, ...]:
        return tuple(sorted(self._pending))

    @property
    def applied_events(self) -> tuple[GoalEvent, ...]:
        """The events applied so far, in the order they were applied."""
        return tuple(self._applied.values())

    def goal_reached(self, x: Sequence[float]) -> bool:
        """Active and ||x_i - c|| < r_i (Definition 1); always False while passive."""
        if not self.active:
            return False
        return goal_distance(x, self.goal.position) < self.radius

    # -- transitions ---------------------------------------------------------------------

    def make_event(self, time: float, x: Sequence[float]) -> GoalEvent:
        """The goal event of the current turn; only when active and at the goal."""
        if not self.active:
            raise HybridError(
                f"agent {self.agent_id} is passive (kappa {self.kappa}, priority {self.priority})"
            )
        if not self.goal_reached(x):
            raise HybridError(f"agent {self.agent_id} is not at its goal {self.goal.point}")
        step = self.goal
        return GoalEvent(
            turn=self.turn,
            time=float(time),
            agent=self.agent_id,
            point=step.point,
            services=frozenset(step.services),
            plan_index=self.s,
            position=(float(x[0]), float(x[1]), float(x[2])),
        )

    def apply_event(self, event: GoalEvent) -> ApplyResult:
        """Apply `event` (idempotent by turn, reorder-safe); see the module doc."""
        if event.turn < 0:
            return self._conflict(event, event, f"negative turn {event.turn}")
        if event.turn < self.turn:
            kept = self._applied[event.turn]
            if kept == event:
                return ApplyResult.DUPLICATE
            return self._conflict(kept, event, f"turn {event.turn} was already applied with another event")
        if event.turn in self._pending:
            kept = self._pending[event.turn]
            if kept == event:
                return ApplyResult.DUPLICATE
            return self._conflict(kept, event, f"turn {event.turn} is already buffered with another event")
        if event.turn > self.turn:
            self._pending[event.turn] = event
            return ApplyResult.BUFFERED
        result = self._apply_now(event)
        while result is ApplyResult.APPLIED and self.turn in self._pending:
            self._apply_now(self._pending.pop(self.turn))
        return result

    def _apply_now(self, event: GoalEvent) -> ApplyResult:
        if self.priorities is not None and self.priorities.get(event.agent) != self.kappa:
            return self._conflict(
                event,
                event,
                f"turn {event.turn}: event from agent {event.agent}, but kappa {self.kappa} "
                "makes another agent active",
            )
        if event.agent == self.agent_id and event.plan_index != self.s:
            return self._conflict(
                event,
                event,
                f"turn {event.turn}: own event at plan index {event.plan_index}, expected {self.s}",
            )
        self._applied[event.turn] = event
        self.turn += 1
        self.kappa = next_priority(self.kappa, self.num_agents)
        if event.agent == self.agent_id:
            self.s = next_plan_index(self.s, self.prefix_length, len(self.plan_steps))
        return ApplyResult.APPLIED

    def _conflict(self, kept: GoalEvent, rejected: GoalEvent, reason: str) -> ApplyResult:
        self.conflicts.append(Conflict(kept, rejected, reason))
        return ApplyResult.CONFLICT
