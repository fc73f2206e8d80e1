"""Fixed-step integration of eq. (1) with the control held constant over each control period.

A digital controller applies u_i(k) over [t_k, t_{k+1}) (zero-order hold), so the right-hand side
is smooth within a period and classical RK4 keeps its 4th order there; the period is split into
an integer number of equal RK4 sub-steps (``control_period / integration_step``, validated).
Sub-step times are ``t_k + s * h`` with ``h = control_period / substeps`` (no accumulated drift;
the caller passes ``t_k = k * control_period``).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from ltl_coord_sim.dynamics import DynamicsParams, dynamics

FloatArray = NDArray[np.float64]
Observer = Callable[[float, FloatArray], None]
RightHandSide = Callable[[float, FloatArray, FloatArray, DynamicsParams], FloatArray]


def substeps_per_period(control_period: float, integration_step: float) -> int:
    """Number of sub-steps; ``ValueError`` unless ``control_period`` is an integer multiple of the step."""
    if not (math.isfinite(control_period) and control_period > 0):
        raise ValueError(f"control_period must be a positive number [s], got {control_period!r}")
    if not (math.isfinite(integration_step) and integration_step > 0):
        raise ValueError(f"integration_step must be a positive number [s], got {integration_step!r}")
    n = round(control_period / integration_step)
    if n < 1 or abs(n * integration_step - control_period) > 1e-9 * control_period:
        raise ValueError(f"control_period {control_period!r} s must be an integer multiple of "
                         f"integration_step {integration_step!r} s")
    return int(n)


def rk4_step(t: float, state: FloatArray, u: FloatArray, h: float, params: DynamicsParams,
             rhs: RightHandSide = dynamics) -> FloatArray:
    """One classical RK4 step of ``d state/dt = rhs(t, state, u, params)`` with ``u`` held."""
    half = 0.5 * h
    k1 = rhs(t, state, u, params)
    k2 = rhs(t + half, state + half * k1, u, params)
    k3 = rhs(t + half, state + half * k2, u, params)
    k4 = rhs(t + h, state + h * k3, u, params)
    # RK4: y + h/6 (k1 + 2 k2 + 2 k3 + k4)
    k2 += k3
    k1 += k4
    k1 += 2.0 * k2
    k1 *= h / 6.0
    k1 += state
    return k1


class HeldInputIntegrator:
    """Advances the team state over one control period with u held constant (RK4 sub-steps)."""

    def __init__(self, params: DynamicsParams, control_period: float, integration_step: float,
                 rhs: RightHandSide = dynamics) -> None:
        self.params = params
        self.control_period = float(control_period)
        self.substeps = substeps_per_period(self.control_period, float(integration_step))
        self.step = self.control_period / self.substeps  # h [s]
        self._rhs = rhs

    def advance(self, t0: float, state: FloatArray, u: FloatArray,
                observer: Observer | None = None) -> FloatArray:
        """State (2, N, 3) at ``t0 + control_period`` from ``state`` at ``t0`` under held ``u`` (N, 3).

        ``observer(t, state)`` (e.g. the invariant monitor) is called after every sub-step with its
        end time and state (do not keep a reference to ``state`` without copying it).
        """
        h = self.step
        params = self.params
        rhs = self._rhs
        for s in range(self.substeps):
            t = t0 + s * h
            state = rk4_step(t, state, u, h, params, rhs)
            if observer is not None:
                observer(t0 + (s + 1) * h, state)
        return state
