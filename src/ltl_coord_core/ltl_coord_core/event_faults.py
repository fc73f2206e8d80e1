"""Injected faults of the goal-event channel (delay, loss, duplication, reordering) and the bounded
re-publication that recovers from the losses. Pure: no ROS; the agent node applies it to what its
`/events` subscription receives, and the tests drive it with a clock of their own.

DDS delivers `/events` reliably; these faults are injected above it, in the agent node, per
receiver (each agent's incoming link is lossy on its own), from a `random.Random` stream of the
seed and the receiving agent, so a run's faults are reproducible. Per delivery received:

- `drop`: probability the delivery is lost, in [0, 1). Fair-lossy link: one message (same key)
  is never lost more than `MAX_CONSECUTIVE_DROPS` times in a row at one receiver.
- `dup`: probability a delivery that is not lost is handed over twice (each copy its own delay).
- `delay`: each copy is handed over after an extra delay drawn uniformly in [0, delay] [s],
  delay <= `MAX_DELAY`.
- `reorder`: probability a copy is held back a further `REORDER_HOLD` [s], so deliveries received
  up to that long after it overtake it.

So every copy that is handed over comes at most `MAX_DELAY + REORDER_HOLD` after it was received.

Recovery: the emitter re-publishes each of its events `REPUBLISH_COPIES` times, every
`REPUBLISH_PERIOD` [s] of steady time after the first publication (`Republisher`). With
`REPUBLISH_COPIES >= MAX_CONSECUTIVE_DROPS` at least one of the 1 + `REPUBLISH_COPIES` copies reaches
every agent, at the latest `REPUBLISH_COPIES * REPUBLISH_PERIOD + MAX_DELAY + REORDER_HOLD` [s]
after the first publication. Receivers stay idempotent (`AgentCore.offer_event` ignores a repeat
of a turn), so the extra copies are harmless.
"""

from __future__ import annotations

import heapq
import math
import random
from collections.abc import Hashable
from dataclasses import dataclass, fields
from typing import Generic, TypeVar

__all__ = [
    "EventFaults",
    "EventFaultsError",
    "EventInjector",
    "InjectorStats",
    "MAX_CONSECUTIVE_DROPS",
    "MAX_DELAY",
    "REORDER_HOLD",
    "REPUBLISH_COPIES",
    "REPUBLISH_PERIOD",
    "Republisher",
    "parse_event_faults",
    "recovery_bound",
]

T = TypeVar("T")

MAX_DELAY = 1.0  # [s] largest allowed `delay`
REORDER_HOLD = 0.2  # [s] extra hold of a reordered copy
MAX_CONSECUTIVE_DROPS = 8  # losses in a row of one message at one receiver (fair-lossy link)
REPUBLISH_PERIOD = 0.05  # [s] steady time between two re-publications of an event
REPUBLISH_COPIES = 8  # re-publications after the first publication
MAX_SEED = 2**32 - 1

# key -> (lowest, highest, highest included, text of the allowed range)
_RANGES: dict[str, tuple[float, float, bool, str]] = {
    "delay": (0.0, MAX_DELAY, True, f"0 <= delay <= {MAX_DELAY:g} [s]"),
    "drop": (0.0, 1.0, False, "0 <= drop < 1"),
    "dup": (0.0, 1.0, True, "0 <= dup <= 1"),
    "reorder": (0.0, 1.0, True, "0 <= reorder <= 1"),
    "seed": (0, MAX_SEED, True, f"integer 0 <= seed <= {MAX_SEED}"),
}
KEYS = tuple(_RANGES)


class EventFaultsError(ValueError):
    """A bad event-fault specification; `key` is the key at fault ('' when none applies)."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(f"event faults: {message}")
        self.key = key


@dataclass(frozen=True)
class EventFaults:
    """What is injected per delivery (module doc); the default injects nothing."""

    delay: float = 0.0  # [s] largest extra delay, uniform per copy
    drop: float = 0.0  # probability a delivery is lost
    dup: float = 0.0  # probability a delivery is handed over twice
    reorder: float = 0.0  # probability a copy is held back REORDER_HOLD more
    seed: int = 0

    def __post_init__(self) -> None:
        for f in fields(self):
            _check_range(f.name, getattr(self, f.name))

    @property
    def active(self) -> bool:
        """Anything injected at all."""
        return bool(self.delay or self.drop or self.dup or self.reorder)

    def to_text(self) -> str:
        """The `key=value,...` form `parse_event_faults` reads back to an equal value."""
        return ",".join(f"{f.name}={getattr(self, f.name)!r}" for f in fields(self))


def _check_range(key: str, value: float) -> None:
    lo, hi, hi_included, allowed = _RANGES[key]
    if key == "seed" and (isinstance(value, bool) or not isinstance(value, int)):
        raise EventFaultsError(key, f"{key}={value!r} is not an integer; allowed: {allowed}")
    ok = lo <= value <= hi if hi_included else lo <= value < hi
    if not (ok and math.isfinite(value)):
        raise EventFaultsError(key, f"{key}={value!r} is out of range; allowed: {allowed}")


def parse_event_faults(text: str) -> EventFaults:
    """`"delay=0.05,drop=0.2,dup=0.1,reorder=0.1,seed=3"` (any subset, any order; '' = none)."""
    values: dict[str, float | int] = {}
    if not text.strip():
        return EventFaults()
    for part in text.split(","):
        item = part.strip()
        key, sep, raw = item.partition("=")
        key, raw = key.strip(), raw.strip()
        if not sep or not key or not raw:
            raise EventFaultsError("", f"{item!r} is not key=value (keys: {', '.join(KEYS)})")
        if key not in _RANGES:
            raise EventFaultsError(key, f"unknown key {key!r} (keys: {', '.join(KEYS)})")
        if key in values:
            raise EventFaultsError(key, f"key {key!r} given twice")
        allowed = _RANGES[key][3]
        if key == "seed":
            try:
                values[key] = int(raw, 10)
            except ValueError:
                raise EventFaultsError(key, f"seed={raw!r} is not an integer; allowed: {allowed}") from None
        else:
            try:
                values[key] = float(raw)
            except ValueError:
                raise EventFaultsError(key, f"{key}={raw!r} is not a number; allowed: {allowed}") from None
    return EventFaults(
        delay=float(values.get("delay", 0.0)),
        drop=float(values.get("drop", 0.0)),
        dup=float(values.get("dup", 0.0)),
        reorder=float(values.get("reorder", 0.0)),
        seed=int(values.get("seed", 0)),
    )


def recovery_bound() -> float:
    """Longest time [s] from an event's first publication until every agent holds a copy."""
    return REPUBLISH_COPIES * REPUBLISH_PERIOD + MAX_DELAY + REORDER_HOLD


