"""Fixed-step integration of eq. (1) with the control held constant over each control period.

A digital controller applies u_i(k) over [t_k, t_{k+1}) (zero-order hold), so the right-hand side
is smooth within a period and classical RK4 keeps its 4th order there; the period is split into
an integer number of equal RK4 sub-steps (``control_period / integration_step``, validated).
Sub-step times are ``t_k + s * h`` with ``h = control_period / substeps`` (no accumulated drift;
the caller passes t_k). A shorter hold (the agents' adaptive sample times,
`ltl_coord_core.control.sample_time`) is integrated with ``ceil(substeps * hold / control_period)``
equal sub-steps (at least one), so a sub-step is never longer than ``integration_step``.

Rows that brake (`Braked`: their onboard failsafe law, `ltl_coord_core.control.failsafe`) have no
held input: their u is the law's feedback on the current state, evaluated at every RK4 stage of
every sub-step, as an onboard loop running at the sub-step rate would.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ltl_coord_core.sim.dynamics import DynamicsParams, dynamics

FloatArray = NDArray[np.float64]
Observer = Callable[[float, FloatArray], None]
RightHandSide = Callable[[float, FloatArray, FloatArray, DynamicsParams], FloatArray]
_AgentConstants = tuple[float, float, float, float, tuple[float, float, float]]
_Vec = tuple[float, float, float]


class Braked(NamedTuple):
    """The rows whose input is the failsafe law (FS) of `ltl_coord_core.control.failsafe`:
    u = gravity - k_v v - k_p (x - x_hold), per row of `rows`."""

    rows: tuple[int, ...]
    gravity: tuple[_Vec, ...]  # g_hat_i [N]
    k_v: tuple[float, ...]  # [N*s/m]
    k_p: tuple[float, ...]  # [N/m]
    x_hold: tuple[_Vec, ...]  # [m]

    def forces(self, state: FloatArray) -> FloatArray:
        """(len(rows), 3) [N]: the law at ``state`` (2, N, 3)."""
        rows = list(self.rows)
        x = state[0][rows]
        v = state[1][rows]
        # (FS): u_fs = g_hat_i - K_v v_i - K_p (x_i - x_hold)
        out: FloatArray = (
            np.array(self.gravity)
            - np.array(self.k_v)[:, None] * v
            - np.array(self.k_p)[:, None] * (x - np.array(self.x_hold))
        )
        return out

    def apply(self, u: FloatArray, state: FloatArray) -> FloatArray:
        """A copy of ``u`` (N, 3) [N] with the braked rows' law at ``state``."""
        out = u.copy()
        out[list(self.rows)] = self.forces(state)
        return out


def substeps_per_period(control_period: float, integration_step: float) -> int:
    """Number of sub-steps; ``ValueError`` unless ``control_period`` is an integer multiple of the step."""
    if not (math.isfinite(control_period) and control_period > 0):
        raise ValueError(f"control_period must be a positive number [s], got {control_period!r}")
    if not (math.isfinite(integration_step) and integration_step > 0):
        raise ValueError(f"integration_step must be a positive number [s], got {integration_step!r}")
    n = round(control_period / integration_step)
    if n < 1 or abs(n * integration_step - control_period) > 1e-9 * control_period:
        raise ValueError(
            f"control_period {control_period!r} s must be an integer multiple of "
            f"integration_step {integration_step!r} s"
        )
    return int(n)


