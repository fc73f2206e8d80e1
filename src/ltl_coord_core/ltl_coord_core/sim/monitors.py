"""Invariant monitors of the simulator, evaluated after every integration sub-step.

- clearance ``||x_i - x_j|| - (r_i + r_j)`` [m] over all pairs: the smallest one (with its pair and
  time) is kept; ``clearance <= 0`` is a collision (the spheres A_i of section II are open, so
  touching is the limit the paper excludes).
- initial-edge ratio ``||x_i - x_j|| / min(d_con,i, d_con,j)`` over the edges of E(x(0)): the largest
  one is kept; ``ratio >= 1`` is a connectivity break (the paper's barrier vanishes there).
- any NaN/Inf in the state.

A violation is recorded once per episode: when a pair (or the state) goes from fine to violated,
with that sub-step's time, the agent ids and the value; it is recorded again only after the pair
has been fine in between. Agent ids are those passed in, rows in the state's agent order.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Violation:
    """One invariant violation: ``kind`` in {"collision", "connectivity_break", "non_finite"}."""

    kind: str
    time: float  # [s]
    agents: tuple[int, ...]  # agent ids
    value: float  # clearance [m], edge ratio, or NaN for non_finite

    def to_dict(self) -> dict[str, object]:
        return {"kind": self.kind, "time": self.time, "agents": list(self.agents), "value": self.value}


def communication_edges(positions: ArrayLike, d_con: ArrayLike) -> tuple[tuple[int, int], ...]:
    """Row-index pairs (i < j) of E(x): ``||x_i - x_j|| <= min(d_con,i, d_con,j)`` (section II)."""
    x = np.asarray(positions, dtype=float)
    d = np.asarray(d_con, dtype=float)
    n = len(x)
    i, j = np.triu_indices(n, 1)
    dist = np.linalg.norm(x[i] - x[j], axis=1)
    keep = dist <= np.minimum(d[i], d[j])
    return tuple((int(a), int(b)) for a, b in zip(i[keep], j[keep]))


class InvariantMonitor:
    """Tracks clearance, initial-edge ratio and finiteness; use :meth:`observe` as integrator observer."""

    def __init__(
        self,
        agent_ids: Sequence[int],
        radii: ArrayLike,
        d_con: ArrayLike,
        initial_edges: Iterable[tuple[int, int]],
    ) -> None:
        """``initial_edges``: row-index pairs of E(x(0)) (e.g. from :func:`communication_edges`)."""
        self.agent_ids = tuple(int(a) for a in agent_ids)
        n = len(self.agent_ids)
        r = np.asarray(radii, dtype=float).reshape(n)
        d = np.asarray(d_con, dtype=float).reshape(n)
        self._i, self._j = np.triu_indices(n, 1)
        self._rsum = r[self._i] + r[self._j]
        pair_index = {(int(a), int(b)): k for k, (a, b) in enumerate(zip(self._i, self._j))}
        edges = []
        for a, b in initial_edges:
            key = (min(a, b), max(a, b))
            if key not in pair_index:
                raise ValueError(f"InvariantMonitor: initial edge {(a, b)} is not a pair of rows 0..{n - 1}")
            edges.append(pair_index[key])
        self._edge = np.array(sorted(set(edges)), dtype=np.intp)
        self._inv_edge_dmin = 1.0 / np.minimum(d[self._i[self._edge]], d[self._j[self._edge]])
        self._has_edges = len(self._edge) > 0
        self._has_pairs = len(self._i) > 0
        # selection matrix: (S x)_p = x_i - x_j for pair p = (i, j)
        self._select = np.zeros((len(self._i), n))
        self._select[np.arange(len(self._i)), self._i] = 1.0
        self._select[np.arange(len(self._i)), self._j] = -1.0
        self._colliding = np.zeros(len(self._i), dtype=bool)
        self._broken = np.zeros(len(self._edge), dtype=bool)
        self._in_collision = False
        self._in_break = False
        self._non_finite = False
        self.min_clearance = np.inf  # [m]
        self.min_clearance_pair: tuple[int, int] | None = None
        self.min_clearance_time = np.nan  # [s]
        self.max_edge_ratio = 0.0 if len(self._edge) else np.nan
        self.max_edge_ratio_edge: tuple[int, int] | None = None
        self.max_edge_ratio_time = np.nan  # [s]
        # the extremes since the last `take_window` (the record's per-window figures)
        self.window_min_clearance = math.inf  # [m]
        self.window_max_edge_ratio = 0.0 if len(self._edge) else math.nan
        self.collisions: list[Violation] = []
        self.connectivity_breaks: list[Violation] = []
        self.non_finite: list[Violation] = []

    def _ids(self, pair: int) -> tuple[int, int]:
        return (self.agent_ids[self._i[pair]], self.agent_ids[self._j[pair]])

    def observe(self, t: float, state: FloatArray) -> None:
        """Check ``state`` (2, N, 3) (or positions (N, 3)) at time ``t`` [s]."""
        state = np.asarray(state)
        x = state[0] if state.ndim == 3 else state
        # a NaN/Inf anywhere makes the sum non-finite (a Python-level check: cheap for small N)
        if not math.isfinite(float(np.add.reduce(state, axis=None))):
            if not self._non_finite:
                rows = np.asarray(
                    ~np.isfinite(state.reshape(-1, len(self.agent_ids), 3)).all(axis=(0, 2)), dtype=bool
                )
                agents = tuple(a for a, bad in zip(self.agent_ids, rows.tolist()) if bad)
                self.non_finite.append(Violation("non_finite", float(t), agents, float("nan")))
            self._non_finite = True
            return
        self._non_finite = False
        if not self._has_pairs:
            return
        diff = self._select @ x  # x_i - x_j for every pair (M, 3) [m]
        self._check_pairs(t, np.sqrt(np.vecdot(diff, diff)))

    def observe_pairs(self, t: float, state: FloatArray, dist: FloatArray) -> None:
        """:meth:`observe` with the pair distances ``dist`` (M,) [m] already computed by the caller
        (pairs in ``numpy.triu_indices(N, 1)`` order, from the positions of ``state``)."""
        if not math.isfinite(float(np.add.reduce(state, axis=None))):
            self.observe(t, state)
            return
        self._non_finite = False
        if self._has_pairs:
            self._check_pairs(t, dist)

    def _check_pairs(self, t: float, dist: FloatArray) -> None:
        clearance = (dist - self._rsum).tolist()  # [m]
        c_min = min(clearance)
        if c_min < self.window_min_clearance:
            self.window_min_clearance = c_min
        if c_min < self.min_clearance:
            k = clearance.index(c_min)
            self.min_clearance = c_min
            self.min_clearance_pair = self._ids(k)
            self.min_clearance_time = float(t)
        if c_min <= 0.0 or self._in_collision:
            colliding = np.array(clearance) <= 0.0
            for p in np.flatnonzero(colliding & ~self._colliding):
                self.collisions.append(Violation("collision", float(t), self._ids(int(p)), clearance[p]))
            self._colliding = colliding
            self._in_collision = bool(colliding.any())
        if self._has_edges:
            ratio = (dist[self._edge] * self._inv_edge_dmin).tolist()
            r_max = max(ratio)
            if r_max > self.window_max_edge_ratio:
                self.window_max_edge_ratio = r_max
            if r_max > self.max_edge_ratio:
                e = ratio.index(r_max)
                self.max_edge_ratio = r_max
                self.max_edge_ratio_edge = self._ids(int(self._edge[e]))
                self.max_edge_ratio_time = float(t)
            if r_max >= 1.0 or self._in_break:
                broken = np.array(ratio) >= 1.0
                for q in np.flatnonzero(broken & ~self._broken):
                    self.connectivity_breaks.append(
                        Violation("connectivity_break", float(t), self._ids(int(self._edge[q])), ratio[q])
                    )
                self._broken = broken
                self._in_break = bool(broken.any())

    def take_window(self) -> tuple[float, float]:
        """(smallest clearance [m], largest initial-edge ratio) seen since the last call (inf / NaN
        when nothing was seen), and start a new window."""
        out = (self.window_min_clearance, self.window_max_edge_ratio)
        self.window_min_clearance = math.inf
        self.window_max_edge_ratio = 0.0 if len(self._edge) else math.nan
        return out

    @property
    def ok(self) -> bool:
        """True iff no violation has been recorded."""
        return not (self.collisions or self.connectivity_breaks or self.non_finite)

    def summary(self) -> dict[str, object]:
        """JSON-ready figures (keys of the run directory's summary.json)."""
        return {
            "min_clearance": self.min_clearance,
            "min_clearance_pair": list(self.min_clearance_pair) if self.min_clearance_pair else None,
            "min_clearance_time": self.min_clearance_time,
            "max_edge_ratio": self.max_edge_ratio,
            "max_edge_ratio_edge": list(self.max_edge_ratio_edge) if self.max_edge_ratio_edge else None,
            "max_edge_ratio_time": self.max_edge_ratio_time,
            "collisions": [v.to_dict() for v in self.collisions],
            "connectivity_breaks": [v.to_dict() for v in self.connectivity_breaks],
            "non_finite": [v.to_dict() for v in self.non_finite],
        }
