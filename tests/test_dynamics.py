"""Dynamics of eq. (1), held-input RK4 integration (convergence order) and the invariant monitor."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from ltl_coord_core.sim.dynamics import DynamicsParams, dynamics, team_from_arrays, uncertainty
from ltl_coord_core.sim.integrator import HeldInputIntegrator, rk4_step, substeps_per_period
from ltl_coord_core.sim.monitors import InvariantMonitor, Violation, communication_edges


def random_spd(rng: np.random.Generator) -> np.ndarray:
    a = rng.normal(size=(3, 3))
    return a @ a.T + 3.0 * np.eye(3)


def test_right_hand_side_matches_eq1_for_full_and_scalar_inertia() -> None:
    rng = np.random.default_rng(0)
    n = 4
    inertia = np.array([random_spd(rng) for _ in range(n)])
    inertia[1] = 1.7 * np.eye(3)
    gravity = rng.normal(size=(n, 3))
    alpha, w1, w2 = rng.uniform(0.1, 2, n), rng.uniform(1, 2, n), rng.uniform(1, 2, n)
    x, v, u = rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    t = 0.37
    for b in (inertia, np.array([1.7 * np.eye(3)] * n)):
        params = DynamicsParams(inertia=b, gravity=gravity, alpha=alpha, w1=w1, w2=w2)
        out = dynamics(t, np.stack((x, v)), u, params)
        for i in range(n):
            f = alpha[i] * np.linalg.norm(x[i]) * math.sin(w1[i] * t + w2[i]) * v[i]
            np.testing.assert_allclose(out[0, i], v[i])
            # B_i dv_i/dt + f_i + g_i = u_i
            np.testing.assert_allclose(b[i] @ out[1, i] + f + gravity[i], u[i], atol=1e-12)
            np.testing.assert_allclose(uncertainty(t, x, v, params)[i], f)


def test_params_validation() -> None:
    with pytest.raises(ValueError, match=r"inertia\[1\]"):
        team_from_arrays([1.0, -1.0], np.zeros((2, 3)), [0, 0], [1, 1], [1, 1])
    with pytest.raises(ValueError, match="gravity"):
        team_from_arrays([1.0, 1.0], np.zeros((3, 3)), [0, 0], [1, 1], [1, 1])
    with pytest.raises(ValueError, match="integer multiple"):
        substeps_per_period(0.01, 0.003)
    with pytest.raises(ValueError, match="integration_step"):
        substeps_per_period(0.01, 0.0)
    assert substeps_per_period(0.01, 0.001) == 10
    assert substeps_per_period(0.3, 0.1) == 3  # 0.3 / 0.1 = 2.9999999999999996


def test_constant_input_without_uncertainty_is_exact_parabola() -> None:
    # alpha = 0, u held: x(t) = x0 + v0 t + B^-1 (u - g) t^2 / 2, a polynomial RK4 integrates exactly
    rng = np.random.default_rng(1)
    b = np.array([random_spd(rng), random_spd(rng)])
    params = DynamicsParams(
        inertia=b, gravity=rng.normal(size=(2, 3)), alpha=np.zeros(2), w1=np.ones(2), w2=np.ones(2)
    )
    x0, v0, u = rng.normal(size=(2, 3)), rng.normal(size=(2, 3)), rng.normal(size=(2, 3))
    integ = HeldInputIntegrator(params, 0.5, 0.1)
    state = np.stack((x0, v0))
    for k in range(4):
        state = integ.advance(0.5 * k, state, u)
    t = 2.0
    acc = np.linalg.solve(b, (u - params.gravity)[..., None])[..., 0]
    np.testing.assert_allclose(state[0], x0 + v0 * t + 0.5 * acc * t * t, atol=1e-12)
    np.testing.assert_allclose(state[1], v0 + acc * t, atol=1e-12)


def run_open_loop(step: float, period: float = 0.05, duration: float = 5.0) -> np.ndarray:
    """Team with uncertainty and a fixed piecewise-constant input sequence; positions at t_k."""
    rng = np.random.default_rng(7)
    n = 3
    params = team_from_arrays(
        rng.uniform(1, 2, n),
        rng.normal(size=(n, 3)),
        rng.uniform(0.5, 1.5, n),
        rng.uniform(1, 2, n),
        rng.uniform(1, 2, n),
    )
    steps = round(duration / period)
    inputs = rng.normal(scale=5.0, size=(steps, n, 3))
    integ = HeldInputIntegrator(params, period, step)
    state = np.stack((rng.normal(size=(n, 3)), rng.normal(size=(n, 3))))
    out = []
    for k in range(steps):
        # a damping-like feedback on the sampled velocity keeps the state bounded
        state = integ.advance(k * period, state, inputs[k] - 2.0 * state[1])
        out.append(state.copy())
    return np.array(out)


def test_rk4_converges_with_order_four() -> None:
    runs = [run_open_loop(0.05 / m) for m in (1, 2, 4, 8)]
    errors = [float(np.abs(a - b).max()) for a, b in itertools.pairwise(runs)]
    orders = [math.log2(e1 / e2) for e1, e2 in itertools.pairwise(errors)]
    assert all(3.6 < p < 4.4 for p in orders), (errors, orders)
    # stated tolerance: halving h = 6.25 ms changes the 5 s trajectory by < 1e-7 (m, m/s)
    assert errors[-1] < 1e-7, errors


def test_rk4_step_matches_exponential_decay() -> None:
    # scalar check of the RK4 update: y' = -lam y, one step gives the degree-4 Taylor polynomial
    lam, h = 3.0, 0.1

    def rhs(t, y, u, params):
        return -lam * y

    y = rk4_step(0.0, np.array([2.0]), np.zeros(1), h, None, rhs)  # type: ignore[arg-type]
    z = -lam * h
    assert y[0] == pytest.approx(2.0 * (1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24), rel=1e-14)


def test_monitor_finds_planted_collision_and_edge_break_at_substep_resolution() -> None:
    # agents 10, 11 approach at 1 m/s each: clearance 6.005 - 2t - 2 <= 0 first at t = 2.0025
    # agents 12, 13: edge stretched at 0.2 m/s: ratio (3.5025 + 0.2 t)/4 >= 1 first at t = 2.4875
    x0 = np.array([[-3.0025, 0, 0], [3.0025, 0, 0], [0, 0, 100.0], [3.5025, 0, 100.0]])
    v0 = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 0, 0], [0.2, 0, 0]])
    radii = np.ones(4)
    d_con = np.full(4, 4.0)
    gravity = np.tile([0.0, 0.0, -9.81], (4, 1))
    params = team_from_arrays(np.ones(4), gravity, np.zeros(4), np.ones(4), np.ones(4))
    edges = communication_edges(x0, d_con)
    assert edges == ((2, 3),)
    monitor = InvariantMonitor([10, 11, 12, 13], radii, d_con, edges)
    integ = HeldInputIntegrator(params, 0.1, 0.01)
    state = np.stack((x0, v0))
    for k in range(26):  # to t = 2.6; u = g cancels gravity: free flight
        state = integ.advance(0.1 * k, state, gravity, monitor.observe)
    assert [(v.kind, v.agents) for v in monitor.collisions] == [("collision", (10, 11))]
    assert monitor.collisions[0].time == pytest.approx(2.01, abs=1e-9)
    assert monitor.collisions[0].value == pytest.approx(6.005 - 2 * 2.01 - 2.0)
    assert [(v.kind, v.agents) for v in monitor.connectivity_breaks] == [("connectivity_break", (12, 13))]
    assert monitor.connectivity_breaks[0].time == pytest.approx(2.49, abs=1e-9)
    assert monitor.min_clearance == pytest.approx(6.005 - 2 * 2.6 - 2.0)
    assert monitor.min_clearance_pair == (10, 11)
    assert monitor.max_edge_ratio == pytest.approx((3.5025 + 0.2 * 2.6) / 4.0)
    assert not monitor.ok
    summary = monitor.summary()
    assert summary["collisions"][0]["agents"] == [10, 11]


def test_monitor_records_each_episode_once_and_non_finite_state() -> None:
    monitor = InvariantMonitor([1, 2], np.ones(2), np.full(2, 4.0), [(0, 1)])
    positions = {0.0: 3.0, 0.1: 1.5, 0.2: 1.8, 0.3: 2.5, 0.4: 1.9, 0.5: 3.0}  # distance [m]
    for t, dist in positions.items():
        monitor.observe(t, np.array([[0.0, 0, 0], [dist, 0, 0]]))
    assert [v.time for v in monitor.collisions] == [0.1, 0.4]
    assert monitor.connectivity_breaks == [] and monitor.max_edge_ratio == pytest.approx(0.75)
    assert monitor.min_clearance == pytest.approx(-0.5) and monitor.min_clearance_time == 0.1
    state = np.zeros((2, 2, 3))
    state[0, 1] = [3.0, 0, 0]
    state[1, 1, 2] = np.nan
    monitor.observe(0.6, state)
    monitor.observe(0.7, state)
    assert monitor.non_finite == [Violation("non_finite", 0.6, (2,), monitor.non_finite[0].value)]
    clean = InvariantMonitor([1, 2], np.ones(2), np.full(2, 4.0), [(0, 1)])
    clean.observe(0.0, np.array([[0.0, 0, 0], [3.0, 0, 0]]))
    assert clean.ok and clean.min_clearance == pytest.approx(1.0)


@pytest.mark.parametrize("scalar", [True, False])
def test_held_input_advance_equals_generic_rk4_on_eq1(scalar: bool) -> None:
    rng = np.random.default_rng(5)
    n = 4
    inertia = rng.uniform(1, 2, n) if scalar else np.array([random_spd(rng) for _ in range(n)])
    params = team_from_arrays(
        inertia, rng.normal(size=(n, 3)), rng.uniform(0.5, 1.5, n), rng.uniform(1, 2, n), rng.uniform(1, 2, n)
    )
    state = np.stack((rng.normal(size=(n, 3)), rng.normal(size=(n, 3))))
    u = rng.normal(size=(n, 3))
    seen: list[tuple[float, np.ndarray]] = []
    fast = HeldInputIntegrator(params, 0.05, 0.01).advance(
        0.7, state, u, lambda t, s: seen.append((t, s.copy()))
    )
    ref = state
    for s in range(5):
        ref = rk4_step(0.7 + 0.01 * s, ref, u, 0.01, params)
        assert seen[s][0] == pytest.approx(0.7 + 0.01 * (s + 1), abs=1e-15)
        np.testing.assert_allclose(seen[s][1], ref, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(fast, ref, rtol=1e-13, atol=1e-13)


def test_monitor_single_agent_has_no_pairs() -> None:
    monitor = InvariantMonitor([4], [1.0], [4.0], [])
    monitor.observe(0.0, np.zeros((2, 1, 3)))
    assert monitor.ok and monitor.min_clearance == np.inf and np.isnan(monitor.max_edge_ratio)
