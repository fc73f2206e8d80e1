"""Per-agent decentralized control law u_i(c_i, md_i) of the paper, eq. (3).

Agent i computes its input from its own state, what it senses (every agent within its sensing
radius d_con,i) and its own initial neighbour set N0(i) (what it sensed at t0, see
:func:`initial_neighbours`). Nothing else: no global graph, no other agent's goal or mode.

Sign convention, derived from eq. (3). For an edge m = (m1, m2) (tail m1, head m2), eq. (3) adds to
agent i ``alpha(i, m) * beta'_m * d iota_m / d x_{m1}`` with ``alpha = -mu`` for i = m1 and ``+mu``
for i = m2, where ``beta'_m = d(1/beta_m)/d iota_m``. Since ``d iota/d x_{m2} = -d iota/d x_{m1}``:
- i = m1: ``-mu * beta' * d iota/d x_{m1} = -mu * grad_{x_i}(1/beta(iota))``;
- i = m2: ``+mu * beta' * d iota/d x_{m1} = -mu * beta' * d iota/d x_{m2} = -mu * grad_{x_i}(1/beta)``.
So either way the term is ``-mu * grad_{x_i}(1/beta)`` and the edge orientation does not matter;
the same holds for eta. With ``grad_{x_i} iota = 2 (x_i - x_j)`` and ``grad_{x_i} eta = -2 (x_i - x_j)``
the neighbour part is ``sum_j w_j (x_i - x_j)`` with
``w_j = -2 mu_col beta_col'(iota_j) + 2 mu_con [j in N0(i)] beta_con'(eta_j)``.
``beta' <= 0``, so collision terms push i away from j and connectivity terms pull it back.
Collision terms are needed only for sensed agents: ``beta_col' = 0`` once
``||x_i - x_j|| >= min(d_con,i, d_con,j) <= d_con,i``.

Broken invariants give a non-finite u (consistent with :mod:`ltl_coord_core.control.barrier`): a
touching/overlapping sensed pair (iota <= 0) or an initial edge at/over its limit (eta <= 0) makes
every component of u NaN, which the simulator's monitor reports. An initial neighbour that
is no longer sensed at all cannot be seen by this function; the caller checks it with
:func:`missing_initial_neighbours`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


class AgentControlSpec(Protocol):
    """What the control law reads of an agent's scenario entry (`scenario.AgentSpec`)."""

    @property
    def radius(self) -> float: ...  # r_i [m]
    @property
    def d_con(self) -> float: ...  # d_con,i [m]
    @property
    def gravity(self) -> ArrayLike: ...  # g_i (3,) [N]
    @property
    def fbar_scale(self) -> float: ...  # [1/s per m]


class ControlGains(Protocol):
    """The gains of eq. (3)-(4) (`scenario.Gains`)."""

    @property
    def mu_c(self) -> float: ...  # [N/m]
    @property
    def mu(self) -> float: ...  # [N s/m]
    @property
    def mu_a(self) -> float: ...
    @property
    def mu_con(self) -> float: ...
    @property
    def mu_col(self) -> float: ...
    @property
    def beta_col_bar(self) -> float: ...
    @property
    def beta_con_bar(self) -> float: ...


@dataclass(frozen=True)
class ControlParams:
    """Per-agent constants of eq. (3)-(4) (the paper's gains are per agent / per edge; here per agent).

    ``fbar_i(x_i) = fbar_scale * ||x_i||`` (Assumption 1's known bound; the paper's simulation).
    """

    radius: float  # r_i [m]
    d_con: float  # sensing radius d_con,i [m]
    gravity: tuple[float, float, float]  # g_i [N] (any length-3 sequence; stored as a tuple)
    mu_c: float  # goal gain mu_c,i [N/m]
    mu: float  # damping gain mu_i [N s/m]
    mu_a: float  # adaptation gain mu_a,i
    mu_con: float  # connectivity gain mu_con,m
    mu_col: float  # collision gain mu_col,m
    beta_col_bar: float  # collision barrier plateau
    beta_con_bar: float  # connectivity barrier plateau
    fbar_scale: float = 1.0  # fbar_i(x) = fbar_scale * ||x|| [1/s per m]

    def __post_init__(self) -> None:
        g = np.array(self.gravity, dtype=float)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ValueError(f"ControlParams.gravity: need 3 finite numbers, got {self.gravity!r}")
        object.__setattr__(self, "gravity", (float(g[0]), float(g[1]), float(g[2])))
        for name in (
            "radius",
            "d_con",
            "mu_c",
            "mu",
            "mu_a",
            "mu_con",
            "mu_col",
            "beta_col_bar",
            "beta_con_bar",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"ControlParams.{name}: must be a positive number, got {value!r}")
        if not (math.isfinite(self.fbar_scale) and self.fbar_scale >= 0):
            raise ValueError(f"ControlParams.fbar_scale: must be >= 0, got {self.fbar_scale!r}")

    @classmethod
    def from_spec(cls, agent: AgentControlSpec, gains: ControlGains) -> ControlParams:
        """Build from a scenario ``AgentSpec`` and ``Gains`` (see `AgentControlSpec`, `ControlGains`)."""
        return cls(
            radius=float(agent.radius),
            d_con=float(agent.d_con),
            gravity=tuple(np.asarray(agent.gravity, dtype=float).tolist()),
            mu_c=float(gains.mu_c),
            mu=float(gains.mu),
            mu_a=float(gains.mu_a),
            mu_con=float(gains.mu_con),
            mu_col=float(gains.mu_col),
            beta_col_bar=float(gains.beta_col_bar),
            beta_con_bar=float(gains.beta_con_bar),
            fbar_scale=float(agent.fbar_scale),
        )


