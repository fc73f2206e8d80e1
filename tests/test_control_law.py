"""Per-agent control law (paper eq. (3)), vector form (eq. (5)), adaptation (eq. (4)), Lyapunov V."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ltl_coord_core.control import barrier
from ltl_coord_core.control.adaptation import AdaptationLaw, ProjectionBounds, adapt, adaptation_rate, fade
from ltl_coord_core.control.control_law import (
    ControlParams,
    PairCache,
    control_input,
    initial_mask,
    initial_neighbours,
    missing_initial_neighbours,
)
from ltl_coord_core.sim.dynamics import team_from_arrays
from ltl_coord_core.sim.integrator import HeldInputIntegrator

# paper section IV initial positions [m]
PAPER_X0 = np.array(
    [[0.0, 0.0, 0.0], [-2.1, -2.3, 2.0], [1.3, 1.3, 1.5], [-2.0, 3.25, 2.2], [2.0, 2.4, -0.15]]
)


def make_params(
    radius: float = 1.0,
    d_con: float = 4.0,
    gravity=(0.0, 0.0, 0.0),
    mu_c: float = 3.0,
    mu: float = 25.0,
    mu_a: float = 0.1,
    mu_con: float = 0.1,
    mu_col: float = 0.1,
    bcol: float = 1.0,
    bcon: float = 1.0,
    fbar_scale: float = 1.0,
) -> ControlParams:
    return ControlParams(
        radius=radius,
        d_con=d_con,
        gravity=gravity,
        mu_c=mu_c,
        mu=mu,
        mu_a=mu_a,
        mu_con=mu_con,
        mu_col=mu_col,
        beta_col_bar=bcol,
        beta_con_bar=bcon,
        fbar_scale=fbar_scale,
    )


def sense(i: int, x: np.ndarray, radii: np.ndarray, d_con: np.ndarray):
    """What agent i senses: ids, positions, radii, d_con of every j != i with ||x_i - x_j|| <= d_con,i."""
    ids = [j for j in range(len(x)) if j != i and np.linalg.norm(x[i] - x[j]) <= d_con[i]]
    return ids, x[ids].reshape(-1, 3), radii[ids], d_con[ids]


def team_inputs(params: list[ControlParams], x, v, a_hat, goals, active, n0):
    """Every agent's per-agent law, each computed only from what it senses."""
    radii = np.array([p.radius for p in params])
    d_con = np.array([p.d_con for p in params])
    u = np.empty_like(x)
    for i, p in enumerate(params):
        ids, pos, r, d = sense(i, x, radii, d_con)
        u[i] = control_input(
            p, x[i], v[i], a_hat[i], goals[i], i == active, pos, r, d, initial_mask(n0[i], ids)
        )
    return u


def team_n0(x: np.ndarray, d_con: np.ndarray) -> list[frozenset[int]]:
    out = []
    for i in range(len(x)):
        ids = [j for j in range(len(x)) if j != i and np.linalg.norm(x[i] - x[j]) <= d_con[i]]
        out.append(initial_neighbours(x[i], d_con[i], ids, x[ids].reshape(-1, 3), d_con[ids]))
    return out


def test_initial_neighbours_reproduce_paper_edge_set() -> None:
    d_con = np.full(5, 4.0)
    n0 = team_n0(PAPER_X0, d_con)
    edges = {tuple(sorted((i + 1, j + 1))) for i in range(5) for j in n0[i]}
    # paper section IV: E0 = {(1,2),(1,3),(3,4),(3,5),(1,5)}
    assert edges == {(1, 2), (1, 3), (3, 4), (3, 5), (1, 5)}
    assert all(i in n0[j] for i in range(5) for j in n0[i])  # each end finds the edge on its own


def test_initial_neighbours_use_the_smaller_sensing_radius() -> None:
    # j at 3.5 m is sensed by i (d_con 4) but the edge needs min(4, 3) = 3 m
    n0 = initial_neighbours([0, 0, 0], 4.0, [7, 9], [[3.5, 0, 0], [0, 2.9, 0]], [3.0, 3.0])
    assert n0 == frozenset({9})
    assert missing_initial_neighbours(frozenset({9, 4}), [9, 7]) == frozenset({4})
    np.testing.assert_array_equal(initial_mask(frozenset({9}), [7, 9]), [False, True])


