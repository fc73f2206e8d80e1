"""The resource budget of one LTL translation and plan: states, edges and seconds.

Translation can grow exponentially with the formula (`F p0 & ... & F p39` has 2^40 tableau states),
so the tableau stops with `TranslationLimitError` as soon as it exceeds a bound of the budget,
naming that bound and how to raise it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

DEFAULT_MAX_STATES = 50_000
DEFAULT_MAX_EDGES = 400_000
DEFAULT_SECONDS = 30.0  # [s] wall time of one translation and plan


@dataclass(frozen=True)
class Budget:
    """Bounds of one translation: tableau states, tableau edges, wall seconds [s]."""

    max_states: int = DEFAULT_MAX_STATES
    max_edges: int = DEFAULT_MAX_EDGES
    seconds: float = DEFAULT_SECONDS  # [s]

    def __post_init__(self) -> None:
        if self.max_states < 1 or self.max_edges < 1 or not self.seconds > 0:
            raise ValueError(f"budget bounds must be positive, got {self}")

    def clock(self) -> BudgetClock:
        return BudgetClock(self, time.monotonic() + self.seconds)


@dataclass(frozen=True)
class BudgetClock:
    """A budget started now: `over(states, edges)` names the first exceeded bound ('' if none)."""

    budget: Budget
    deadline: float  # time.monotonic() [s]

    def over(self, states: int, edges: int) -> str:
        b = self.budget
        if states > b.max_states:
            return f"{states} tableau states exceed the limit of {b.max_states} (raise it with --max-states)"
        if edges > b.max_edges:
            return f"{edges} tableau edges exceed the limit of {b.max_edges} (raise it with --max-edges)"
        if time.monotonic() > self.deadline:
            return f"translation took longer than the limit of {b.seconds:g} s (raise it with --plan-seconds)"
        return ""
