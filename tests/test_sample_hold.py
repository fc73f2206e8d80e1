"""Adaptive sample-and-hold (`ltl_coord_core.sim.sample_hold`) and the integrator's variable hold:
the grid in ns, the alignment, the displacement bound against brute force, the rule on hand-solved
cases, the per-agent shortcut against the per-pair check, and exact integration of a held input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ltl_coord_core.sim.dynamics import team_from_arrays
from ltl_coord_core.sim.integrator import HeldInputIntegrator
from ltl_coord_core.sim.sample_hold import (
    CLEARANCE_FRACTION,
    HoldGrid,
    HoldSelector,
    displacement_bound,
    seconds,
    whole_ns,
)


@pytest.mark.parametrize(
    "period, period_ns, halvings",
    [
        (0.01, 10_000_000, 7),  # 10^7 = 2^7 5^7
        (0.005, 5_000_000, 6),  # 5 10^6 = 2^6 5^7
        (0.2, 200_000_000, 7),  # 2^9 5^8, capped at 7
        (3e-9, 3, 0),
        (0.001, 1_000_000, 6),  # 2^6 5^6
    ],
)
def test_grid_in_whole_nanoseconds(period, period_ns, halvings):
    grid = HoldGrid.from_period(period)
    assert (grid.period_ns, grid.halvings) == (period_ns, halvings)
    assert grid.hold_ns(grid.halvings) * 2**grid.halvings == period_ns


@pytest.mark.parametrize("bad", [1.5e-9, 0.0, -0.01, math.nan, math.inf])
def test_period_that_is_no_whole_number_of_ns_is_refused(bad):
    with pytest.raises(ValueError, match="control_period"):
        HoldGrid.from_period(bad)


def test_seconds_of_ns_is_the_decimal_value():
    assert seconds(44_480_000_000) == 44.48  # not 4448 * 0.01 = 44.480000000000004
    assert whole_ns(0.01, "T") == 10_000_000


def test_alignment_is_the_coarsest_hold_that_keeps_the_grid():
    grid = HoldGrid.from_period(0.01)
    t = grid.period_ns
    assert grid.aligned(0) == 0
    assert grid.aligned(5 * t) == 0
    assert grid.aligned(t // 4) == 2
    assert grid.aligned(3 * t // 8) == 3
    assert grid.aligned(t + t // 2) == 1
    assert grid.aligned(t // 128) == 7
    with pytest.raises(ValueError, match="not a multiple"):
        grid.aligned(t // 256)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-5, 5), min_size=6, max_size=6), st.floats(1e-4, 0.05))
def test_displacement_bound_covers_the_constant_acceleration_motion(va, tau):
    """Brute force: ||v t + a t^2 / 2|| over a fine grid of t in [0, tau] never exceeds the bound."""
    v, a = np.array(va[:3]), np.array(va[3:])
    t = np.linspace(0.0, tau, 201)[:, None]
    worst = np.max(np.linalg.norm(v * t + 0.5 * a * t * t, axis=1))
    assert worst <= displacement_bound(np.linalg.norm(v), np.linalg.norm(a), tau) + 1e-15


def _free_params(n, mass=1.0):
    """B = mass I, no gravity, no uncertainty: the acceleration is u / mass."""
    return team_from_arrays([mass] * n, np.zeros((n, 3)), np.zeros(n), np.ones(n), np.zeros(n))


def _two_agents(clearance, rel_speed=0.0, rel_accel=0.0, period=0.01, edge=False, d_con=4.0):
    """Agents of radius 0.5 on the x axis, `clearance` apart, closing at rel_speed/rel_accel."""
    sel = HoldSelector(period, [0.5, 0.5], [d_con, d_con], [(0, 1)] if edge else [], _free_params(2))
    state = np.zeros((2, 2, 3))
    state[0, 1, 0] = 1.0 + clearance
    state[1, 0, 0] = rel_speed
    u = np.array([[rel_accel, 0.0, 0.0], [0.0, 0.0, 0.0]])
    return sel, state, u


def test_near_contact_kick_halves_the_hold_by_hand():
    # at rest, |a_ij| = 800 m/s^2, clearance 0.02 m: 1/2 A tau^2 <= rho c gives
    # tau <= sqrt(2 * 0.25 * 0.02 / 800) = 3.54 ms, so T / 4 = 2.5 ms (T / 2 = 5 ms is too long)
    sel, state, u = _two_agents(0.02, rel_accel=800.0)
    choice = sel.select(0, state, u)
    assert (choice.halvings, choice.hold_ns, choice.saturated) == (2, 2_500_000, False)


def test_mass_and_gravity_enter_through_eq1_by_hand():
    # B = 4 I, g = (0, 0, -10) on both, u = g + (3200, 0, 0) on agent 0: a_0 = 800 m/s^2 as above
    params = team_from_arrays([4.0, 4.0], [[0.0, 0.0, -10.0]] * 2, [0.0, 0.0], [1.0, 1.0], [0.0, 0.0])
    sel = HoldSelector(0.01, [0.5, 0.5], [4.0, 4.0], [], params)
    state = np.zeros((2, 2, 3))
    state[0, 1, 0] = 1.02
    u = np.array([[3200.0, 0.0, -10.0], [0.0, 0.0, -10.0]])
    assert sel.select(0, state, u).halvings == 2


def test_closing_speed_alone_by_hand():
    # 2 m/s closing, clearance 0.05 m: 2 tau <= 0.0125 m gives tau <= 6.25 ms, so T / 2
    sel, state, u = _two_agents(0.05, rel_speed=2.0)
    assert sel.select(0, state, u).halvings == 1
    # 0.4 m/s: 4 mm per period < 12.5 mm, the regular hold
    sel, state, u = _two_agents(0.05, rel_speed=0.4)
    assert sel.select(0, state, u).halvings == 0


def test_initial_edge_near_d_con_shrinks_the_hold_by_hand():
    # distance 3.996 m, d_con 4 m: edge margin 4 mm; agents separating at 0.3 m/s:
    # 0.3 tau <= 1 mm gives tau <= 3.33 ms, so T / 4; without the edge the clearance is large
    sel, state, u = _two_agents(2.996, rel_speed=-0.3, edge=True)
    assert sel.select(0, state, u).halvings == 2
    sel, state, u = _two_agents(2.996, rel_speed=-0.3, edge=False)
    assert sel.select(0, state, u).halvings == 0


def test_off_grid_start_keeps_alignment_and_broken_margin_saturates():
    sel, state, u = _two_agents(1.0)
    assert sel.select(sel.grid.period_ns // 4, state, u).halvings == 2  # aligned, not longer
    sel, state, u = _two_agents(-0.01)  # overlapping: no hold satisfies the rule
    choice = sel.select(0, state, u)
    assert choice.saturated and choice.halvings == 7 and choice.hold_ns == 78_125


def test_single_agent_always_holds_the_aligned_period():
    sel = HoldSelector(0.01, [0.5], [4.0], [], _free_params(1))
    state = np.zeros((2, 1, 3))
    state[1] += 100.0
    assert sel.select(0, state, np.full((1, 3), 1e6)).halvings == 0


def _floats(data, lo, hi, count):
    return np.array(data.draw(st.lists(st.floats(lo, hi), min_size=count, max_size=count)))


@settings(max_examples=150, deadline=None)
@given(st.data())
def test_shortcut_equals_pairwise_and_the_hold_is_the_longest_admissible(data):
    n = data.draw(st.integers(2, 6))
    x = _floats(data, -3, 3, 3 * n).reshape(n, 3)
    v = _floats(data, -3, 3, 3 * n).reshape(n, 3)
    u = _floats(data, -500, 500, 3 * n).reshape(n, 3)
    mass = _floats(data, 0.5, 3.0, n)
    g = _floats(data, -10, 10, 3 * n).reshape(n, 3)
    alpha, w1, w2 = _floats(data, 0, 0.5, n), _floats(data, 0, 2, n), _floats(data, -3, 3, n)
    params = team_from_arrays(mass, g, alpha, w1, w2)
    edges = [(i, j) for i in range(n) for j in range(i + 1, n) if np.linalg.norm(x[i] - x[j]) < 4.0]
    sel = HoldSelector(0.01, np.full(n, 0.2), np.full(n, 4.0), edges, params)
    t_ns = data.draw(st.integers(0, 1000)) * sel.grid.hold_ns(sel.grid.halvings)
    state = np.array([x, v])
    # eq. (1) by hand: a_i = (u_i - g_i - alpha_i ||x_i|| sin(w1_i t + w2_i) v_i) / b_i
    t = t_ns / 1e9
    a = np.array(
        [
            (u[i] - g[i] - alpha[i] * np.linalg.norm(x[i]) * math.sin(w1[i] * t + w2[i]) * v[i]) / mass[i]
            for i in range(n)
        ]
    )
    choice = sel.select(t_ns, state, u)
    assert choice == sel.select_pairwise(t_ns, x, v, a)

    def admissible(tau):  # the rule, pair by pair in plain Python
        for i in range(n):
            for j in range(i + 1, n):
                dist = float(np.linalg.norm(x[i] - x[j]))
                move = (
                    float(np.linalg.norm(v[i] - v[j])) * tau
                    + 0.5 * float(np.linalg.norm(a[i] - a[j])) * tau * tau
                )
                if move > CLEARANCE_FRACTION * (dist - 0.4):
                    return False
                if (i, j) in edges and move > CLEARANCE_FRACTION * (4.0 - dist):
                    return False
        return True

    j_align = sel.grid.aligned(t_ns)
    assert t_ns % choice.hold_ns == 0 and choice.halvings >= j_align
    if choice.saturated:
        assert not admissible(seconds(choice.hold_ns))
    else:
        assert admissible(seconds(choice.hold_ns))
        if choice.halvings > j_align:
            assert not admissible(seconds(2 * choice.hold_ns))


@pytest.mark.parametrize("hold_ns, substeps", [(10_000_000, 4), (5_000_000, 2), (2_500_000, 1), (78_125, 1)])
def test_integrator_holds_any_dyadic_hold_exactly(hold_ns, substeps):
    """alpha = 0: under a held input the motion is x0 + v0 t + B^-1 (u - g) t^2 / 2 (RK4 is exact
    for it); the sub-step count keeps every sub-step within integration_step (2.5 ms)."""
    params = team_from_arrays(
        [2.0, 0.5], [[0.0, 0.0, -9.81], [0.0, 0.0, -4.0]], [0.0, 0.0], [1.0, 1.0], [0.0, 0.0]
    )
    integ = HeldInputIntegrator(params, 0.01, 0.0025)
    state = np.array([[[1.0, 2.0, 3.0], [-1.0, 0.0, 0.5]], [[0.3, -0.2, 0.1], [0.0, 1.0, -2.0]]])
    u = np.array([[4.0, -2.0, 0.0], [1.0, 1.0, 1.0]])
    times = []
    tau = seconds(hold_ns)
    out = integ.advance(0.5, state, u, lambda t, s: times.append(t), hold=tau)
    acc = (u - params.gravity) / np.array([[2.0], [0.5]])
    assert np.allclose(out[0], state[0] + state[1] * tau + 0.5 * acc * tau * tau, rtol=0, atol=1e-14)
    assert np.allclose(out[1], state[1] + acc * tau, rtol=0, atol=1e-13)
    assert len(times) == substeps and times[-1] == pytest.approx(0.5 + tau, abs=1e-15)


def test_integrator_default_hold_is_unchanged_bit_for_bit():
    params = team_from_arrays([1.5, 1.0], [[0.0, 0.0, -9.81]] * 2, [0.02, 0.01], [0.9, 1.1], [0.3, 2.0])
    integ = HeldInputIntegrator(params, 0.01, 0.005)
    state = np.array([[[3.0, 1.0, 0.0], [0.0, -2.0, 1.0]], [[0.5, 0.0, 0.2], [0.1, 0.1, 0.0]]])
    u = np.array([[1.0, 0.0, 14.7], [0.0, 2.0, 9.81]])
    assert np.array_equal(integ.advance(1.23, state, u), integ.advance(1.23, state, u, hold=0.01))
    # two holds of T/2 (one 5 ms sub-step each) = one period of two 5 ms sub-steps, up to rounding
    mid = integ.advance(1.23, state, u, hold=0.005)
    assert np.allclose(
        integ.advance(1.235, mid, u, hold=0.005), integ.advance(1.23, state, u), rtol=0, atol=1e-13
    )
