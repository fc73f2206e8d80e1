"""The wall clock a session reads, injected so that tests drive time by hand."""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float:
        """Monotonic wall time [s] (any origin)."""
        ...


class SteadyClock:
    """The process's monotonic high-resolution clock (`time.perf_counter`)."""

    def now(self) -> float:
        return time.perf_counter()


class ManualClock:
    """A clock that moves only when told to (tests, and the in-process run's untimed loop)."""

    def __init__(self, t: float = 0.0) -> None:
        self.t = t  # [s]

    def now(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt  # [s]