def rk4_step(
    t: float,
    state: FloatArray,
    u: FloatArray,
    h: float,
    params: DynamicsParams,
    rhs: RightHandSide = dynamics,
) -> FloatArray:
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

    def __init__(
        self,
        params: DynamicsParams,
        control_period: float,
        integration_step: float,
        rhs: RightHandSide = dynamics,
    ) -> None:
        self.params = params
        self.control_period = float(control_period)
        self.substeps = substeps_per_period(self.control_period, float(integration_step))
        self.step = self.control_period / self.substeps  # h [s]
        self._rhs = rhs
        # the fast path's per-agent floats (b_i^-1, alpha_i b_i^-1, w1_i, w2_i, g_i): only for
        # eq. (1) itself with B_i = b_i I_3; anything else takes the reference `rk4_step`
        binv = params.scalar_inertia_inv
        self._agents: list[_AgentConstants] | None = None
        if rhs is dynamics and binv is not None:
            self._agents = [
                (b, a * b, w1, w2, (g[0], g[1], g[2]))
                for b, a, w1, w2, g in zip(
                    binv[:, 0].tolist(),
                    params.alpha.tolist(),
                    params.w1.tolist(),
                    params.w2.tolist(),
                    params.gravity.tolist(),
                )
            ]

    def substeps_for(self, hold: float) -> int:
        """Sub-steps of a hold [s]: ``substeps`` for the control period, else the fewest (>= 1)
        that keep every sub-step within ``integration_step``."""
        if hold == self.control_period:
            return self.substeps
        return max(1, math.ceil(hold / self.step - 1e-9))

    def advance(
        self,
        t0: float,
        state: FloatArray,
        u: FloatArray,
        observer: Observer | None = None,
        hold: float | None = None,
        braked: Braked | None = None,
    ) -> FloatArray:
        """State (2, N, 3) at ``t0 + hold`` from ``state`` at ``t0`` under held ``u`` (N, 3).

        ``hold`` [s] defaults to ``control_period``. ``observer(t, state)`` (e.g. the invariant
        monitor) is called after every sub-step with its end time and state (do not keep a
        reference to ``state`` without copying it). ``braked``: rows whose input is their failsafe
        law on the current state (their rows of ``u`` are ignored).
        """
        if hold is None or hold == self.control_period:
            n_sub, h = self.substeps, self.step
        else:
            if not (math.isfinite(hold) and hold > 0):
                raise ValueError(f"hold must be a positive number [s], got {hold!r}")
            n_sub = self.substeps_for(hold)
            h = hold / n_sub
        if braked is not None and not braked.rows:
            braked = None
        if self._agents is not None:
            return self._advance_eq1_scalar(t0, state, u, observer, h, n_sub, braked)
        params = self.params
        rhs = self._rhs
        if braked is not None:
            inner = rhs
            law = braked

            def rhs(t: float, s: FloatArray, u_held: FloatArray, p: DynamicsParams) -> FloatArray:
                return inner(t, s, law.apply(u_held, s), p)

        for s in range(n_sub):
            t = t0 + s * h
            state = rk4_step(t, state, u, h, params, rhs)
            if observer is not None:
                observer(t0 + (s + 1) * h, state)
        return state

    def _advance_eq1_scalar(
        self,
        t0: float,
        state: FloatArray,
        u: FloatArray,
        observer: Observer | None,
        h: float,
        n_sub: int,
        braked: Braked | None = None,
    ) -> FloatArray:
        """The fast path: :func:`rk4_step` on :func:`dynamics` for B_i = b_i I_3, agent by agent on
        plain floats (a handful of agents: a few hundred float operations are cheaper than ~60 tiny
        numpy calls). A test holds it to the reference within rounding.

        ``dv/dt = c - s(t) ||x|| v`` with ``c = b^-1 (u - g)`` constant over the period and
        ``s(t) = alpha sin(w1 t + w2) b^-1``. Classical RK4 on (x, v), stage by stage:
        ``v2 = v + h/2 a1``, ``v3 = v + h/2 a2``, ``v4 = v + h a3``, ``x2 = x + h/2 v``,
        ``x3 = x + h/2 v2``, ``x4 = x + h v3``; ``x+ = x + h/6 (v + 2 v2 + 2 v3 + v4)``,
        ``v+ = v + h/6 (a1 + 2 a2 + 2 a3 + a4)``.
        """
        assert self._agents is not None
        half = 0.5 * h
        sixth = h / 6.0
        xs, vs = state.tolist()
        us = u.tolist()
        laws = (
            {}
            if braked is None
            else {
                r: (g, kv, kp, xh)
                for r, g, kv, kp, xh in zip(
                    braked.rows, braked.gravity, braked.k_v, braked.k_p, braked.x_hold
                )
            }
        )
        for sub in range(n_sub):
            t = t0 + sub * h
            new_x = []
            new_v = []
            for row, (
                (x0, x1, x2),
                (v0, v1, v2),
                (u0, u1, u2),
                (binv, a_s, w1, w2, (g0, g1, g2)),
            ) in enumerate(zip(xs, vs, us, self._agents)):
                if laws and row in laws:
                    xb, vb = _rk4_braked(
                        t, h, (x0, x1, x2), (v0, v1, v2), (binv, a_s, w1, w2, (g0, g1, g2)), laws[row]
                    )
                    new_x.append(xb)
                    new_v.append(vb)
                    continue
                # c = B^-1 (u - g), constant over the period
                c0 = (u0 - g0) * binv
                c1 = (u1 - g1) * binv
                c2 = (u2 - g2) * binv
                # s(t) = alpha sin(w1 t + w2) b^-1 at the 3 stage times t, t + h/2, t + h
                s1 = a_s * math.sin(w1 * t + w2)
                s2 = a_s * math.sin(w1 * (t + half) + w2)
                s3 = a_s * math.sin(w1 * (t + h) + w2)
                # eq. (1), stage 1: dv/dt = c - s(t) ||x|| v
                k = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2) * s1
                a10, a11, a12 = c0 - k * v0, c1 - k * v1, c2 - k * v2
                # stage 2 at (x + h/2 v, v2 = v + h/2 a1)
                p0, p1, p2 = v0 + half * a10, v1 + half * a11, v2 + half * a12
                y0, y1, y2 = x0 + half * v0, x1 + half * v1, x2 + half * v2
                k = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2) * s2
                a20, a21, a22 = c0 - k * p0, c1 - k * p1, c2 - k * p2
                # stage 3 at (x + h/2 v2, v3 = v + h/2 a2)
                q0, q1, q2 = v0 + half * a20, v1 + half * a21, v2 + half * a22
                y0, y1, y2 = x0 + half * p0, x1 + half * p1, x2 + half * p2
                k = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2) * s2
                a30, a31, a32 = c0 - k * q0, c1 - k * q1, c2 - k * q2
                # stage 4 at (x + h v3, v4 = v + h a3)
                r0, r1, r2 = v0 + h * a30, v1 + h * a31, v2 + h * a32
                y0, y1, y2 = x0 + h * q0, x1 + h * q1, x2 + h * q2
                k = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2) * s3
                a40, a41, a42 = c0 - k * r0, c1 - k * r1, c2 - k * r2
                # RK4: y + h/6 (k1 + 2 k2 + 2 k3 + k4), k = (v, a)
                new_x.append(
                    (
                        x0 + sixth * (v0 + 2.0 * (p0 + q0) + r0),
                        x1 + sixth * (v1 + 2.0 * (p1 + q1) + r1),
                        x2 + sixth * (v2 + 2.0 * (p2 + q2) + r2),
                    )
                )
                new_v.append(
                    (
                        v0 + sixth * (a10 + 2.0 * (a20 + a30) + a40),
                        v1 + sixth * (a11 + 2.0 * (a21 + a31) + a41),
                        v2 + sixth * (a12 + 2.0 * (a22 + a32) + a42),
                    )
                )
            xs = new_x
            vs = new_v
            if observer is not None or sub == n_sub - 1:
                state = np.array((xs, vs))
                if observer is not None:
                    observer(t0 + (sub + 1) * h, state)
        return state


