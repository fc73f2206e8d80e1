"""Uncertain second-order agent dynamics of the paper, eq. (1), for the whole team.

    dx_i/dt = v_i,     B_i dv_i/dt + f_i(x_i, v_i, t) + g_i = u_i

with the paper's simulation uncertainty (section IV) ``f_i = alpha_i ||x_i|| sin(w1_i t + w2_i) v_i``.
``alpha_i``, ``w1_i``, ``w2_i`` are known to the simulator only.

State layout: one float array of shape (2, N, 3): ``state[0]`` = positions x [m],
``state[1]`` = velocities v [m/s]; row n is the n-th agent of the parameter arrays.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


class AgentDynamicsSpec(Protocol):
    """What eq. (1) reads of an agent's scenario entry (`scenario.AgentSpec`)."""

    @property
    def inertia(self) -> ArrayLike: ...  # B_i (3, 3) [kg]
    @property
    def gravity(self) -> ArrayLike: ...  # g_i (3,) [N]
    @property
    def alpha(self) -> float: ...
    @property
    def w1(self) -> float: ...  # [rad/s]
    @property
    def w2(self) -> float: ...  # [rad]


@dataclass(frozen=True, eq=False)
class DynamicsParams:
    """Team constants of eq. (1): inertia (N, 3, 3) [kg], gravity (N, 3) [N], uncertainty.

    Read-only arrays; compared by identity (``eq=False``: array fields have no scalar ``==``)."""

    inertia: FloatArray  # B_i, (N, 3, 3) symmetric positive definite [kg]
    gravity: FloatArray  # g_i, (N, 3) [N]
    alpha: FloatArray  # alpha_i, (N,)
    w1: FloatArray  # w_i1, (N,) [rad/s]
    w2: FloatArray  # w_i2, (N,) [rad]
    inertia_inv: FloatArray = field(init=False, repr=False, compare=False)
    # b_i^-1 as (N, 1) when every B_i = b_i I_3 (the paper's case), else None
    scalar_inertia_inv: FloatArray | None = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        inertia = np.array(self.inertia, dtype=float)
        n = inertia.shape[0] if inertia.ndim == 3 else -1
        if inertia.shape != (n, 3, 3) or n < 1:
            raise ValueError(f"DynamicsParams.inertia: need shape (N, 3, 3), got {inertia.shape}")
        for name, shape in (("gravity", (n, 3)), ("alpha", (n,)), ("w1", (n,)), ("w2", (n,))):
            arr = np.array(getattr(self, name), dtype=float)
            if arr.shape != shape or not np.all(np.isfinite(arr)):
                raise ValueError(f"DynamicsParams.{name}: need finite shape {shape}, got {arr.shape}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        for i in range(n):
            b = inertia[i]
            if not np.allclose(b, b.T) or np.linalg.eigvalsh(b).min() <= 0:
                raise ValueError(f"DynamicsParams.inertia[{i}]: must be symmetric positive definite")
        inv = np.linalg.inv(inertia)
        for arr in (inertia, inv):
            arr.setflags(write=False)
        object.__setattr__(self, "inertia", inertia)
        object.__setattr__(self, "inertia_inv", inv)
        diag = np.einsum("nii->ni", inertia)
        scalar = bool(np.all(inertia == diag[:, :1, None] * np.eye(3)))
        object.__setattr__(self, "scalar_inertia_inv", (1.0 / diag[:, :1]) if scalar else None)

    @property
    def num_agents(self) -> int:
        return int(self.inertia.shape[0])

    @classmethod
    def from_agents(cls, agents: Sequence[AgentDynamicsSpec]) -> DynamicsParams:
        """From scenario ``AgentSpec`` objects (fields inertia, gravity, alpha, w1, w2)."""
        return cls(
            inertia=np.array([np.asarray(a.inertia, dtype=float) for a in agents]),
            gravity=np.array([np.asarray(a.gravity, dtype=float) for a in agents]),
            alpha=np.array([float(a.alpha) for a in agents]),
            w1=np.array([float(a.w1) for a in agents]),
            w2=np.array([float(a.w2) for a in agents]),
        )


def uncertainty(t: float, x: FloatArray, v: FloatArray, params: DynamicsParams) -> FloatArray:
    """``f_i = alpha_i ||x_i|| sin(w1_i t + w2_i) v_i`` for all agents, (N, 3) [N]."""
    # f_i = alpha_i ||x_i|| sin(w_i1 t + w_i2) v_i   (section IV)
    scale = params.alpha * np.sqrt(np.einsum("nk,nk->n", x, x)) * np.sin(params.w1 * t + params.w2)
    f: FloatArray = scale[:, None] * v
    return f


def dynamics(t: float, state: FloatArray, u: FloatArray, params: DynamicsParams) -> FloatArray:
    """Time derivative of ``state`` (2, N, 3) under inputs ``u`` (N, 3) [N] at time ``t`` [s]."""
    x = state[0]
    v = state[1]
    # eq. (1): B_i dv_i/dt = u_i - f_i - g_i
    rhs = u - params.gravity - uncertainty(t, x, v, params)
    out = np.empty_like(state)
    out[0] = v
    if params.scalar_inertia_inv is not None:
        np.multiply(rhs, params.scalar_inertia_inv, out=out[1])
    else:
        np.einsum("nij,nj->ni", params.inertia_inv, rhs, out=out[1])
    return out


def team_from_arrays(
    inertia: ArrayLike, gravity: ArrayLike, alpha: ArrayLike, w1: ArrayLike, w2: ArrayLike
) -> DynamicsParams:
    """Build :class:`DynamicsParams`; ``inertia`` may be (N,) scalars (B_i = b_i I_3) or (N, 3, 3)."""
    b = np.asarray(inertia, dtype=float)
    if b.ndim == 1:
        b = b[:, None, None] * np.eye(3)
    return DynamicsParams(
        inertia=b,
        gravity=np.asarray(gravity, dtype=float),
        alpha=np.asarray(alpha, dtype=float),
        w1=np.asarray(w1, dtype=float),
        w2=np.asarray(w2, dtype=float),
    )
