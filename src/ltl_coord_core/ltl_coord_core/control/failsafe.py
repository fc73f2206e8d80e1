"""The failsafe law of an agent's onboard controller: what a robot does when offboard commands stop.

A real robot keeps itself safe when its commands stop coming (a multirotor's hold/hover, a ground
robot's brake). With every u_i(k) agent i sends the parameters of a local feedback on its own state
only (`FailsafeLaw`), hold position against its own gravity model with damping:

    u_fs = g_hat_i - K_v v_i - K_p (x_i - x_hold)                                        (FS)

x_hold = where the robot is when the law engages. The simulator (standing for the robots) applies
(FS) to a row whose held command is older than `held_age_max` [s] sim, or at once for a command
that asks for it (`brake`: the agent's watchdog), on every RK4 sub-step to the current state,
exactly as an onboard loop would (`ltl_coord_core.sim.integrator`), and counts it.

Gains (`design`, from the agent's own model: B_i, g_i and the uncertainty bound |alpha_i|). With
g_hat_i = g_i, eq. (1) under (FS) is B_i dv/dt = -K_v v - K_p e - f_i with e = x_i - x_hold and
|f_i| <= |alpha_i| ||x_i|| |v_i|. The energy

    E = 1/2 v^T B_i v + 1/2 K_p |e|^2,     dE/dt = -K_v |v|^2 - v^T f_i <= -(K_v - |alpha_i| ||x_i||) |v|^2

does not grow while K_v > |alpha_i| ||x_i||. At engagement e = 0, so for all later t

    1/2 K_p |e|^2 <= E(0) <= 1/2 lambda_max(B_i) V^2   =>   |e| <= D = V sqrt(lambda_max(B_i) / K_p)

and |v| <= V sqrt(lambda_max / lambda_min): the braked robot stays within its stated stopping
distance D of x_hold. V bounds its speed at engagement: the command of t_k is held at most
tau = held_age_max + T before the law engages, so |v| <= V = |v_i(t_k)| + A_i tau with A_i the
bound on its acceleration under the held u_i(k) (`sample_time.SampleTimeRule.accel_bound`). On
the way |x_i| <= R = |x_i(t_k)| + V tau + D, so K_v = 2 sqrt(K_p lambda_max) + |alpha_i| R keeps
dE/dt <= -2 sqrt(K_p lambda_max) |v|^2 < 0 while it moves: E decays, and with K_p > 0 the only
rest point is x_hold (LaSalle): the speed decays to 0 and the robot holds at x_hold. The damping
ratio is at least 1 in every direction of B_i (no overshoot beyond the bound).

D is chosen as `STOP_FRACTION` of the agent's smallest margin at t_k (clearance to a sensed agent,
or d_con - distance to an initial neighbour; the radius r_i when nothing is sensed), so that two
braked neighbours use at most half of their margin, at least `MIN_STOP_DISTANCE`. K_p follows
(K_p = lambda_max V^2 / D^2, at least lambda_max `MIN_RATE`^2 so a robot at rest still holds its
place). The onboard loop is simulated by RK4 sub-steps of h (the scenario's integration step):
the fastest mode, about K_v / lambda_min, is kept below 1 / h (`STIFFNESS`), and when that caps K_p
the stated D is the larger one the capped gains give (an honest statement, not the target).

Why a braked agent keeps collision-freeness and the initial edges while the others still run
eq. (3): to them it is a neighbour that moves at most D from x_hold, at a speed that decays. Their
barrier terms (beta_col, beta_con of eq. (3)) see its true position at every sample; the braked
agent only moves less than the slowest neighbour they already handle (it never pushes towards
them: its own motion is bounded by D, at most a quarter of the margin it had). So an unbraked
agent keeps its clearance to it as to any slow neighbour; and the braked agent itself cannot close
more than D of a margin that was 4 D, nor of an initial edge's d_con margin. This is an estimate
of the sampled loop, not a proof: between the command's t_k and the engagement the margin may
shrink by the motion of both sides (bounded by the sample-time rule for one hold, not for tau),
and an active agent that stalls stops driving its goal, so the team's progress pauses (its mode
stays active in the simulator's record: the hand-over of Algorithm 1 waits for its next goal event)
until it answers again. When every agent stalls together, each one stays within its D_i of its
x_hold: a pair keeps a clearance of at least m - D_i - D_j >= m / 2 and an initial edge at least
half its d_con margin. `ltl-coord bench stalls` measures the smallest clearance and the largest
edge ratio under random stalls, with this law and with the former zero-force rule.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

STOP_FRACTION = 0.25  # [1] share of the agent's smallest margin its stopping distance may use
MIN_STOP_DISTANCE = 1e-3  # [m] the target stopping distance is never asked below this
MIN_RATE = 2.0  # [rad/s] at least this stiffness sqrt(K_p / lambda_max): a robot at rest holds its place
STIFFNESS = 1.0  # [1] K_v / lambda_min times the onboard loop's step h stays below this


class FailsafeLaw(NamedTuple):
    """The parameters of (FS) of the module doc, carried by every command."""

    gravity: tuple[float, float, float]  # g_hat_i [N]
    k_v: float  # K_v [N*s/m]
    k_p: float  # K_p [N/m]
    stop_distance: float  # D: the braked robot stays within this of x_hold [m]

    @property
    def is_zero(self) -> bool:
        """The passive zero-force command (no failsafe: the former rule)."""
        return self.k_v == 0.0 and self.k_p == 0.0 and self.gravity == (0.0, 0.0, 0.0)


ZERO_LAW = FailsafeLaw((0.0, 0.0, 0.0), 0.0, 0.0, 0.0)


def force(law: FailsafeLaw, x_hold: ArrayLike, x: ArrayLike, v: ArrayLike) -> FloatArray:
    """u_fs (3,) [N] of (FS) for the robot at ``x`` [m] with velocity ``v`` [m/s], holding ``x_hold`` [m]."""
    g = np.asarray(law.gravity, dtype=float)
    # (FS): u_fs = g_hat_i - K_v v_i - K_p (x_i - x_hold)
    out: FloatArray = (
        g
        - law.k_v * np.asarray(v, dtype=float)
        - law.k_p * (np.asarray(x, dtype=float) - np.asarray(x_hold, dtype=float))
    )
    return out


class FailsafeDesign:
    """One agent's gain choice of the module doc: its model (B_i, g_i, |alpha_i|), the hold bound
    `held_age_max` [s] sim, its control period T [s] and the onboard loop's step h [s]."""

    def __init__(
        self,
        inertia: ArrayLike,
        gravity: ArrayLike,
        alpha: float,
        held_age_max: float,
        period: float,
        loop_step: float,
    ) -> None:
        b = np.asarray(inertia, dtype=float)
        eig = np.linalg.eigvalsh(b)
        if b.shape != (3, 3) or eig[0] <= 0:
            raise ValueError("FailsafeDesign: inertia must be a symmetric positive definite 3x3 matrix")
        if not (held_age_max >= 0 and period > 0 and loop_step > 0):
            raise ValueError("FailsafeDesign: need held_age_max >= 0, period > 0 and loop_step > 0")
        g = np.asarray(gravity, dtype=float)
        self.lam_min = float(eig[0])  # [kg]
        self.lam_max = float(eig[-1])  # [kg]
        self.gravity = (float(g[0]), float(g[1]), float(g[2]))  # g_i [N]
        self.alpha = abs(float(alpha))  # |alpha_i| [1/s]
        self.tau = float(held_age_max) + float(period)  # [s] longest a command is held before (FS)
        # the fastest mode K_v / lambda_min stays within STIFFNESS / h [N*s/m]
        self.k_v_max = STIFFNESS * self.lam_min / float(loop_step)

    def law(self, x: FloatArray, v: FloatArray, accel_bound: float, margin: float) -> FailsafeLaw:
        """The law sent with the command of t_k: own ``x`` [m], ``v`` [m/s], the bound A_i
        [m/s^2] under the held u_i(k) and the smallest ``margin`` [m] (inf: nothing sensed)."""
        lam = self.lam_max
        v0, v1, v2 = np.asarray(v, dtype=float).tolist()
        x0, x1, x2 = np.asarray(x, dtype=float).tolist()
        speed = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        # V: the speed bound at engagement, |v(t_k)| + A_i tau [m/s]
        v_bound = speed + accel_bound * self.tau
        target = max(STOP_FRACTION * margin, MIN_STOP_DISTANCE) if math.isfinite(margin) else math.inf
        # K_p = lambda_max V^2 / D^2 (module doc), at least lambda_max MIN_RATE^2 [N/m]
        k_p = max(lam * (v_bound / target) ** 2 if math.isfinite(target) else 0.0, lam * MIN_RATE**2)
        reach = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2) + v_bound * self.tau  # [m] |x| at engagement, bound
        k_v = self._damping(k_p, reach, v_bound)
        if k_v > self.k_v_max:
            # the loop cannot be that stiff: the largest K_p whose K_v fits, found by bisection
            # (K_v grows with K_p); a K_v above the cap at the floor K_p keeps the floor
            lo, hi = lam * MIN_RATE**2, k_p
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                if self._damping(mid, reach, v_bound) > self.k_v_max:
                    hi = mid
                else:
                    lo = mid
            k_p = lo
            k_v = self._damping(k_p, reach, v_bound)
        return FailsafeLaw(self.gravity, k_v, k_p, stop_distance(lam, k_p, v_bound))

    def _damping(self, k_p: float, reach: float, v_bound: float) -> float:
        """K_v = 2 sqrt(K_p lambda_max) + |alpha_i| R, R = reach + D [N*s/m] (module doc)."""
        d = stop_distance(self.lam_max, k_p, v_bound)
        return 2.0 * math.sqrt(k_p * self.lam_max) + self.alpha * (reach + d)


