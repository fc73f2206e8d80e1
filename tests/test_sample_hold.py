"""Adaptive sample-and-hold (`ltl_coord_core.control.sample_time`) and the integrator's variable
hold: the grid in ns, the alignment, the displacement bound against brute force, each agent's rule
on hand-solved cases and against a brute-force search, the team's hold (the smallest request)
against the pairwise bound with the true accelerations of eq. (1), and exact integration of a held
input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ltl_coord_core.control.sample_time import (
    CLEARANCE_FRACTION,
    HoldGrid,
    SampleTimeRule,
    displacement_bound,
    seconds,
    team_hold,
    whole_ns,
)
from ltl_coord_core.sim.dynamics import team_from_arrays
from ltl_coord_core.sim.integrator import HeldInputIntegrator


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


RHO = CLEARANCE_FRACTION
T_NS = 10_000_000


def _rule(mass=1.0, gravity=(0.0, 0.0, 0.0), alpha=0.0, radius=0.5, d_con=4.0, period=0.01):
    return SampleTimeRule(period, radius, d_con, np.eye(3) * mass, gravity, alpha)


def _request(rule, t_ns=0, x=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0), u=(0.0, 0.0, 0.0), nbs=()):
    """`rule.request` with neighbours given as (position, velocity, radius, d_con, initial)."""
    k = len(nbs)
    return rule.request(
        t_ns,
        np.array(x, dtype=float),
        np.array(v, dtype=float),
        np.array(u, dtype=float),
        np.array([n[0] for n in nbs], dtype=float).reshape(k, 3),
        np.array([n[1] for n in nbs], dtype=float).reshape(k, 3),
        np.array([n[2] for n in nbs], dtype=float),
        np.array([n[3] for n in nbs], dtype=float),
        np.array([n[4] for n in nbs], dtype=bool),
    )


def test_near_contact_kick_halves_the_hold_by_hand():
    # at rest, |a_0| <= 800 m/s^2, clearance 0.021 m: A tau^2 <= rho c gives
    # tau <= sqrt(0.25 * 0.021 / 800) = 2.56 ms, so T / 4 = 2.5 ms (T / 2 = 5 ms is too long);
    # the neighbour at rest with u = 0 bounds its own acceleration by 0 and requests T
    nb = ((1.021, 0.0, 0.0), (0.0, 0.0, 0.0), 0.5, 4.0, False)
    assert _request(_rule(), u=(800.0, 0.0, 0.0), nbs=[nb]) == (2, 2_500_000, False)
    back = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.5, 4.0, False)
    assert _request(_rule(), x=(1.021, 0.0, 0.0), nbs=[back]) == (0, T_NS, False)


def test_mass_gravity_and_uncertainty_enter_through_eq1_by_hand():
    # B = 4 I, g = (0, 0, -10), u = g + (3200, 0, 0): |a| <= 3200 / 4 = 800 m/s^2, as above
    nb = ((1.021, 0.0, 0.0), (0.0, 0.0, 0.0), 0.5, 4.0, False)
    rule = _rule(mass=4.0, gravity=(0.0, 0.0, -10.0))
    assert _request(rule, u=(3200.0, 0.0, -10.0), nbs=[nb]).halvings == 2
    # u = g and alpha = 2: |a| <= alpha ||x|| |v| / b = 2 * 5 * 0.1 / 4 = 0.25 m/s^2 at x = (3, 4, 0),
    # v = (0, 0, 0.1) and a neighbour moving with it (|v_ij| = 0), clearance 1e-5 m:
    # 0.25 tau^2 <= 2.5e-6 gives tau <= 3.16 ms, so T / 4
    nb = ((4.00001, 4.0, 0.0), (0.0, 0.0, 0.1), 0.5, 4.0, False)
    rule = _rule(mass=4.0, gravity=(0.0, 0.0, -10.0), alpha=-2.0)  # |alpha| is the bound
    assert _request(rule, x=(3.0, 4.0, 0.0), v=(0.0, 0.0, 0.1), u=(0.0, 0.0, -10.0), nbs=[nb]).halvings == 2


def test_inertia_norm_is_the_inverse_smallest_eigenvalue_by_hand():
    # B = [[2, 1, 0], [1, 2, 0], [0, 0, 3]]: eigenvalues 1, 3, 3, so ||B^-1|| = 1 whatever the
    # direction of u - g: |u| = 800 N gives the bound 800 m/s^2 and T / 4 as above
    b = np.array([[2.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, 3.0]])
    rule = SampleTimeRule(0.01, 0.5, 4.0, b, (0.0, 0.0, 0.0), 0.0)
    assert math.isclose(rule.inv_norm, 1.0, rel_tol=1e-12)
    nb = ((1.021, 0.0, 0.0), (0.0, 0.0, 0.0), 0.5, 4.0, False)
    assert _request(rule, u=(0.0, 0.0, 800.0), nbs=[nb]).halvings == 2


def test_closing_speed_alone_by_hand():
    # 2 m/s closing, clearance 0.05 m: 2 tau <= 0.0125 m gives tau <= 6.25 ms, so T / 2; the
    # other agent sees the same relative speed and requests the same
    nb = ((1.05, 0.0, 0.0), (0.0, 0.0, 0.0), 0.5, 4.0, False)
    assert _request(_rule(), v=(2.0, 0.0, 0.0), nbs=[nb]).halvings == 1
    back = ((0.0, 0.0, 0.0), (2.0, 0.0, 0.0), 0.5, 4.0, False)
    assert _request(_rule(), x=(1.05, 0.0, 0.0), nbs=[back]).halvings == 1
    # 0.4 m/s: 4 mm per period < 12.5 mm, the regular hold
    assert _request(_rule(), v=(0.4, 0.0, 0.0), nbs=[nb]).halvings == 0


def test_initial_edge_near_d_con_shrinks_the_hold_by_hand():
    # distance 3.996 m, d_con,ij = min(4, 5) = 4 m: edge margin 4 mm; separating at 0.3 m/s:
    # 0.3 tau <= 1 mm gives tau <= 3.33 ms, so T / 4; not an initial neighbour: only the clearance
    edge = ((3.996, 0.0, 0.0), (0.3, 0.0, 0.0), 0.5, 5.0, True)
    assert _request(_rule(), nbs=[edge]).halvings == 2
    assert _request(_rule(), nbs=[edge[:4] + (False,)]).halvings == 0


def test_off_grid_start_keeps_alignment_and_a_broken_margin_saturates():
    far = ((3.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.5, 4.0, False)
    assert _request(_rule(), t_ns=T_NS // 4, nbs=[far]).halvings == 2  # aligned, not longer
    assert _request(_rule(), t_ns=T_NS // 4).halvings == 2  # alone: the aligned hold
    overlapping = ((0.99, 0.0, 0.0), (0.0, 0.0, 0.0), 0.5, 4.0, False)
    assert _request(_rule(), nbs=[overlapping]) == (7, 78_125, True)


def test_team_hold_is_the_longest_aligned_grid_hold_within_the_smallest_request():
    grid = HoldGrid.from_period(0.01)
    assert team_hold(grid, 0, [T_NS, T_NS // 4, T_NS // 2]) == T_NS // 4
    assert team_hold(grid, 0, [T_NS, T_NS]) == T_NS
    assert team_hold(grid, 0, [3_000_000, T_NS]) == 2_500_000  # off the grid: rounded down
    assert team_hold(grid, 0, [0, T_NS]) == 78_125  # shorter than T / 2^J: T / 2^J
    assert team_hold(grid, T_NS // 4, [T_NS, T_NS]) == T_NS // 4  # never across T / 2^j_align
    assert team_hold(grid, 5 * T_NS + T_NS // 2, [T_NS, 2 * T_NS]) == T_NS // 2


def _floats(data, lo, hi, count):
    return np.array(data.draw(st.lists(st.floats(lo, hi), min_size=count, max_size=count)))


def _inertia(data):
    """A random symmetric positive definite B: Q diag(lambda) Q^T."""
    q, _ = np.linalg.qr(_floats(data, -1, 1, 9).reshape(3, 3) + 3 * np.eye(3))
    return q @ np.diag(_floats(data, 0.5, 3.0, 3)) @ q.T


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_request_is_the_largest_admissible_aligned_hold_by_brute_force(data):
    k = data.draw(st.integers(0, 5))
    b = _inertia(data)
    g, alpha = _floats(data, -10, 10, 3), data.draw(st.floats(-0.5, 0.5))
    x, v, u = _floats(data, -3, 3, 3), _floats(data, -3, 3, 3), _floats(data, -500, 500, 3)
    rule = SampleTimeRule(0.01, 0.2, 4.0, b, g, alpha)
    pos = x + _floats(data, -1.5, 1.5, 3 * k).reshape(k, 3)
    vel = _floats(data, -3, 3, 3 * k).reshape(k, 3)
    radii, d_con = _floats(data, 0.05, 0.3, k), _floats(data, 1.0, 5.0, k)
    initial = np.array(data.draw(st.lists(st.booleans(), min_size=k, max_size=k)), dtype=bool)
    t_ns = data.draw(st.integers(0, 1000)) * 78_125
    got = rule.request(t_ns, x, v, u, pos, vel, radii, d_con, initial)
    # brute force: every hold T / 2^j, j = 0..7, that keeps t_ns + hold on its own grid, checked
    # against every neighbour's margins with the 2-norm of B^-1 from numpy
    bound = np.linalg.norm(np.linalg.inv(b), 2) * (
        np.linalg.norm(u - g) + abs(alpha) * np.linalg.norm(x) * np.linalg.norm(v)
    )
    dist = np.linalg.norm(pos - x, axis=1)
    speed = np.linalg.norm(vel - v, axis=1)
    margin = np.where(
        initial, np.minimum(dist - 0.2 - radii, np.minimum(d_con, 4.0) - dist), dist - 0.2 - radii
    )
    holds = [T_NS >> j for j in range(8)]
    aligned = [h for h in holds if t_ns % h == 0]
    ok = [h for h in aligned if np.all(speed * (h / 1e9) + bound * (h / 1e9) ** 2 <= RHO * margin + 1e-12)]
    strict = [
        h for h in aligned if np.all(speed * (h / 1e9) + bound * (h / 1e9) ** 2 <= RHO * margin - 1e-12)
    ]
    if got.saturated:
        assert not strict and got.hold_ns == holds[-1]
    else:
        assert got.hold_ns in aligned and max(strict, default=0) <= got.hold_ns <= max(ok)
        assert got.hold_ns == 10_000_000 >> got.halvings


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_cheap_bound_shortcut_and_the_full_check_agree(data):
    """`request` (one largest closing speed and one smallest margin for all sensed agents first)
    returns exactly what `request_full` (every hold against every sensed agent) does; the draws
    reach both sides of the shortcut (neighbours from overlapping to metres away, repeated rows
    for ties) and off-grid start times."""
    k = data.draw(st.integers(0, 6))
    rule = SampleTimeRule(
        0.01,
        data.draw(st.floats(0.05, 0.5)),
        data.draw(st.floats(0.5, 5.0)),
        _inertia(data),
        _floats(data, -10, 10, 3),
        data.draw(st.floats(-0.5, 0.5)),
    )
    x, v, u = _floats(data, -3, 3, 3), _floats(data, -3, 3, 3), _floats(data, -500, 500, 3)
    pos = x + _floats(data, -2.0, 2.0, 3 * k).reshape(k, 3)
    vel = _floats(data, -3, 3, 3 * k).reshape(k, 3)
    radii, d_con = _floats(data, 0.05, 0.5, k), _floats(data, 0.5, 5.0, k)
    initial = np.array(data.draw(st.lists(st.booleans(), min_size=k, max_size=k)), dtype=bool)
    if k and data.draw(st.booleans()):  # a tie: the first neighbour twice
        pos, vel = np.vstack([pos, pos[:1]]), np.vstack([vel, vel[:1]])
        radii, d_con, initial = (np.append(a, a[0]) for a in (radii, d_con, initial))
    t_ns = data.draw(st.integers(0, 1000)) * 78_125
    args = (t_ns, x, v, u, pos, vel, radii, d_con, initial)
    assert rule.request(*args) == rule.request_full(*args)


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_smallest_request_keeps_the_pairwise_bound_with_the_true_accelerations(data):
    """Random teams: each agent requests from what it senses (||x_i - x_j|| <= d_con,i) and
    its own model; with T the team's hold, every pair that senses each other (neither request
    saturated) satisfies |v_ij| T + 1/2 |a_i - a_j| T^2 <= rho m for its clearance and, on an
    initial edge, for d_con,ij - distance, with a_i from eq. (1) at t_k computed here by hand."""
    n = data.draw(st.integers(2, 6))
    x = _floats(data, -2, 2, 3 * n).reshape(n, 3)
    v = _floats(data, -3, 3, 3 * n).reshape(n, 3)
    u = _floats(data, -500, 500, 3 * n).reshape(n, 3)
    inertia = [_inertia(data) for _ in range(n)]
    g = _floats(data, -10, 10, 3 * n).reshape(n, 3)
    alpha, w1, w2 = _floats(data, -0.5, 0.5, n), _floats(data, 0, 2, n), _floats(data, -3, 3, n)
    radii, d_con = _floats(data, 0.05, 0.3, n), _floats(data, 1.0, 5.0, n)
    dist = np.linalg.norm(x[:, None] - x[None, :], axis=2)
    sensed = (dist <= d_con[:, None]) & ~np.eye(n, dtype=bool)
    mutual = sensed & sensed.T
    choose = np.array(data.draw(st.lists(st.booleans(), min_size=n * n, max_size=n * n))).reshape(n, n)
    edges = mutual & np.triu(choose, 1)
    edges = edges | edges.T  # initial edges: symmetric, within d_con,ij at t0
    t_ns = data.draw(st.integers(0, 1000)) * 78_125
    requests = []
    for i in range(n):
        rule = SampleTimeRule(0.01, radii[i], d_con[i], inertia[i], g[i], alpha[i])
        nb = np.flatnonzero(sensed[i])
        requests.append(
            rule.request(t_ns, x[i], v[i], u[i], x[nb], v[nb], radii[nb], d_con[nb], edges[i, nb])
        )
    hold = team_hold(HoldGrid.from_period(0.01), t_ns, [r.hold_ns for r in requests])
    assert hold == min(r.hold_ns for r in requests) and t_ns % hold == 0
    tau = hold / 1e9
    t = t_ns / 1e9
    # eq. (1) by hand: a_i = B_i^-1 (u_i - g_i - alpha_i ||x_i|| sin(w1_i t + w2_i) v_i)
    a = [
        np.linalg.solve(
            inertia[i], u[i] - g[i] - alpha[i] * np.linalg.norm(x[i]) * math.sin(w1[i] * t + w2[i]) * v[i]
        )
        for i in range(n)
    ]
    for i in range(n):
        for j in range(i + 1, n):
            if not mutual[i, j] or requests[i].saturated or requests[j].saturated:
                continue
            move = np.linalg.norm(v[i] - v[j]) * tau + 0.5 * np.linalg.norm(a[i] - a[j]) * tau * tau
            slack = 1e-9 * (1.0 + move)
            assert move <= RHO * (dist[i, j] - radii[i] - radii[j]) + slack
            if edges[i, j]:
                assert move <= RHO * (min(d_con[i], d_con[j]) - dist[i, j]) + slack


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
