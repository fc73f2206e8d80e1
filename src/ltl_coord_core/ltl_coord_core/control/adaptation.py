"""Adaptation law: the paper's eq. (4) and the bounded (projection) law that keeps a_hat_i in bounds.

The paper's law, eq. (4): ``d a_hat_i/dt = y_i := mu_a,i fbar_i(x_i) ||v_i||^2``. Discretisation:
a_hat_i is the controller's state, updated once per sample from the state sampled at t_k (the same
numbers in the in-process and the distributed run)::

    a_hat_i(t_{k+1}) = a_hat_i(t_k) + T_k * y_i(t_k)

i.e. explicit Euler with the sampled state — exact for the rate held constant over the interval
(a zero-order hold of the rate, like the zero-order hold of u_i). The rate is >= 0, so a_hat_i is
non-decreasing, as in continuous time. u_i(k) uses a_hat_i(t_k), i.e. the value before this update.

Why a bound. Eq. (4) has no term that ever lowers a_hat_i, so over an infinite task it drifts
upward without bound (parameter drift). The paper's proof is for the continuous loop; with u_i
held over T the damping term ``-(a_hat_i fbar_i + mu_i) v_i`` of eq. (3) is a stable discrete
damper only while ``(a_hat_i fbar_i + mu_i) T / b_i < 2`` (b_i the smallest eigenvalue of B_i),
so an unbounded a_hat_i eventually destabilises the sampled loop.

The projection law (Pomet & Praly's continuous projection, one-sided because y_i >= 0). Bounds
``a_low = a_hat_i(t0)`` and ``a_bar_i`` (a known upper bound on the unknown a_i of Assumption 1
plus a margin), a boundary layer of width ``delta_i = LAYER (a_bar_i - a_low)`` below a_bar_i and
its inner edge ``a_in = a_bar_i - delta_i``::

    d a_hat_i/dt = Proj(a_hat_i, y_i) := (1 - c(a_hat_i)) y_i,
    c(a) = min(1, max(0, (a - a_in) / delta_i))          (0 below a_in, 1 at a_bar_i)

It equals eq. (4) while a_hat_i <= a_in; in the layer the rate fades linearly to 0 at a_bar_i. c
is Lipschitz, so Proj is Lipschitz in a_hat_i and y_i, a_hat_i(t) stays continuous and u_i of
eq. (3) stays Lipschitz. Because Proj >= 0, a_hat_i never goes below a_low; because the rate is 0
at a_bar_i, it never goes above a_bar_i.

Lyapunov argument (the paper's proof of its Theorem, with V's adaptation term). The paper's V
holds, per agent, ``V_a,i = a~_i^2 / (2 mu_a,i)`` with ``a~_i = a_hat_i - a_i``; with eq. (4) its
derivative ``a~_i fbar_i ||v_i||^2`` cancels the uncertainty terms and V' <= -sum mu_i ||v_i||^2.
With Proj in place of y_i::

    d V_a,i/dt = a~_i Proj(a_hat_i, y_i) / mu_a,i
               = a~_i fbar_i ||v_i||^2  -  c(a_hat_i) a~_i y_i / mu_a,i

The first term is the paper's (it cancels as in the paper). The second, the projection's, is
``-c(a_hat_i) (a_hat_i - a_i) fbar_i ||v_i||^2``: c > 0 only where a_hat_i > a_in, and while a_i
<= a_in (a_i inside the bounds: the loader demands a_bar_i with a_in above the scenario's own
uncertainty bound) a_hat_i - a_i >= 0 there; c >= 0 and fbar_i ||v_i||^2 >= 0. So the term is
<= 0 and V' <= -sum mu_i ||v_i||^2 still: every conclusion of the paper's proof (collision
avoidance, connectivity, bounded signals, convergence) carries over, with a_hat_i now in
[a_low, a_bar_i] by construction. `projection_term` computes that second term.

Discretisation of the projection law: with y_i held over the interval (as above), the ODE
``da/dt = (1 - c(a)) y`` has a closed-form solution, used exactly (`adapt_projected`): while the
paper's step ``a + T_k y`` stays <= a_in it is that very step (the same float operations, so a
run whose estimate never enters the layer is bit-identical to the paper's law); otherwise a_hat
enters the layer (or is in it) where ``da/dt = y (a_bar - a) / delta``, so::

    a_hat(t_{k+1}) = a_bar - (a_bar - max(a, a_in)) exp(-(T_k y - max(0, a_in - a)) / delta)

which lies in [a, a_bar] for any y >= 0 (also y = inf), and whose derivative in a and y is
continuous at the layer's edge.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Vector = Sequence[float] | NDArray[np.float64]
"""A 3-vector: a list or tuple of floats, or a (3,) float array."""

LAYER = 0.1
"""Width of the projection's boundary layer as a fraction of ``a_bar - a_low``."""


