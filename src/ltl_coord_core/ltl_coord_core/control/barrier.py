"""Collision and connectivity barrier functions of the paper (section III-B: beta_col is eq. (2),
beta_con the unnumbered display after it).

Both barriers have the same shape ``beta(x) = theta(x)`` on ``0 <= x < d`` and ``beta(x) = beta_bar``
for ``x >= d``, with ``theta`` a C^1 strictly increasing polynomial, ``theta(0) = 0``,
``theta(d) = beta_bar``. We choose the lowest-degree polynomial that meets the three conditions
``theta(0) = 0``, ``theta(d) = beta_bar``, ``theta'(d) = 0`` (the last one makes the junction C^1)::

    theta(x) = beta_bar * s * (2 - s),   s = x / d
    theta'(x) = 2 * beta_bar * (1 - s) / d          (> 0 on [0, d), = 0 at d)

Why this one: it is the unique quadratic with those conditions (a cubic would need a free
parameter); its slope at 0 is positive (``2 beta_bar / d``), so ``1/beta ~ d / (2 beta_bar x)``
near the constraint: a barrier that blows up (which is all the proof of Theorem 1 needs) with the
mildest growth, which keeps the closed loop less stiff for a fixed-step integrator than e.g.
``3 s^2 - 2 s^3`` (slope 0 at 0, ``1/beta ~ 1/x^2``).

Arguments (one edge m with agents i, j):
- collision: ``iota = ||x_i - x_j||^2 - (r_i + r_j)^2``, ``d = d_col_bar = d_con_min^2 - (r_i + r_j)^2``
- connectivity: ``eta = d_con_min^2 - ||x_i - x_j||^2``, ``d = d_con_min^2``
with ``d_con_min = min(d_con_i, d_con_j)``.

The paper's ``beta'`` in eq. (3) is ``d(1/beta)/dx`` (:func:`inv_beta_slope`)::

    d(1/beta)/dx = -theta'(x) / theta(x)^2 = -2 d^2 (d - x) / (beta_bar * (x (2d - x))^2)   (0 < x < d)
                 = 0                                                                           (x >= d)

Broken invariant (``x <= 0``: contact/overlap, or an initial edge at/over its sensing limit; also
``x = NaN``): :func:`beta` returns 0 at exactly 0 (its defined value) and NaN for ``x < 0``;
:func:`beta_slope` returns NaN for ``x < 0``; :func:`inv_beta` returns ``inf`` at 0 and NaN below;
:func:`inv_beta_slope` returns NaN for every ``x <= 0``. No finite "fine" value is ever returned
outside the domain, so a broken invariant surfaces as a non-finite control input that the
simulator's monitor reports (the monitor also checks clearance and edge lengths directly).
All functions are vectorised over numpy arrays (scalars give 0-d arrays / numpy floats).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def beta(x: ArrayLike, d: ArrayLike, beta_bar: ArrayLike) -> FloatArray:
    """Barrier value ``beta(x)`` in ``[0, beta_bar]`` (NaN for ``x < 0``)."""
    x = np.asarray(x, dtype=np.float64)
    d = np.asarray(d, dtype=np.float64)
    s = np.minimum(x, d) / d
    value = np.asarray(beta_bar, dtype=np.float64) * s * (2.0 - s)
    return np.where(x < 0.0, np.nan, value)


def beta_slope(x: ArrayLike, d: ArrayLike, beta_bar: ArrayLike) -> FloatArray:
    """``d beta / dx``: ``2 beta_bar (1 - x/d) / d`` on ``[0, d)``, 0 beyond (NaN for ``x < 0``)."""
    x = np.asarray(x, dtype=np.float64)
    d = np.asarray(d, dtype=np.float64)
    s = np.minimum(x, d) / d
    slope = 2.0 * np.asarray(beta_bar, dtype=np.float64) * (1.0 - s) / d
    return np.where(x < 0.0, np.nan, slope)


def inv_beta(x: ArrayLike, d: ArrayLike, beta_bar: ArrayLike) -> FloatArray:
    """``1 / beta(x)`` (the terms of the Lyapunov function V): ``inf`` at 0, NaN for ``x < 0``."""
    b = beta(x, d, beta_bar)
    with np.errstate(divide="ignore"):
        return 1.0 / b


def inv_beta_slope(x: ArrayLike, d: ArrayLike, beta_bar: ArrayLike) -> FloatArray:
    """The paper's ``beta' = d(1/beta)/dx`` (<= 0; 0 for ``x >= d``; NaN for ``x <= 0``)."""
    xa = np.asarray(x, dtype=np.float64)
    da = np.asarray(d, dtype=np.float64)
    y: FloatArray = np.where(xa <= 0.0, np.nan, np.minimum(xa, da))
    q = y * (2.0 * da - y)
    # d(1/beta)/dx = -theta'/theta^2 with theta = beta_bar * y (2d - y) / d^2
    return -2.0 * np.square(da) * (da - y) / (np.asarray(beta_bar, dtype=np.float64) * q * q)


def collision_argument(dist2: ArrayLike, radius_sum: ArrayLike) -> FloatArray:
    """``iota = ||x_i - x_j||^2 - (r_i + r_j)^2`` [m^2]."""
    return np.asarray(dist2, dtype=np.float64) - np.square(np.asarray(radius_sum, dtype=np.float64))


def collision_range(d_con_min: ArrayLike, radius_sum: ArrayLike) -> FloatArray:
    """``d_col_bar = d_con_min^2 - (r_i + r_j)^2`` [m^2] (where ``beta_col`` reaches ``beta_bar``)."""
    return np.square(np.asarray(d_con_min, dtype=np.float64)) - np.square(
        np.asarray(radius_sum, dtype=np.float64)
    )


def connectivity_argument(dist2: ArrayLike, d_con_min: ArrayLike) -> FloatArray:
    """``eta = d_con_min^2 - ||x_i - x_j||^2`` [m^2]."""
    return np.square(np.asarray(d_con_min, dtype=np.float64)) - np.asarray(dist2, dtype=np.float64)


def beta_col(
    dist2: ArrayLike, radius_sum: ArrayLike, d_con_min: ArrayLike, beta_bar: ArrayLike
) -> FloatArray:
    """``beta_col(iota)`` for squared centre distances ``dist2`` [m^2]."""
    return beta(collision_argument(dist2, radius_sum), collision_range(d_con_min, radius_sum), beta_bar)


def beta_con(dist2: ArrayLike, d_con_min: ArrayLike, beta_bar: ArrayLike) -> FloatArray:
    """``beta_con(eta)`` for squared centre distances ``dist2`` [m^2]."""
    return beta(connectivity_argument(dist2, d_con_min), np.square(d_con_min), beta_bar)


def pair_barrier_values(
    positions: ArrayLike, radii: ArrayLike, d_con: ArrayLike, pairs: ArrayLike, beta_bar: float, kind: str
) -> FloatArray:
    """``beta_col`` (``kind="col"``) or ``beta_con`` (``kind="con"``) for each pair ``(i, j)``.

    ``positions`` (N, 3) [m], ``radii`` (N,) [m], ``d_con`` (N,) [m], ``pairs`` (M, 2) agent
    indices (rows of the arrays). For logging (trajectory files, plots), not the control hot path.
    """
    positions = np.asarray(positions, dtype=np.float64)
    radii = np.asarray(radii, dtype=np.float64)
    d_con = np.asarray(d_con, dtype=np.float64)
    pairs = np.asarray(pairs, dtype=np.intp).reshape(-1, 2)
    i, j = pairs[:, 0], pairs[:, 1]
    diff = positions[i] - positions[j]
    dist2 = np.einsum("mk,mk->m", diff, diff)
    d_min = np.minimum(d_con[i], d_con[j])
    if kind == "col":
        return beta_col(dist2, radii[i] + radii[j], d_min, beta_bar)
    if kind == "con":
        return beta_con(dist2, d_min, beta_bar)
    raise ValueError(f"pair_barrier_values: kind must be 'col' or 'con', got {kind!r}")