def barrier_potential(p: ControlParams, xi, pos, radii, d_con, initial) -> float:
    """sum_j mu_col / beta_col(iota_ij) + sum_{j in N0(i)} mu_con / beta_con(eta_ij)."""
    dist2 = np.sum((pos - xi) ** 2, axis=1)
    dmin = np.minimum(d_con, p.d_con)
    rsum = radii + p.radius
    col = barrier.inv_beta(
        barrier.collision_argument(dist2, rsum), barrier.collision_range(dmin, rsum), p.beta_col_bar
    )
    con = barrier.inv_beta(barrier.connectivity_argument(dist2, dmin), dmin**2, p.beta_con_bar)
    return float(p.mu_col * col.sum() + p.mu_con * con[initial].sum())


@st.composite
def neighbourhoods(draw):
    """Agent i at the origin with 1..5 sensed neighbours, no overlap, initial edges strictly inside."""
    r_i = draw(st.floats(0.3, 1.5))
    d_i = draw(st.floats(2.0, 3.0)) * (r_i + 1.5)
    k = draw(st.integers(1, 5))
    pos, radii, dcon, initial = [], [], [], []
    for _ in range(k):
        r = draw(st.floats(0.3, 1.5))
        d = draw(st.floats(1.05, 2.0)) * max(r_i + r, r + 1.5, d_i / 2)
        dmin = min(d, d_i)
        direction = np.array([draw(st.floats(-1, 1)) for _ in range(3)])
        if np.linalg.norm(direction) < 0.1:
            direction = np.array([1.0, 0.0, 0.0])
        frac = draw(st.floats(0.02, 0.98))
        dist = (r_i + r) + frac * (min(dmin, d_i) - (r_i + r))
        pos.append(dist * direction / np.linalg.norm(direction))
        radii.append(r)
        dcon.append(d)
        initial.append(draw(st.booleans()))
    return r_i, d_i, np.array(pos), np.array(radii), np.array(dcon), np.array(initial)


@settings(max_examples=150, deadline=None)
@given(
    hood=neighbourhoods(),
    mu_col=st.floats(0.01, 5.0),
    mu_con=st.floats(0.01, 5.0),
    bcol=st.floats(0.1, 10.0),
    bcon=st.floats(0.1, 10.0),
)
def test_neighbour_terms_are_minus_gradient_of_barrier_potential(hood, mu_col, mu_con, bcol, bcon):
    r_i, d_i, pos, radii, dcon, initial = hood
    p = make_params(radius=r_i, d_con=d_i, mu_col=mu_col, mu_con=mu_con, bcol=bcol, bcon=bcon)
    xi = np.array([0.2, -0.1, 0.05])
    pos = pos + xi
    zero = np.zeros(3)
    # passive, v = 0, g = 0: u_i is exactly the neighbour terms
    u = control_input(p, xi, zero, 0.0, zero, False, pos, radii, dcon, initial)
    h = 1e-6
    grad = np.empty(3)
    for a in range(3):
        e = np.zeros(3)
        e[a] = h
        grad[a] = (
            barrier_potential(p, xi + e, pos, radii, dcon, initial)
            - barrier_potential(p, xi - e, pos, radii, dcon, initial)
        ) / (2 * h)
    scale = max(1.0, float(np.abs(grad).max()))
    np.testing.assert_allclose(u, -grad, rtol=1e-4, atol=1e-6 * scale)


def incidence(edges: list[tuple[int, int]], n: int) -> np.ndarray:
    """D(G): d_im = +1 if i is the head m2, -1 if the tail m1 (paper section II)."""
    d = np.zeros((n, len(edges)))
    for m, (tail, head) in enumerate(edges):
        d[tail, m] = -1.0
        d[head, m] = 1.0
    return d


def vector_form(params, x, v, a_hat, goals, active, edges0, edges_bar):
    """Paper eq. (5): (D(G0) x I) mu_con beta_con + (D(Gbar) x I) mu_col beta_col - gamma_md + g - h v."""
    n = len(x)
    p0 = params[0]
    beta_con = []
    for tail, head in edges0:
        dmin = min(params[tail].d_con, params[head].d_con)
        dist2 = float(np.sum((x[tail] - x[head]) ** 2))
        slope = barrier.inv_beta_slope(dmin**2 - dist2, dmin**2, p0.beta_con_bar)
        beta_con.append(slope * (-2.0) * (x[tail] - x[head]))  # beta'_con,m * d eta_m / d x_m1
    beta_col = []
    for tail, head in edges_bar:
        dmin = min(params[tail].d_con, params[head].d_con)
        rsum = params[tail].radius + params[head].radius
        dist2 = float(np.sum((x[tail] - x[head]) ** 2))
        slope = barrier.inv_beta_slope(dist2 - rsum**2, dmin**2 - rsum**2, p0.beta_col_bar)
        beta_col.append(slope * 2.0 * (x[tail] - x[head]))  # beta'_col,m * d iota_m / d x_m1
    eye = np.eye(3)
    u = np.kron(incidence(edges0, n), eye) @ (p0.mu_con * np.concatenate(beta_con)) + np.kron(
        incidence(edges_bar, n), eye
    ) @ (p0.mu_col * np.concatenate(beta_col))
    gamma = np.zeros(3 * n)
    gamma[3 * active : 3 * active + 3] = p0.mu_c * (x[active] - goals[active])
    g = np.concatenate([np.asarray(p.gravity) for p in params])
    hdiag = np.repeat(
        [a_hat[i] * params[i].fbar_scale * np.linalg.norm(x[i]) + params[i].mu for i in range(n)], 3
    )
    return (u - gamma + g - hdiag * v.reshape(-1)).reshape(n, 3)