def _rk4_braked(
    t: float,
    h: float,
    x: _Vec,
    v: _Vec,
    agent: _AgentConstants,
    law: tuple[_Vec, float, float, _Vec],
) -> tuple[_Vec, _Vec]:
    """One RK4 sub-step of eq. (1) for a row whose input is its failsafe law (FS) on the stage's
    own state: ``dv/dt = b^-1 (g_hat - K_v v - K_p (x - x_hold) - g) - s(t) ||x|| v``."""
    binv, a_s, w1, w2, g = agent
    gh, kv, kp, xh = law

    def accel(tt: float, y: _Vec, p: _Vec) -> _Vec:
        k = math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2]) * a_s * math.sin(w1 * tt + w2)
        # eq. (1) with (FS): B dv/dt = u_fs - f - g, u_fs = g_hat - K_v v - K_p (x - x_hold)
        return (
            (gh[0] - kv * p[0] - kp * (y[0] - xh[0]) - g[0]) * binv - k * p[0],
            (gh[1] - kv * p[1] - kp * (y[1] - xh[1]) - g[1]) * binv - k * p[1],
            (gh[2] - kv * p[2] - kp * (y[2] - xh[2]) - g[2]) * binv - k * p[2],
        )

    def ax(y: _Vec, c: float, d: _Vec) -> _Vec:
        return (y[0] + c * d[0], y[1] + c * d[1], y[2] + c * d[2])

    half = 0.5 * h
    a1 = accel(t, x, v)
    x2, v2 = ax(x, half, v), ax(v, half, a1)
    a2 = accel(t + half, x2, v2)
    x3, v3 = ax(x, half, v2), ax(v, half, a2)
    a3 = accel(t + half, x3, v3)
    x4, v4 = ax(x, h, v3), ax(v, h, a3)
    a4 = accel(t + h, x4, v4)
    sixth = h / 6.0
    # RK4: y + h/6 (k1 + 2 k2 + 2 k3 + k4), k = (v, a)
    xn = tuple(x[i] + sixth * (v[i] + 2.0 * (v2[i] + v3[i]) + v4[i]) for i in range(3))
    vn = tuple(v[i] + sixth * (a1[i] + 2.0 * (a2[i] + a3[i]) + a4[i]) for i in range(3))
    return (xn[0], xn[1], xn[2]), (vn[0], vn[1], vn[2])