def adaptation_rate(mu_a: float, fbar_scale: float, x: Vector, v: Vector) -> float:
    """``mu_a fbar(x) ||v||^2`` with ``fbar(x) = fbar_scale * ||x||`` (eq. (4))."""
    x0, x1, x2 = float(x[0]), float(x[1]), float(x[2])
    v0, v1, v2 = float(v[0]), float(v[1]), float(v[2])
    # eq. (4): mu_a,i fbar_i(x_i) ||v_i||^2
    return mu_a * fbar_scale * math.sqrt(x0 * x0 + x1 * x1 + x2 * x2) * (v0 * v0 + v1 * v1 + v2 * v2)


def adapt(a_hat: float, mu_a: float, fbar_scale: float, x: Vector, v: Vector, period: float) -> float:
    """``a_hat`` after one control period ``period`` [s] from the sampled ``x`` [m], ``v`` [m/s]
    under the paper's eq. (4)."""
    return a_hat + period * adaptation_rate(mu_a, fbar_scale, x, v)


@dataclass(frozen=True)
class ProjectionBounds:
    """The bounds of the projection law: a_hat in [low, bar], boundary layer [inner, bar]."""

    low: float  # a_low = a_hat_i(t0)
    bar: float  # a_bar_i

    def __post_init__(self) -> None:
        if not (math.isfinite(self.low) and math.isfinite(self.bar) and 0.0 <= self.low < self.bar):
            raise ValueError(f"ProjectionBounds: need 0 <= low < bar, finite, got {self.low!r}, {self.bar!r}")

    @property
    def delta(self) -> float:
        """Width of the boundary layer, ``LAYER (bar - low)``."""
        return LAYER * (self.bar - self.low)

    @property
    def inner(self) -> float:
        """``a_in = bar - delta``: below it the projection law is eq. (4)."""
        return self.bar - self.delta


def fade(bounds: ProjectionBounds, a_hat: float) -> float:
    """``c(a_hat)`` of the module doc: 0 below the layer, 1 at (and above) a_bar."""
    return min(1.0, max(0.0, (a_hat - bounds.inner) / bounds.delta))


def projected_rate(bounds: ProjectionBounds, a_hat: float, rate: float) -> float:
    """``Proj(a_hat, y) = (1 - c(a_hat)) y`` for the paper's rate ``y >= 0`` (module doc)."""
    return (1.0 - fade(bounds, a_hat)) * rate


def projection_term(bounds: ProjectionBounds, a_hat: float, a_true: float, rate: float, mu_a: float) -> float:
    """What the projection adds to the Lyapunov derivative: ``a~ (Proj(a_hat, y) - y) / mu_a``
    with ``a~ = a_hat - a_true`` (module doc; <= 0 while ``a_true <= bounds.inner``)."""
    return (a_hat - a_true) * (projected_rate(bounds, a_hat, rate) - rate) / mu_a


def adapt_projected(bounds: ProjectionBounds, a_hat: float, rate: float, period: float) -> float:
    """``a_hat`` after ``period`` [s] under the projection law with the rate ``rate >= 0`` held
    (the exact solution of the module doc)."""
    # eq. (4) step: the projection law's own while it stays below the boundary layer
    step = a_hat + period * rate
    inner = bounds.inner
    if step <= inner:
        return step
    bar = bounds.bar
    delta = bar - inner
    start = a_hat if a_hat > inner else inner
    # time spent in the layer times the rate: T y less what it took to reach the layer
    excess = period * rate - (inner - a_hat if a_hat < inner else 0.0)
    # projected eq. (4) in the layer, da/dt = y (a_bar - a) / delta, solved over the held rate
    return min(bar, bar - (bar - start) * math.exp(-excess / delta))


@dataclass(frozen=True)
class AdaptationLaw:
    """One agent's adaptation law: eq. (4) (`bounds` None) or the projection law in `bounds`."""

    mu_a: float  # mu_a,i
    fbar_scale: float  # fbar_i(x) = fbar_scale * ||x||
    bounds: ProjectionBounds | None = None

    def step(self, a_hat: float, x: Vector, v: Vector, period: float) -> float:
        """``a_hat`` after one sample interval ``period`` [s] from the sampled ``x`` [m], ``v`` [m/s]."""
        if self.bounds is None:
            return adapt(a_hat, self.mu_a, self.fbar_scale, x, v, period)
        return adapt_projected(self.bounds, a_hat, adaptation_rate(self.mu_a, self.fbar_scale, x, v), period)