def smallest_margin(
    x: FloatArray,
    radius: float,
    d_con: float,
    positions: FloatArray,
    radii: FloatArray,
    d_cons: FloatArray,
    initial: NDArray[np.bool_],
) -> float:
    """The agent's smallest margin [m] at t_k (inf: nothing sensed): per sensed agent its clearance
    ||x_i - x_j|| - r_i - r_j and, for an initial neighbour, also min(d_con,i, d_con,j) - ||x_i - x_j||
    (the margins of `sample_time.SampleTimeRule`)."""
    if len(radii) == 0:
        return math.inf
    dist = np.sqrt(np.sum((positions - x) ** 2, axis=1))
    margin = dist - radius - radii
    edge = np.minimum(d_cons, d_con) - dist
    margin = np.where(initial, np.minimum(margin, edge), margin)
    return float(margin.min())


def stop_distance(lam_max: float, k_p: float, v_bound: float) -> float:
    """D = V sqrt(lambda_max / K_p) [m]: the energy bound of the module doc."""
    return v_bound * math.sqrt(lam_max / k_p)


def energy(inertia: ArrayLike, k_p: float, x_hold: ArrayLike, x: ArrayLike, v: ArrayLike) -> float:
    """E = 1/2 v^T B v + 1/2 K_p |x - x_hold|^2 [J] (the module doc's Lyapunov function)."""
    b = np.asarray(inertia, dtype=float)
    vv = np.asarray(v, dtype=float)
    e = np.asarray(x, dtype=float) - np.asarray(x_hold, dtype=float)
    return float(0.5 * vv @ b @ vv + 0.5 * k_p * (e @ e))
