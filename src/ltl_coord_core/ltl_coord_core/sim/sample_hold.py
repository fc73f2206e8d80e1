"""Adaptive sample-and-hold: how long the simulator may hold the inputs u(k) of one exchange.

The agents' inputs are held constant (zero-order hold) from the sample time t_k. Near
contact the barrier terms of eq. (3) grow like 1/iota^2: a held input that is right at t_k can
carry a pair through its clearance (or an initial edge past d_con) before the next sample, when
the barrier would have turned it. So the simulator, which knows the true state, the inputs just
received and eq. (1), holds u(k) for

    T_k = T / 2^j_k,   j_k = the smallest j in [j_align(t_k), J] with, for every pair p = (i, j)
                             and every initial edge e,
        |v_i - v_j| T_k + 1/2 |a_i - a_j| T_k^2 <= rho * clearance_p        (all pairs)
        |v_i - v_j| T_k + 1/2 |a_i - a_j| T_k^2 <= rho * (d_con,e - ||x_i - x_j||)  (initial edges)

with a_i = B_i^-1 (u_i(k) - f_i(x_i, v_i, t_k) - g_i) from eq. (1) at t_k, clearance_p =
||x_i - x_j|| - (r_i + r_j), d_con,e = min(d_con,i, d_con,j), rho = `CLEARANCE_FRACTION`; j_k = J
when even T / 2^J does not satisfy it (a saturated step, counted). The next sample is taken at
t_{k+1} = t_k + T_k; k stays the exchange counter.

- The left-hand side bounds ||(x_i - x_j)(t_k + tau) - (x_i - x_j)(t_k)|| for tau <= T_k while the
  relative acceleration stays what it is at t_k (the held u is constant; f_i is the paper's small
  uncertainty, alpha ~ 0.01). It is an estimate of the sampled loop, not a proof: the invariant
  monitor still checks every RK4 sub-step, unchanged.
- Near contact the rule is the sampled loop's stability condition: with the barrier force
  F ~ K / c^2 (stiffness 2 K / c^3) it gives omega^2 T_k^2 <= 4 rho = 1 (rho = 1/4), inside the
  zero-order hold's stable range (omega T < 2).
- Alignment: a hold never crosses a multiple of T / 2^j_align, with j_align(t_k) the smallest j
  for which t_k is a multiple of T / 2^j (0 on the regular grid). So every multiple of T is a
  sample time, the run ends at steps * T exactly, and after a shrink the holds grow back
  (T/4, T/4, T/2, T, ...) as soon as the rule allows.
- Time is kept as an integer number of nanoseconds (`HoldGrid`): T and T / 2^J are whole ns
  (J = the largest j <= `MAX_HALVINGS` for which T / 2^j is), every float time is ``ns / 1e9``, so
  both backends compute bit-identical times.

`HoldSelector.select` checks the rule first with per-agent bounds (|v_i - v_j| <= 2 max |v|,
|a_i - a_j| <= 2 max |a| with |a_i| <= ||B_i^-1|| (|u_i - g_i| + |alpha_i| ||x_i|| |v_i|), every
margin >= the smallest one), a dozen array operations: when that passes, the hold is the aligned
one without computing eq. (1) or any per-pair motion; the result is the same as the per-pair
check (tested).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ltl_coord_core.sim.dynamics import DynamicsParams, dynamics

FloatArray = NDArray[np.float64]

NS_PER_S = 1_000_000_000
MAX_HALVINGS = 7  # J for T = 10 ms: shortest hold 78.125 us
CLEARANCE_FRACTION = 0.25  # rho: share of a pair's margin the held input may use up in one hold


def seconds(ns: int) -> float:
    """A time in ns as seconds [s] (the one conversion both backends use)."""
    return ns / 1e9


def whole_ns(value: float, what: str) -> int:
    """``value`` [s] as an integer number of ns; ``ValueError`` unless it is one (within 1e-3 ns)."""
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{what} must be a positive number of seconds, got {value!r}")
    ns = round(value * 1e9)
    if ns < 1 or abs(value * 1e9 - ns) > 1e-3:
        raise ValueError(f"{what} {value!r} s must be a whole number of nanoseconds")
    return int(ns)


@dataclass(frozen=True)
class HoldGrid:
    """The admissible holds T / 2^j, j = 0..halvings, in ns."""

    period_ns: int  # T [ns]
    halvings: int  # J

    @classmethod
    def from_period(cls, period: float, max_halvings: int = MAX_HALVINGS) -> HoldGrid:
        """J = the largest j <= max_halvings with T / 2^j a whole number of ns."""
        if max_halvings < 0:
            raise ValueError(f"max_halvings must be >= 0, got {max_halvings}")
        period_ns = whole_ns(period, "control_period")
        j = 0
        while j < max_halvings and period_ns % (2 << j) == 0:
            j += 1
        return cls(period_ns, j)

    def hold_ns(self, j: int) -> int:
        """T / 2^j [ns]."""
        return self.period_ns >> j

    def aligned(self, t_ns: int) -> int:
        """j_align: the smallest j for which ``t_ns`` is a multiple of T / 2^j (``ValueError`` if
        ``t_ns`` is not on the finest grid T / 2^J)."""
        for j in range(self.halvings + 1):
            if t_ns % self.hold_ns(j) == 0:
                return j
        shortest = self.hold_ns(self.halvings)
        raise ValueError(f"time {t_ns} ns is not a multiple of the shortest hold {shortest} ns")


def displacement_bound(rel_speed: ArrayLike, rel_accel: ArrayLike, hold: float) -> FloatArray:
    """``|v_ij| tau + 1/2 |a_ij| tau^2`` [m] for a hold ``tau`` [s] (constant relative acceleration)."""
    return np.asarray(rel_speed, dtype=float) * hold + 0.5 * np.asarray(rel_accel, dtype=float) * hold * hold


@dataclass(frozen=True)
class HoldChoice:
    """The hold of one exchange: ``halvings`` j, its length in ns and whether the rule was met."""

    halvings: int
    hold_ns: int
    saturated: bool  # True: even T / 2^J breaks the rule (held T / 2^J anyway)


class HoldSelector:
    """The rule of the module doc for one team (rows in the order of `params`)."""

    def __init__(
        self,
        period: float,
        radii: ArrayLike,
        d_con: ArrayLike,
        initial_edges: Iterable[tuple[int, int]],
        params: DynamicsParams,
        fraction: float = CLEARANCE_FRACTION,
        max_halvings: int = MAX_HALVINGS,
    ) -> None:
        if not (math.isfinite(fraction) and 0 < fraction <= 1):
            raise ValueError(f"fraction must be in (0, 1], got {fraction!r}")
        self.grid = HoldGrid.from_period(period, max_halvings)
        self.fraction = float(fraction)
        self.params = params
        r = np.asarray(radii, dtype=float)
        d = np.asarray(d_con, dtype=float)
        n = len(r)
        if params.num_agents != n:
            raise ValueError(f"HoldSelector: {n} radii for {params.num_agents} agents")
        self._pi, self._pj = np.triu_indices(n, 1)
        n_pairs = len(self._pi)
        pair_index = {(int(a), int(b)): p for p, (a, b) in enumerate(zip(self._pi, self._pj))}
        edges = sorted({(min(a, b), max(a, b)) for a, b in initial_edges})
        edge_pairs = np.array([pair_index[e] for e in edges], dtype=np.intp)
        self._ei = self._pi[edge_pairs]
        self._ej = self._pj[edge_pairs]
        # margins = S dist + offset: clearance dist_p - (r_i + r_j) of every pair, then
        # d_con,e - dist_e of every initial edge (d_con,e = min(d_con,i, d_con,j)) [m]
        self._margin_select = np.zeros((n_pairs + len(edges), n_pairs))
        self._margin_select[np.arange(n_pairs), np.arange(n_pairs)] = 1.0
        self._margin_select[n_pairs + np.arange(len(edges)), edge_pairs] = -1.0
        self._margin_offset = np.concatenate(
            (-(r[self._pi] + r[self._pj]), np.minimum(d[self._ei], d[self._ej]))
        )
        # ||B_i^-1|| = 1 / lambda_min(B_i), and max_i ||B_i^-1|| |alpha_i| (the uncertainty bound)
        inv_norm = 1.0 / np.linalg.eigvalsh(params.inertia)[:, 0]
        self._inv_alpha = float(np.max(inv_norm * np.abs(params.alpha)))
        self._holds = [seconds(self.grid.hold_ns(j)) for j in range(self.grid.halvings + 1)]
        # the per-agent shortcut on plain floats (a handful of agents: cheaper than numpy calls)
        self._period_ns = self.grid.period_ns
        self._choices = [HoldChoice(j, self.grid.hold_ns(j), False) for j in range(self.grid.halvings + 1)]
        self._agent_consts = list(zip(params.gravity.tolist(), (inv_norm * inv_norm).tolist()))
        self._pair_rsum = (-self._margin_offset[:n_pairs]).tolist()  # r_i + r_j [m]
        self._edge_consts = list(zip(edge_pairs.tolist(), self._margin_offset[n_pairs:].tolist()))

    def margins(self, x: FloatArray, pair_dist: FloatArray | None = None) -> FloatArray:
        """Clearance of every pair (``numpy.triu_indices`` order), then d_con,e - distance of every
        initial edge [m], at positions ``x`` (``pair_dist``: the pair distances, if known)."""
        if pair_dist is None:
            dp = x[self._pi] - x[self._pj]
            pair_dist = np.sqrt(np.einsum("pk,pk->p", dp, dp))
        out: FloatArray = self._margin_select @ pair_dist + self._margin_offset
        return out

    def select(
        self, t_ns: int, state: FloatArray, u: FloatArray, pair_dist: FloatArray | None = None
    ) -> HoldChoice:
        """The hold from t_k = ``t_ns`` for ``state`` (2, N, 3) and the held ``u`` (N, 3) [N]
        (the module doc's rule); ``pair_dist`` (pairs in ``numpy.triu_indices`` order) [m]."""
        grid = self.grid
        j0 = 0 if t_ns % self._period_ns == 0 else grid.aligned(t_ns)
        if len(self._pi) == 0:
            return self._choices[j0]
        x, v = state
        if pair_dist is None:
            dp = x[self._pi] - x[self._pj]
            pair_dist = np.sqrt(np.einsum("pk,pk->p", dp, dp))
        dist = pair_dist.tolist()
        least = min(map(float.__sub__, dist, self._pair_rsum))  # smallest clearance [m]
        for p, dmin in self._edge_consts:
            edge = dmin - dist[p]
            if edge < least:
                least = edge
        xs, vs = state.tolist()
        v2 = x2 = a2 = 0.0
        for (x0, x1, x2_), (v0, v1, v2_), (u0, u1, u2), ((g0, g1, g2), inv2) in zip(
            xs, vs, u.tolist(), self._agent_consts
        ):
            q = v0 * v0 + v1 * v1 + v2_ * v2_
            if q > v2:
                v2 = q
            q = x0 * x0 + x1 * x1 + x2_ * x2_
            if q > x2:
                x2 = q
            d0, d1, d2 = u0 - g0, u1 - g1, u2 - g2
            q = (d0 * d0 + d1 * d1 + d2 * d2) * inv2
            if q > a2:
                a2 = q
        speed = math.sqrt(v2)  # max |v_i| [m/s]
        # max |a_i| <= max ||B_i^-1|| |u_i - g_i| + max ||B_i^-1|| |alpha_i| * max ||x_i|| * max |v_i|
        accel = math.sqrt(a2) + self._inv_alpha * math.sqrt(x2) * speed
        tau = self._holds[j0]
        if 2.0 * (speed * tau + 0.5 * accel * tau * tau) <= self.fraction * least:
            return self._choices[j0]
        # eq. (1) at t_k with the held u: a_i = B_i^-1 (u_i - f_i(x_i, v_i, t_k) - g_i)
        a = dynamics(t_ns / 1e9, state, u, self.params)[1]
        return self.select_pairwise(t_ns, x, v, a, self.margins(x, pair_dist))

    def select_pairwise(
        self, t_ns: int, x: FloatArray, v: FloatArray, a: FloatArray, margins: FloatArray | None = None
    ) -> HoldChoice:
        """The rule checked pair by pair with the accelerations ``a`` (N, 3) [m/s^2] at t_k."""
        grid = self.grid
        if margins is None:
            margins = self.margins(x)
        i = np.concatenate((self._pi, self._ei))
        j = np.concatenate((self._pj, self._ej))
        dv = v[i] - v[j]
        da = a[i] - a[j]
        speed = np.sqrt(np.einsum("pk,pk->p", dv, dv))
        accel = np.sqrt(np.einsum("pk,pk->p", da, da))
        allowed = self.fraction * margins
        for jj in range(grid.aligned(t_ns), grid.halvings + 1):
            if np.all(displacement_bound(speed, accel, self._holds[jj]) <= allowed):
                return self._choices[jj]
        return HoldChoice(grid.halvings, grid.hold_ns(grid.halvings), True)