def fbar(params: ControlParams, x: FloatArray) -> float:
    """Known uncertainty bound ``fbar_i(x_i) = fbar_scale * ||x_i||`` (Assumption 1)."""
    return params.fbar_scale * math.sqrt(float(x[0]) ** 2 + float(x[1]) ** 2 + float(x[2]) ** 2)


def control_input(
    params: ControlParams,
    x: FloatArray,
    v: FloatArray,
    a_hat: float,
    goal: FloatArray,
    active: bool,
    nb_positions: FloatArray,
    nb_radii: FloatArray,
    nb_d_con: FloatArray,
    nb_initial: NDArray[np.bool_],
    pairs: PairCache | None = None,
) -> FloatArray:
    """Agent i's input ``u_i(c_i, md_i)`` [N], eq. (3), as a new (3,) float array.

    ``x``, ``v``: own position [m] and velocity [m/s], float64 (3,); ``a_hat``: own adaptation
    estimate; ``goal``: c_i (3,) [m]; ``active``: md_i. Sensed neighbours, k >= 0 rows, parallel
    numpy arrays: ``nb_positions`` float64 (k, 3) [m], ``nb_radii`` float64 (k,) [m],
    ``nb_d_con`` float64 (k,) [m], ``nb_initial`` bool (k,) (True iff that neighbour is in N0(i)).
    Returns all-NaN if a sensed pair touches/overlaps (iota <= 0), an initial edge is at/over its
    limit (eta <= 0) or an input is NaN. ``pairs``: a cache of the per-neighbour constants for
    ``params`` (computed afresh without one).
    """
    return control_input_and_barriers(
        params, x, v, a_hat, goal, active, nb_positions, nb_radii, nb_d_con, nb_initial, pairs
    )[0]


