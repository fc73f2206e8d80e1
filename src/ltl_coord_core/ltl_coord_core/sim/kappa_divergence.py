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


def turns_applied(kappa: np.ndarray, num_agents: int) -> np.ndarray:
    """T (steps, N) from the recorded kappa (steps, N) (0 = no answer); -1 before the first answer."""
    steps, n = kappa.shape
    out = np.full((steps, n), -1, dtype=np.int64)
    for c in range(n):
        col = kappa[:, c].astype(np.int64)
        rows = np.flatnonzero(col > 0)
        if not len(rows):
            continue
        values = col[rows]
        turns = np.empty(len(rows), dtype=np.int64)
        turns[0] = values[0] - 1
        turns[1:] = turns[0] + np.cumsum(np.mod(np.diff(values), num_agents))
        # forward fill: each step takes the value of the last answer at or before it
        idx = np.searchsorted(rows, np.arange(steps), side="right") - 1
        seen = idx >= 0
        out[seen, c] = turns[idx[seen]]
    return out


def divergence_summary(kappa: np.ndarray, mode: np.ndarray, period: float) -> dict[str, Any]:
    """`kappa_divergence` (+ the time [s] it was first reached), `active_overlap_steps` and
    `longest_no_active_steps`."""
    n = kappa.shape[1]
    turns = turns_applied(kappa, n)
    known = turns >= 0
    hi = np.where(known, turns, np.iinfo(np.int64).min).max(axis=1, initial=np.iinfo(np.int64).min)
    lo = np.where(known, turns, np.iinfo(np.int64).max).min(axis=1, initial=np.iinfo(np.int64).max)
    spread = np.where(known.any(axis=1), hi - lo, 0)
    worst = int(spread.max()) if len(spread) else 0
    at = float(np.argmax(spread) * period) if worst > 0 else None
    active = (np.asarray(mode) == 1).sum(axis=1)  # mode 1 = active (ControlInput.MODE_ACTIVE)
    overlap = int(np.count_nonzero(active >= 2))
    none = np.concatenate(([0], (active == 0).astype(np.int8), [0]))
    edges = np.flatnonzero(np.diff(none))  # starts and ends of the runs of steps without one
    longest = int((edges[1::2] - edges[0::2]).max()) if len(edges) else 0
    return {"kappa_divergence": worst, "kappa_divergence_time": at, "active_overlap_steps": overlap,
            "longest_no_active_steps": longest}
