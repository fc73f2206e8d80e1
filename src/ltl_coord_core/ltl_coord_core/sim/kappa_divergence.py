"""How far the agents' hybrid states drift apart, from the record of a run (`rec_kappa`, `rec_mode`).

Turns applied: agent i's cycle counter kappa_i starts at 1 and advances by one (mod N, 1..N) per
applied goal event, so between two recorded answers of agent i it applied
(kappa_new - kappa_old) mod N turns — exact while an agent applies fewer than N events between
two of its answers (events are seconds apart, answers one control period). T_i(k) is the number
of turns agent i had applied when it answered step k: kappa_i - 1 at its first answer, then the
sum of those differences; at a step it did not answer (kappa 0 in the record: realtime mode skips
steps) T_i(k) is its value at its last answer (it has not answered with a newer state).

- `kappa_divergence` = max over recorded steps k of (max_i T_i(k) - min_i T_i(k)) over the agents
  that have answered at least once by step k: the largest number of turns by which two agents'
  hybrid states differ. 0 in lockstep mode (every agent applies the same events before a step).
- `active_overlap_steps`: recorded steps at which two or more agents were active (mode 1).
- `longest_no_active_steps`: the longest run of consecutive recorded steps with no active agent
  (realtime hand-overs: the next agent has not received the event yet).
"""

from __future__ import annotations

from typing import Any

import numpy as np


def _chunk_turns(
    kappa: np.ndarray, num_agents: int, last_kappa: np.ndarray, last_turns: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """T of the rows of `kappa` (steps, N), given each agent's last answer before them
    (`last_kappa` 0 = none yet, `last_turns` its T, -1 before any); returns T and the new carry."""
    steps, n = kappa.shape
    out = np.empty((steps, n), dtype=np.int64)
    new_kappa = last_kappa.copy()
    new_turns = last_turns.copy()
    for c in range(n):
        col = kappa[:, c].astype(np.int64)
        rows = np.flatnonzero(col > 0)
        if not len(rows):
            out[:, c] = last_turns[c]
            continue
        values = col[rows]
        turns = np.empty(len(rows), dtype=np.int64)
        if last_kappa[c] > 0:
            turns[:] = last_turns[c] + np.cumsum(np.mod(np.diff(values, prepend=last_kappa[c]), num_agents))
        else:
            turns[0] = values[0] - 1
            turns[1:] = turns[0] + np.cumsum(np.mod(np.diff(values), num_agents))
        # forward fill: each step takes the value of the last answer at or before it
        idx = np.searchsorted(rows, np.arange(steps), side="right") - 1
        out[:, c] = np.where(idx >= 0, turns[np.maximum(idx, 0)], last_turns[c])
        new_kappa[c] = values[-1]
        new_turns[c] = turns[-1]
    return out, new_kappa, new_turns


def turns_applied(kappa: np.ndarray, num_agents: int) -> np.ndarray:
    """T (steps, N) from the recorded kappa (steps, N) (0 = no answer); -1 before the first answer."""
    n = kappa.shape[1]
    return _chunk_turns(kappa, num_agents, np.zeros(n, dtype=np.int64), np.full(n, -1, dtype=np.int64))[0]


class DivergenceTracker:
    """The figures of `divergence_summary` over a record fed in consecutive chunks of rows (a long
    run streamed to disk never holds its whole record)."""

    def __init__(self, num_agents: int, period: float) -> None:
        self.n = num_agents
        self.period = period  # [s]
        self.rows = 0
        self._last_kappa = np.zeros(num_agents, dtype=np.int64)
        self._last_turns = np.full(num_agents, -1, dtype=np.int64)
        self.worst = 0
        self.worst_row: int | None = None
        self.overlap = 0
        self.longest_none = 0
        self._none_run = 0  # steps without an active agent at the end of the rows so far

    def copy(self) -> DivergenceTracker:
        twin = DivergenceTracker.__new__(DivergenceTracker)
        twin.__dict__.update(self.__dict__)
        twin._last_kappa = self._last_kappa.copy()
        twin._last_turns = self._last_turns.copy()
        return twin

    def update(self, kappa: np.ndarray, mode: np.ndarray) -> None:
        """The next rows of the record: kappa and mode (steps, N)."""
        steps = kappa.shape[0]
        if not steps:
            return
        turns, self._last_kappa, self._last_turns = _chunk_turns(
            kappa, self.n, self._last_kappa, self._last_turns
        )
        known = turns >= 0
        hi = np.where(known, turns, np.iinfo(np.int64).min).max(axis=1)
        lo = np.where(known, turns, np.iinfo(np.int64).max).min(axis=1)
        spread = np.where(known.any(axis=1), hi - lo, 0)
        best = int(spread.max())
        if best > self.worst:
            self.worst = best
            self.worst_row = self.rows + int(np.argmax(spread))
        active = (np.asarray(mode) == 1).sum(axis=1)  # mode 1 = active (ControlInput.MODE_ACTIVE)
        self.overlap += int(np.count_nonzero(active >= 2))
        none = np.concatenate(([0], (active == 0).astype(np.int8), [0]))
        edges = np.flatnonzero(np.diff(none))  # starts and ends of the runs of steps without one
        starts, ends = edges[0::2], edges[1::2]
        lengths = ends - starts
        if len(lengths):
            if starts[0] == 0:
                lengths[0] += self._none_run
            self.longest_none = max(self.longest_none, int(lengths.max()))
            self._none_run = int(lengths[-1]) if ends[-1] == steps else 0
        else:
            self._none_run = 0
        self.rows += steps

    def summary(self) -> dict[str, Any]:
        at = float(self.worst_row * self.period) if self.worst > 0 and self.worst_row is not None else None
        return {
            "kappa_divergence": self.worst,
            "kappa_divergence_time": at,
            "active_overlap_steps": self.overlap,
            "longest_no_active_steps": self.longest_none,
        }


def divergence_summary(kappa: np.ndarray, mode: np.ndarray, period: float) -> dict[str, Any]:
    """`kappa_divergence` (+ the time [s] it was first reached), `active_overlap_steps` and
    `longest_no_active_steps`."""
    tracker = DivergenceTracker(kappa.shape[1], period)
    tracker.update(kappa, mode)
    return tracker.summary()