# Over 60 lines on purpose: one pass over the sensed agents in plain floats computes u_i of eq. (3)
# and both barrier minima (split, the neighbour loop would run once per quantity).
def control_input_and_barriers(
    params: ControlParams,
    x: FloatArray,
    v: FloatArray,
    a_hat: float,
    goal: FloatArray,
    active: bool,
    nb_positions: FloatArray,
    nb_radii: FloatArray,
    nb_d_con: FloatArray,
    nb_initial: NDArray[np.bool_],
    pairs: PairCache | None = None,
) -> tuple[FloatArray, float, float]:
    """:func:`control_input` plus the smallest ``beta_col`` over the sensed agents and ``beta_con``
    over the sensed N0(i) (the barrier plateaus when there are none; NaN when u is NaN).

    From the same intermediate numbers (see :func:`_pair_constants`): with ``top = [dcol^2,
    dmin2^2]`` and ``den = top - num^2``, ``beta(x) = beta_bar s (2 - s)`` (barrier.py) is exactly
    ``beta_bar den / top`` — collision: ``s (2 - s) = iota (2 dcol - iota) / dcol^2 = (dcol^2 -
    max(eta, 0)^2) / dcol^2``; connectivity: ``eta (2 dmin2 - eta) / dmin2^2 = (dmin2^2 - dist2^2)
    / dmin2^2``.
    """
    x0, x1, x2 = x.tolist()
    v0, v1, v2 = v.tolist()
    g0, g1, g2 = params.gravity
    # damping gain a_hat_i fbar_i(x_i) + mu_i of eq. (3)
    h = a_hat * params.fbar_scale * math.sqrt(x0 * x0 + x1 * x1 + x2 * x2) + params.mu
    u0 = g0 - h * v0
    u1 = g1 - h * v1
    u2 = g2 - h * v2
    if active:
        # -md_i gamma_i(c_i), gamma_i = mu_c,i (x_i - c_i)   (eq. (3))
        c0, c1, c2 = goal.tolist()
        mu_c = params.mu_c
        u0 -= mu_c * (x0 - c0)
        u1 -= mu_c * (x1 - c1)
        u2 -= mu_c * (x2 - c2)
    if len(nb_radii):
        if pairs is None:
            pair = _pair_constants(params, nb_radii, nb_d_con, nb_initial)
        else:
            pair = pairs.get(params, nb_radii, nb_d_con, nb_initial)
        # eq. (3) neighbour terms sum_j w_j (x_i - x_j) (module doc), over the sensed agents only;
        # a handful of them: plain floats, cheaper than a dozen tiny numpy calls
        f0 = f1 = f2 = e0 = e1 = e2 = 0.0
        col = params.beta_col_bar
        con = params.beta_con_bar
        for (y0, y1, y2), (dmin2, top_col, gain_col, top_con, gain_con) in zip(
            nb_positions.tolist(), pair.rows
        ):
            d0 = x0 - y0  # x_i - x_j [m]
            d1 = x1 - y1
            d2 = x2 - y2
            dist2 = d0 * d0 + d1 * d1 + d2 * d2  # ||x_i - x_j||^2 [m^2]
            # collision row: num = max(eta, 0), den = dcol^2 - num^2 > 0 iff iota > 0
            num = dmin2 - dist2
            if num < 0.0:
                num = 0.0
            den = top_col - num * num
            if not den > 0.0:
                return np.full(3, np.nan), math.nan, math.nan
            w = gain_col * num / (den * den)
            f0 += w * d0
            f1 += w * d1
            f2 += w * d2
            # beta_col = beta_bar den / top (see the doc)
            b = params.beta_col_bar * den / top_col
            if b < col:
                col = b
            if top_con is not None:
                # connectivity row (j in N0(i)): num = dist2, den = dmin2^2 - dist2^2 > 0 iff eta > 0
                den = top_con - dist2 * dist2
                if not den > 0.0:
                    return np.full(3, np.nan), math.nan, math.nan
                w = gain_con * dist2 / (den * den)
                e0 += w * d0
                e1 += w * d1
                e2 += w * d2
                b = params.beta_con_bar * den / top_con
                if b < con:
                    con = b
        u0 += f0 + e0
        u1 += f1 + e1
        u2 += f2 + e2
        return np.array((u0, u1, u2)), col, con
    return np.array((u0, u1, u2)), params.beta_col_bar, params.beta_con_bar


_PAIR_CACHE_SIZE = 256


class PairConstants(NamedTuple):
    """Per-neighbour constants of the neighbour terms (see :func:`_pair_constants`)."""

    # one per neighbour: (dmin2, top_col, gain_col, top_con, gain_con); top_con None if not in N0(i)
    rows: list[tuple[float, float, float, float | None, float]]


class PairCache:
    """The per-neighbour constants of one agent's `ControlParams`, by sensed set (r_j, d_con,j, N0(i)).

    They change only when the set of sensed agents does, so the caller keeps one cache per agent;
    bounded (cleared when full). Bound to the first `ControlParams` it serves (``ValueError`` for
    another: the constants depend on the agent's own radius, d_con and gains).
    """

    def __init__(self) -> None:
        self._params: ControlParams | None = None
        self._rows: dict[tuple[bytes, bytes, bytes], PairConstants] = {}

    def get(
        self, params: ControlParams, nb_radii: FloatArray, nb_d_con: FloatArray, nb_initial: NDArray[np.bool_]
    ) -> PairConstants:
        """The constants of these sensed neighbours (:func:`_pair_constants`), cached."""
        if params is not self._params:
            if self._params is not None and params != self._params:
                raise ValueError("PairCache: one cache serves one agent's ControlParams")
            self._params = params
        key = (nb_radii.tobytes(), nb_d_con.tobytes(), nb_initial.tobytes())
        pair = self._rows.get(key)
        if pair is None:
            pair = _pair_constants(params, nb_radii, nb_d_con, nb_initial)
            if len(self._rows) >= _PAIR_CACHE_SIZE:
                self._rows.clear()
            self._rows[key] = pair
        return pair


