"""Adaptation law of the paper, eq. (4): ``d a_hat_i/dt = mu_a,i fbar_i(x_i) ||v_i||^2``.

Discretisation: a_hat_i is the controller's state, updated once per control period T from the state
sampled at t_k (the same numbers in the in-process and the distributed run)::

    a_hat_i(t_{k+1}) = a_hat_i(t_k) + T * mu_a,i * fbar_i(x_i(t_k)) * ||v_i(t_k)||^2

i.e. explicit Euler with the sampled state — exact for the rate held constant over the period
(a zero-order hold of the rate, like the zero-order hold of u_i). The rate is >= 0, so a_hat_i is
non-decreasing, as in continuous time. u_i(k) uses a_hat_i(t_k), i.e. the value before this update.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

Vector = Sequence[float] | NDArray[np.float64]
"""A 3-vector: a list or tuple of floats, or a (3,) float array."""


def adaptation_rate(mu_a: float, fbar_scale: float, x: Vector, v: Vector) -> float:
    """``mu_a fbar(x) ||v||^2`` with ``fbar(x) = fbar_scale * ||x||`` (eq. (4))."""
    x0, x1, x2 = float(x[0]), float(x[1]), float(x[2])
    v0, v1, v2 = float(v[0]), float(v[1]), float(v[2])
    # eq. (4): mu_a,i fbar_i(x_i) ||v_i||^2
    return mu_a * fbar_scale * math.sqrt(x0 * x0 + x1 * x1 + x2 * x2) * (v0 * v0 + v1 * v1 + v2 * v2)


def adapt(a_hat: float, mu_a: float, fbar_scale: float, x: Vector, v: Vector, period: float) -> float:
    """``a_hat`` after one control period ``period`` [s] from the sampled ``x`` [m], ``v`` [m/s]."""
    return a_hat + period * adaptation_rate(mu_a, fbar_scale, x, v)