@pytest.mark.parametrize("seed", range(8))
def test_sum_of_per_agent_laws_equals_vector_form(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 5
    d_con = np.array([4.0, 4.5, 4.0, 5.0, 4.2])
    params = [
        make_params(
            d_con=d_con[i],
            gravity=rng.normal(size=3),
            fbar_scale=1.0,
            bcol=1.5,
            bcon=0.7,
            mu_col=0.3,
            mu_con=0.2,
        )
        for i in range(n)
    ]
    x0 = PAPER_X0
    n0 = team_n0(x0, d_con)
    # move the team a bit, keeping it collision-free and the initial edges intact
    while True:
        x = x0 + 0.3 * rng.normal(size=x0.shape)
        dist = np.linalg.norm(x[:, None] - x[None], axis=2)
        ok = all(dist[i, j] > 2.0 for i, j in itertools.combinations(range(n), 2))
        ok &= all(dist[i, j] < min(d_con[i], d_con[j]) for i in range(n) for j in n0[i])
        if ok:
            break
    v = rng.normal(size=(n, 3))
    a_hat = rng.uniform(0, 2, size=n)
    goals = rng.normal(scale=10, size=(n, 3))
    active = seed % n
    edges0 = sorted({(min(i, j), max(i, j)) for i in range(n) for j in n0[i]})
    # orient some edges head-first: eq. (5) must not depend on the arbitrary tail/head choice
    edges0 = [(b, a) if m % 2 else (a, b) for m, (a, b) in enumerate(edges0)]
    edges_bar = edges0 + [
        e for e in itertools.combinations(range(n), 2) if e not in edges0 and e[::-1] not in edges0
    ]
    u_agents = team_inputs(params, x, v, a_hat, goals, active, n0)
    u_vec = vector_form(params, x, v, a_hat, goals, active, edges0, edges_bar)
    np.testing.assert_allclose(u_agents, u_vec, rtol=1e-10, atol=1e-10)


def test_overlap_or_edge_break_gives_nan_never_a_finite_input() -> None:
    p = make_params()
    zero = np.zeros(3)
    near = np.array([[1.9, 0.0, 0.0]])  # r_i + r_j = 2: overlap
    u = control_input(p, zero, zero, 0.0, zero, False, near, np.ones(1), np.full(1, 4.0), np.array([False]))
    assert np.all(np.isnan(u))
    far = np.array([[3.9, 0.0, 0.0]])  # initial edge with the neighbour's d_con = 3.5 < 3.9
    u = control_input(p, zero, zero, 0.0, zero, False, far, np.ones(1), np.full(1, 3.5), np.array([True]))
    assert np.all(np.isnan(u))
    # the same neighbour, not an initial one: no connectivity term, collision term on its plateau
    u = control_input(p, zero, zero, 0.0, zero, False, far, np.ones(1), np.full(1, 3.5), np.array([False]))
    np.testing.assert_array_equal(u, zero)


def test_goal_damping_and_gravity_terms() -> None:
    p = make_params(gravity=(0.0, 0.0, 9.81), mu_c=3.0, mu=25.0, fbar_scale=2.0)
    x = np.array([1.0, 2.0, 2.0])  # ||x|| = 3
    v = np.array([0.5, -1.0, 0.0])
    c = np.array([4.0, 2.0, 0.0])
    none = np.zeros((0, 3))
    empty = np.zeros(0)
    u = control_input(p, x, v, 0.5, c, True, none, empty, empty, np.zeros(0, dtype=bool))
    h = 0.5 * 2.0 * 3.0 + 25.0  # a_hat fbar(x) + mu
    np.testing.assert_allclose(u, -3.0 * (x - c) + np.array([0, 0, 9.81]) - h * v)
    u = control_input(p, x, v, 0.5, c, False, none, empty, empty, np.zeros(0, dtype=bool))
    np.testing.assert_allclose(u, np.array([0, 0, 9.81]) - h * v)


def test_params_reject_bad_values() -> None:
    with pytest.raises(ValueError, match="mu_c"):
        make_params(mu_c=0.0)
    with pytest.raises(ValueError, match="gravity"):
        make_params(gravity=(1.0, 2.0))
    p = make_params(radius=1.0, d_con=4.0)
    with pytest.raises(ValueError, match="d_con"):
        control_input(
            p,
            np.zeros(3),
            np.zeros(3),
            0.0,
            np.zeros(3),
            False,
            np.array([[2.5, 0, 0]]),
            np.array([1.0]),
            np.array([1.8]),
            np.array([False]),
        )


def test_adaptation_step() -> None:
    x = np.array([3.0, 0.0, 4.0])  # ||x|| = 5
    v = np.array([1.0, 2.0, 2.0])  # ||v||^2 = 9
    # eq. (4): mu_a fbar(x) ||v||^2 = 0.1 * (2 * 5) * 9
    assert adaptation_rate(0.1, 2.0, x, v) == pytest.approx(9.0)
    assert adapt(0.25, 0.1, 2.0, x, v, 0.01) == pytest.approx(0.25 + 0.09)


def lyapunov(params, inertia, a_true, x, v, a_hat, goal, active, n0) -> float:
    """V of the proof of Theorem 1, with the adaptation term written a_tilde^2 / (2 mu_a).

    The paper prints (1/2) * (1/(2 mu_a)) a_tilde^2, whose derivative a_tilde fbar ||v||^2 / 2 would
    not cancel the a_tilde fbar ||v||^2 the proof uses; a_tilde^2/(2 mu_a) is the one that does.
    """
    n = len(x)
    p = params[0]
    value = 0.5 * p.mu_c * float(np.sum((x[active] - goal) ** 2))
    for i in range(n):
        value += 0.5 * float(v[i] @ inertia[i] @ v[i])
        value += (a_hat[i] - a_true[i]) ** 2 / (2.0 * params[i].mu_a)
    for i, j in itertools.combinations(range(n), 2):
        dist2 = float(np.sum((x[i] - x[j]) ** 2))
        dmin = min(params[i].d_con, params[j].d_con)
        rsum = params[i].radius + params[j].radius
        value += p.mu_col * float(barrier.inv_beta(dist2 - rsum**2, dmin**2 - rsum**2, p.beta_col_bar))
        if j in n0[i]:
            value += p.mu_con * float(barrier.inv_beta(dmin**2 - dist2, dmin**2, p.beta_con_bar))
    return value


@pytest.mark.parametrize("a_bar", [None, 1.7], ids=["paper", "projection"])
def test_lyapunov_function_does_not_increase_along_closed_loop(a_bar: float | None) -> None:
    """Under eq. (4) and under its projection (a_bar 1.7: a_in = 1.53 above every a_i, and the
    estimates reach the layer), V decreases by the proof's dissipation plus, for the projection,
    the module doc's term c(a_hat) (a_hat - a_i) fbar ||v||^2."""
    n = 5
    rng = np.random.default_rng(3)
    b = rng.uniform(1, 2, size=n)
    alpha = rng.uniform(0.5, 1.5, size=n)
    w1, w2 = rng.uniform(1, 2, size=n), rng.uniform(1, 2, size=n)
    gravity = np.tile([0.0, 0.0, -9.81], (n, 1)) * b[:, None]
    fbar_scale = 1.0
    params = [
        make_params(gravity=tuple(gravity[i]), mu=2.0, mu_col=0.5, mu_con=0.5, fbar_scale=fbar_scale)
        for i in range(n)
    ]
    dyn = team_from_arrays(b, gravity, alpha, w1, w2)
    period = 0.002
    integ = HeldInputIntegrator(dyn, period, period / 2)
    x = PAPER_X0.copy()
    # agent 2 (row 1) is active; start moving so collision/connectivity terms matter
    v = rng.normal(scale=1.5, size=(n, 3))
    a_hat = np.zeros(n)
    bounds = None if a_bar is None else ProjectionBounds(0.0, a_bar)
    laws = [AdaptationLaw(params[i].mu_a, fbar_scale, bounds) for i in range(n)]
    d_con = np.full(n, 4.0)
    n0 = team_n0(x, d_con)
    active = 1
    goals = np.tile([-5.0, 0.0, 5.0], (n, 1))
    a_true = np.abs(alpha) / fbar_scale  # ||f_i|| <= a_i fbar_i(x_i) ||v_i||
    inertia = dyn.inertia
    values = [lyapunov(params, inertia, a_true, x, v, a_hat, goals[active], active, n0)]
    dissipated = 0.0
    reached = 0.0
    state = np.stack((x, v))
    for k in range(1500):
        x, v = state
        u = team_inputs(params, x, v, a_hat, goals, active, n0)
        # continuous dV/dt = -sum_i (mu_i + a_i fbar_i + v_i.f_i / ||v_i||^2) ||v_i||^2
        #                  = -sum_i (mu_i + alpha_i ||x_i|| (1 + sin(w1_i t + w2_i))) ||v_i||^2
        rate = params[0].mu + alpha * np.linalg.norm(x, axis=1) * (1 + np.sin(w1 * k * period + w2))
        dissipated += period * float(rate @ np.sum(v * v, axis=1))
        if bounds is not None:
            # the projection's own term of dV/dt (adaptation module doc), >= 0 here since a_i <= a_in
            fbar = fbar_scale * np.linalg.norm(x, axis=1)
            fades = np.array([fade(bounds, a) for a in a_hat])
            dissipated += period * float(np.sum(fades * (a_hat - a_true) * fbar * np.sum(v * v, axis=1)))
        a_hat = np.array([laws[i].step(a_hat[i], x[i], v[i], period) for i in range(n)])
        reached = max(reached, float(a_hat.max()))
        state = integ.advance(k * period, state, u)
        values.append(lyapunov(params, inertia, a_true, state[0], state[1], a_hat, goals[active], active, n0))
    values = np.array(values)
    assert np.all(np.isfinite(values))
    increments = np.diff(values)
    # the sampled (zero-order-hold) loop deviates from the continuous one by O(T) per period;
    # any real increase (sign error, missing term) would be O(1) per unit time
    assert increments.max() <= 1e-3 * values[0] * period, increments.max()
    # and it decreases by the dissipation of the proof (rectangle rule at the sampled states)
    assert values[0] - values[-1] == pytest.approx(dissipated, rel=0.02)
    assert values[-1] < 0.9 * values[0]
    if bounds is not None:
        assert bounds.inner < reached <= bounds.bar  # the projection acted


def test_params_from_scenario_like_spec() -> None:
    from types import SimpleNamespace

    agent = SimpleNamespace(radius=0.5, d_con=3.0, gravity=np.array([0.0, 0.0, -2.0]), fbar_scale=2.0)
    gains = SimpleNamespace(
        mu_c=3.0, mu=25.0, mu_a=0.1, mu_con=0.2, mu_col=0.3, beta_col_bar=1.5, beta_con_bar=2.5
    )
    p = ControlParams.from_spec(agent, gains)
    assert (p.radius, p.d_con, p.gravity, p.fbar_scale) == (0.5, 3.0, (0.0, 0.0, -2.0), 2.0)
    assert (p.mu_c, p.mu, p.mu_a, p.mu_con, p.mu_col) == (3.0, 25.0, 0.1, 0.2, 0.3)
    assert (p.beta_col_bar, p.beta_con_bar) == (1.5, 2.5)
    assert p == ControlParams.from_spec(agent, gains) and hash(p) == hash(
        ControlParams.from_spec(agent, gains)
    )


def test_pair_cache_gives_the_uncached_input_and_serves_one_agent() -> None:
    rng = np.random.default_rng(11)
    p = make_params()
    cache = PairCache()
    x = np.zeros(3)
    v = rng.normal(size=3)
    sets = {}
    for k in (1, 2, 3):
        angles = rng.uniform(0, 2 * np.pi, k)
        sets[k] = (
            np.stack([3.0 * np.cos(angles), 3.0 * np.sin(angles), np.zeros(k)], axis=1),
            rng.uniform(0.5, 1.0, k),
            np.full(k, 4.0),
            np.arange(k) % 2 == 0,
        )
    for k in (1, 2, 3, 2, 1, 3):  # the second time a sensed set comes from the cache
        pos, radii, d_con, mask = sets[k]
        fresh = control_input(p, x, v, 0.7, np.ones(3), True, pos, radii, d_con, mask)
        cached = control_input(p, x, v, 0.7, np.ones(3), True, pos, radii, d_con, mask, cache)
        np.testing.assert_array_equal(cached, fresh)
        assert np.all(np.isfinite(cached))
    with pytest.raises(ValueError, match="one agent's ControlParams"):
        control_input(make_params(radius=0.5), x, v, 0.7, np.ones(3), True, pos, radii, d_con, mask, cache)