@dataclass
class InjectorStats:
    """Counters of one injector (deliveries received and what became of them)."""

    received: int = 0
    dropped: int = 0
    duplicated: int = 0
    held: int = 0  # copies held back for reordering
    delivered: int = 0  # copies handed over by `due`
    forced: int = 0  # deliveries kept because MAX_CONSECUTIVE_DROPS was reached


class EventInjector(Generic[T]):
    """One receiver's faulty link: `push(now, message, key)` in, `due(now)` out (in order of due
    time, ties in order of arrival). `stream` (the receiving agent's id) selects the random stream:
    the same faults, stream and sequence of pushes give the same deliveries."""

    def __init__(self, faults: EventFaults, stream: int | str = 0) -> None:
        self.faults = faults
        self.stats = InjectorStats()
        self._rng = random.Random(f"ltl-coord-event-faults/{faults.seed}/{stream}")
        self._queue: list[tuple[float, int, T]] = []
        self._seq = 0
        self._drops_in_row: dict[Hashable, int] = {}

    def __len__(self) -> int:
        return len(self._queue)

    def push(self, now: float, message: T, key: Hashable) -> None:
        """A delivery received at `now` [s]; `key` identifies the message (copies share it)."""
        f = self.faults
        rng = self._rng
        self.stats.received += 1
        if f.drop and rng.random() < f.drop:
            lost = self._drops_in_row.get(key, 0)
            if lost < MAX_CONSECUTIVE_DROPS:
                self._drops_in_row[key] = lost + 1
                self.stats.dropped += 1
                return
            self.stats.forced += 1
        self._drops_in_row.pop(key, None)
        copies = 1
        if f.dup and rng.random() < f.dup:
            copies = 2
            self.stats.duplicated += 1
        for _ in range(copies):
            due = now + (rng.uniform(0.0, f.delay) if f.delay else 0.0)
            if f.reorder and rng.random() < f.reorder:
                due += REORDER_HOLD
                self.stats.held += 1
            heapq.heappush(self._queue, (due, self._seq, message))
            self._seq += 1

    def due(self, now: float) -> list[T]:
        """Every copy due at `now` [s], removed from the queue."""
        out = []
        queue = self._queue
        while queue and queue[0][0] <= now:
            out.append(heapq.heappop(queue)[2])
        self.stats.delivered += len(out)
        return out

    def next_due(self) -> float | None:
        """Due time [s] of the next copy (None when nothing is queued)."""
        return self._queue[0][0] if self._queue else None


class Republisher(Generic[T]):
    """The emitter's re-publication schedule: each added event comes back from `due` `copies`
    times, `period` [s] apart, the first `period` after it was added."""

    def __init__(self, period: float = REPUBLISH_PERIOD, copies: int = REPUBLISH_COPIES) -> None:
        if not (math.isfinite(period) and period > 0) or copies < 0:
            raise ValueError(f"re-publication needs a period > 0 and copies >= 0 (got {period}, {copies})")
        self.period = period
        self.copies = copies
        self._queue: list[tuple[float, int, int, T]] = []  # (due, seq, copies left after it, message)
        self._seq = 0

    def __len__(self) -> int:
        return len(self._queue)

    def add(self, now: float, message: T) -> None:
        if self.copies:
            heapq.heappush(self._queue, (now + self.period, self._seq, self.copies - 1, message))
            self._seq += 1

    def due(self, now: float) -> list[T]:
        """The re-publications due at `now` [s] (each event at most once per call)."""
        out = []
        queue = self._queue
        later = []
        while queue and queue[0][0] <= now:
            due, seq, left, message = heapq.heappop(queue)
            out.append(message)
            if left:
                later.append((due + self.period, seq, left - 1, message))
        for item in later:
            heapq.heappush(queue, item)
        return out

    def next_due(self) -> float | None:
        return self._queue[0][0] if self._queue else None