def _pair_constants(
    params: ControlParams, nb_radii: FloatArray, nb_d_con: FloatArray, nb_initial: NDArray[np.bool_]
) -> PairConstants:
    """Per-neighbour constants (2, k) of the neighbour terms; they depend only on r_j, d_con,j, N0(i).

    With ``dmin2 = d_con_min^2``, ``dcol = d_col_bar``, ``dist2 = ||x_i - x_j||^2``, ``eta = dmin2 -
    dist2`` and the quadratic barrier of barrier.py, ``beta' = d(1/beta)/dx = -(2/bb) d^2 (d - y) /
    (y (2d - y))^2`` with ``y = min(x, d)`` becomes, exactly for every distance:
    - collision (x = iota, d = dcol): ``d - y = max(eta, 0)``, ``y (2d - y) = dcol^2 - max(eta, 0)^2``;
    - connectivity (x = eta, d = dmin2): ``y = eta``, ``d - y = dist2``, ``y (2d - y) = dmin2^2 - dist2^2``.
    So with ``num = [max(eta, 0), dist2]``, ``den = [dcol^2, dmin2^2] - num^2`` (row 1 only for
    N0(i): the connectivity term is 0 outside it) the weights
    ``w = -2 mu_col beta_col' + 2 mu_con beta_con'`` are ``sum_rows(gain * num / den^2)``,
    ``gain = [4 mu_col dcol^2 / bb_col, -4 mu_con dmin2^2 / bb_con]``.
    """
    radii = np.asarray(nb_radii, dtype=float)
    initial = np.asarray(nb_initial, dtype=bool)
    dmin2 = np.square(np.minimum(np.asarray(nb_d_con, dtype=float), params.d_con))
    # d_col_bar = d_con_min^2 - (r_i + r_j)^2 [m^2]
    dcol = dmin2 - np.square(radii + params.radius)
    if not np.all(dcol > 0):
        raise ValueError(
            "control_input: need min(d_con,i, d_con,j) > r_i + r_j for every sensed "
            f"neighbour (agent radius {params.radius}, d_con {params.d_con}, "
            f"neighbour radii {radii.tolist()}, d_con {np.asarray(nb_d_con).tolist()})"
        )
    top_col = dcol * dcol
    gain_col = (4.0 * params.mu_col / params.beta_col_bar) * dcol * dcol
    top_con = dmin2 * dmin2
    gain_con = (-4.0 * params.mu_con / params.beta_con_bar) * dmin2 * dmin2
    return PairConstants(
        [
            (d, tc, gc, tn if keep else None, gn if keep else 0.0)
            for d, tc, gc, tn, gn, keep in zip(
                dmin2.tolist(),
                top_col.tolist(),
                gain_col.tolist(),
                top_con.tolist(),
                gain_con.tolist(),
                initial.tolist(),
            )
        ]
    )


def initial_neighbours(
    x: ArrayLike, d_con: float, nb_ids: Iterable[int], nb_positions: ArrayLike, nb_d_con: ArrayLike
) -> frozenset[int]:
    """N0(i) from agent i's first sensing: ids j with ``||x_i - x_j|| <= min(d_con,i, d_con,j)``.

    ``x`` own position (3,) [m], ``d_con`` own sensing radius [m]; ``nb_ids``, ``nb_positions``
    (k, 3) [m], ``nb_d_con`` (k,) [m] describe the agents sensed at t0.
    """
    ids = [int(j) for j in nb_ids]
    positions = np.asarray(nb_positions, dtype=float).reshape(len(ids), 3)
    d_min = np.minimum(np.asarray(nb_d_con, dtype=float).reshape(len(ids)), d_con)
    dist = np.linalg.norm(positions - np.asarray(x, dtype=float), axis=1)
    # edge set E(x) of section II: ||x_i - x_j|| <= min(d_con,i, d_con,j)
    return frozenset(j for j, keep in zip(ids, dist <= d_min) if keep)


def initial_mask(n0: frozenset[int], nb_ids: Iterable[int]) -> NDArray[np.bool_]:
    """Boolean mask (k,) over the sensed ids: True where the neighbour is in N0(i)."""
    return np.array([int(j) in n0 for j in nb_ids], dtype=bool)


def missing_initial_neighbours(n0: frozenset[int], nb_ids: Iterable[int]) -> frozenset[int]:
    """Initial neighbours not sensed now (a connectivity break the control law cannot see)."""
    return n0 - frozenset(int(j) for j in nb_ids)
