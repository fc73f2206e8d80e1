"""Adaptive sample-and-hold decided by the agents: how long agent i asks the simulator to hold its
input u_i(k), from what it knows, and how the simulator turns the team's requests into one hold.

The inputs are held constant (zero-order hold) from the sample time t_k. Near contact the barrier
terms of eq. (3) grow like 1/iota^2: a held input that is right at t_k can carry a pair through its
clearance (or an initial edge past d_con) before the next sample, when the barrier would have
turned it. No agent knows the true state of the team or its neighbours' accelerations; agent i
knows its own state (x_i, v_i), its own u_i(k), its own model (B_i, g_i and the uncertainty bound
|alpha_i|) and what it senses at t_k (positions, velocities, radii and d_con of the agents within
its d_con,i). It requests

    T_k^i = T / 2^j,   j = the smallest j in [j_align(t_k), J] with, for every sensed agent j,
        |v_i - v_j| T_k^i + A_i (T_k^i)^2 <= rho * (||x_i - x_j|| - r_i - r_j)        (clearance)
    and, when j is an initial neighbour (j in N0(i)), also
        |v_i - v_j| T_k^i + A_i (T_k^i)^2 <= rho * (d_con,ij - ||x_i - x_j||)          (initial edge)

with d_con,ij = min(d_con,i, d_con,j), rho = `CLEARANCE_FRACTION` and A_i the bound on its own
acceleration from eq. (1), a_i = B_i^-1 (u_i - f_i - g_i) with |f_i| <= |alpha_i| ||x_i|| |v_i|:

    |a_i| <= A_i = ||B_i^-1|| (|u_i - g_i| + |alpha_i| ||x_i|| |v_i|),   ||B_i^-1|| = 1 / lambda_min(B_i).

j = J when even T / 2^J breaks it: the request is saturated (`HoldRequest.saturated`, carried in
the command, counted by the simulator). The simulator holds the team's inputs for the smallest
request of the step (`team_hold`).

Why the team's hold keeps the simulator's former pairwise rule for every pair that senses each
other (||x_i - x_j|| <= d_con,ij): with T = min_k T_k^k <= min(T_k^i, T_k^j), and the left-hand
sides increasing in T, both agents' inequalities hold at T (neither request saturated):

    |v_ij| T + A_i T^2 <= rho m_ij   and   |v_ij| T + A_j T^2 <= rho m_ij,

their average is |v_ij| T + 1/2 (A_i + A_j) T^2 <= rho m_ij, and |a_i - a_j| <= |a_i| + |a_j| <=
A_i + A_j, so

    |v_i - v_j| T + 1/2 |a_i - a_j| T^2 <= rho m_ij

for the clearance of every mutually sensed pair and for every initial edge (an initial edge with
margin >= 0 is within d_con,ij, so both ends sense it; with margin < 0 it is already broken).
The left-hand side bounds ||(x_i - x_j)(t_k + tau) - (x_i - x_j)(t_k)|| for tau <= T while the
relative acceleration stays what it is at t_k (the held u is constant; f_i is the paper's small
uncertainty): an estimate of the sampled loop, not a proof; the invariant monitor still checks
every RK4 sub-step. A pair that only one side senses (d_con,j < ||x_i - x_j|| <= d_con,i) has a
clearance above d_con,j - r_i - r_j, metres in every scenario; the rule bounds it only through the
sensing side's request. Near contact the rule is the sampled loop's stability condition: with
the barrier force F ~ K / c^2 (stiffness 2 K / c^3) it gives omega^2 T^2 <= 4 rho = 1 (rho = 1/4),
inside the zero-order hold's stable range (omega T < 2).

- Alignment: a hold never crosses a multiple of T / 2^j_align, with j_align(t_k) the smallest j for
  which t_k is a multiple of T / 2^j (0 on the regular grid). Every request is aligned, so their
  minimum is: every multiple of T is a sample time, the run ends at steps * T exactly, and after a
  shrink the holds grow back (T/4, T/4, T/2, T, ...) as soon as every agent's rule allows.
- Time is kept as an integer number of nanoseconds (`HoldGrid`): T and T / 2^J are whole ns
  (J = the largest j <= `MAX_HALVINGS` for which T / 2^j is), every float time is ``ns / 1e9``, so
  both backends compute bit-identical times.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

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
        if t_ns % self.period_ns == 0:
            return 0
        for j in range(1, self.halvings + 1):
            if t_ns % self.hold_ns(j) == 0:
                return j
        shortest = self.hold_ns(self.halvings)
        raise ValueError(f"time {t_ns} ns is not a multiple of the shortest hold {shortest} ns")

    def halvings_of(self, hold_ns: int) -> int:
        """The j of the longest grid hold T / 2^j not longer than ``hold_ns`` (J below T / 2^J)."""
        j = 0
        while j < self.halvings and self.hold_ns(j) > hold_ns:
            j += 1
        return j


def displacement_bound(rel_speed: ArrayLike, rel_accel: ArrayLike, hold: float) -> FloatArray:
    """``|v_ij| tau + 1/2 |a_ij| tau^2`` [m] for a hold ``tau`` [s] (constant relative acceleration)."""
    return np.asarray(rel_speed, dtype=float) * hold + 0.5 * np.asarray(rel_accel, dtype=float) * hold * hold


class HoldRequest(NamedTuple):
    """An agent's requested hold: ``halvings`` j, its length T / 2^j in ns and whether the rule was
    met (``saturated``: even T / 2^J breaks it, T / 2^J requested anyway)."""

    halvings: int
    hold_ns: int
    saturated: bool


class SampleTimeRule:
    """One agent's rule of the module doc: its grid, radius, d_con and model (B_i, g_i, |alpha_i|)."""

    def __init__(
        self,
        period: float,
        radius: float,
        d_con: float,
        inertia: ArrayLike,
        gravity: ArrayLike,
        alpha: float,
        fraction: float = CLEARANCE_FRACTION,
        max_halvings: int = MAX_HALVINGS,
    ) -> None:
        if not (math.isfinite(fraction) and 0 < fraction <= 1):
            raise ValueError(f"fraction must be in (0, 1], got {fraction!r}")
        b = np.asarray(inertia, dtype=float)
        if b.shape != (3, 3) or not np.allclose(b, b.T) or np.linalg.eigvalsh(b)[0] <= 0:
            raise ValueError("SampleTimeRule: inertia must be a symmetric positive definite 3x3 matrix")
        g = np.asarray(gravity, dtype=float)
        if g.shape != (3,) or not np.all(np.isfinite(g)) or not math.isfinite(alpha):
            raise ValueError("SampleTimeRule: gravity must be 3 finite numbers and alpha finite")
        self.grid = HoldGrid.from_period(period, max_halvings)
        self.fraction = float(fraction)
        self.radius = float(radius)  # r_i [m]
        self.d_con = float(d_con)  # d_con,i [m]
        # ||B_i^-1|| = 1 / lambda_min(B_i) [1/kg] (B_i symmetric positive definite)
        self.inv_norm = float(1.0 / np.linalg.eigvalsh(b)[0])
        self.gravity = (float(g[0]), float(g[1]), float(g[2]))  # g_i [N]
        self.alpha = abs(float(alpha))  # |alpha_i| [1/s]
        self._holds = [seconds(self.grid.hold_ns(j)) for j in range(self.grid.halvings + 1)]
        self._requests = [HoldRequest(j, self.grid.hold_ns(j), False) for j in range(self.grid.halvings + 1)]
        self._saturated = HoldRequest(self.grid.halvings, self.grid.hold_ns(self.grid.halvings), True)
        # of the last `request`: the smallest margin [m] (inf: nothing sensed) and A_i [m/s^2]
        # (None: not computed, nothing sensed), what the agent's failsafe law is chosen from
        self.last_margin = math.inf
        self.last_accel: float | None = None

    def accel_bound(self, x: list[float], v: list[float], u: list[float]) -> float:
        """A_i = ||B_i^-1|| (|u_i - g_i| + |alpha_i| ||x_i|| |v_i|) [m/s^2] (bound of eq. (1)'s a_i)."""
        g0, g1, g2 = self.gravity
        d0, d1, d2 = u[0] - g0, u[1] - g1, u[2] - g2
        speed = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        norm_x = math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
        # eq. (1): a_i = B_i^-1 (u_i - f_i - g_i), |f_i| = |alpha_i| ||x_i|| |sin(.)| |v_i|
        return self.inv_norm * (math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) + self.alpha * norm_x * speed)

    def request(
        self,
        t_ns: int,
        x: FloatArray,
        v: FloatArray,
        u: FloatArray,
        positions: FloatArray,
        velocities: FloatArray,
        radii: FloatArray,
        d_con: FloatArray,
        initial: NDArray[np.bool_],
    ) -> HoldRequest:
        """The hold from t_k = ``t_ns`` for own ``x`` (3,) [m], ``v`` (3,) [m/s] and held ``u`` (3,)
        [N], the sensed agents' ``positions`` (k, 3) [m], ``velocities`` (k, 3) [m/s], ``radii``
        (k,) [m], ``d_con`` (k,) [m] and ``initial`` (k,) (True: in N0(i)); the module doc's rule."""
        grid = self.grid
        j0 = 0 if t_ns % grid.period_ns == 0 else grid.aligned(t_ns)
        if len(radii) == 0:
            self.last_margin = math.inf
            self.last_accel = None
            return self._requests[j0]
        xl = x.tolist()
        vl = v.tolist()
        accel = self.last_accel = self.accel_bound(xl, vl, u.tolist())
        neighbours = (
            positions.tolist(),
            velocities.tolist(),
            radii.tolist(),
            d_con.tolist(),
            initial.tolist(),
        )
        # The cheap bound, one pair of numbers for all sensed agents: the largest closing speed and
        # the smallest margin. When it meets the rule, every agent does (each one's left-hand side
        # is at most the largest, its right-hand side at least the smallest). sqrt is monotone and
        # correctly rounded, so sqrt(max |v_i - v_j|^2) is the max of the |v_i - v_j| the full
        # check uses, and rho * min(margin) its min(rho * margin): the shortcut and the full check
        # compare the same numbers.
        x0, x1, x2 = xl
        v0, v1, v2 = vl
        r = self.radius
        own_d_con = self.d_con
        closing2 = 0.0  # max |v_i - v_j|^2 [m^2/s^2]
        least = math.inf  # min margin [m]
        for (p0, p1, p2), (w0, w1, w2), rj, dj, edge in zip(*neighbours):
            e0, e1, e2 = x0 - p0, x1 - p1, x2 - p2
            dist = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
            margin = dist - r - rj  # collision clearance [m]
            if edge:  # d_con,ij - ||x_i - x_j|| [m] (the min() of `_checked`, without the calls)
                edge_margin = (dj if dj < own_d_con else own_d_con) - dist
                if edge_margin < margin:
                    margin = edge_margin
            if margin < least:
                least = margin
            s0, s1, s2 = v0 - w0, v1 - w1, v2 - w2
            speed2 = s0 * s0 + s1 * s1 + s2 * s2
            if speed2 > closing2:
                closing2 = speed2
        self.last_margin = least
        fastest = math.sqrt(closing2)
        tightest = self.fraction * least
        tau = self._holds[j0]
        if fastest * tau + accel * tau * tau <= tightest:
            return self._requests[j0]
        # the bound fails at the longest aligned hold: the full check from there
        return self._checked(j0, accel, xl, vl, neighbours)

    def request_full(
        self,
        t_ns: int,
        x: FloatArray,
        v: FloatArray,
        u: FloatArray,
        positions: FloatArray,
        velocities: FloatArray,
        radii: FloatArray,
        d_con: FloatArray,
        initial: NDArray[np.bool_],
    ) -> HoldRequest:
        """`request` without its cheap bound: every hold checked against every sensed agent (the
        reference the shortcut is tested against)."""
        j0 = self.grid.aligned(t_ns)
        if len(radii) == 0:
            return self._requests[j0]
        xl = x.tolist()
        vl = v.tolist()
        neighbours = (
            positions.tolist(),
            velocities.tolist(),
            radii.tolist(),
            d_con.tolist(),
            initial.tolist(),
        )
        return self._checked(j0, self.accel_bound(xl, vl, u.tolist()), xl, vl, neighbours)

    def _checked(
        self, j_first: int, accel: float, xl: list[float], vl: list[float], neighbours: tuple[list[Any], ...]
    ) -> HoldRequest:
        """The rule checked per sensed agent for j = ``j_first``..J (``neighbours``: the lists of
        positions, velocities, radii, d_con and the N0(i) flags); what `request` returns."""
        x0, x1, x2 = xl
        v0, v1, v2 = vl
        r = self.radius
        own_d_con = self.d_con
        rho = self.fraction
        speeds = []  # |v_i - v_j| per sensed agent [m/s]
        allowed = []  # rho * its smaller margin [m]
        for (p0, p1, p2), (w0, w1, w2), rj, dj, edge in zip(*neighbours):
            e0, e1, e2 = x0 - p0, x1 - p1, x2 - p2
            dist = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
            margin = dist - r - rj  # collision clearance [m]
            if edge:
                margin = min(margin, min(own_d_con, dj) - dist)  # d_con,ij - ||x_i - x_j|| [m]
            s0, s1, s2 = v0 - w0, v1 - w1, v2 - w2
            speeds.append(math.sqrt(s0 * s0 + s1 * s1 + s2 * s2))
            allowed.append(rho * margin)
        holds = self._holds
        for j in range(j_first, self.grid.halvings + 1):
            tau = holds[j]
            reach = accel * tau * tau
            for speed, room in zip(speeds, allowed):
                if speed * tau + reach > room:
                    break
            else:
                return self._requests[j]
        return self._saturated


def team_hold(grid: HoldGrid, t_ns: int, requests_ns: Sequence[int] | NDArray[np.int64]) -> int:
    """The hold from t_k = ``t_ns`` [ns] for the agents' requests [ns]: the longest aligned grid hold
    T / 2^j (j in [j_align(t_k), J]) not longer than the smallest request; T / 2^J when the smallest
    is shorter (a request off the grid is rounded down to it)."""
    # Python's min over a handful of ints: a numpy reduction costs more than the rest of the rule
    values = requests_ns.tolist() if isinstance(requests_ns, np.ndarray) else requests_ns
    least = int(min(values))
    return grid.hold_ns(max(grid.aligned(t_ns), grid.halvings_of(least)))
