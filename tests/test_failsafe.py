"""The onboard failsafe law (`ltl_coord_core.control.failsafe`): its stated stopping distance and
decay under the agent's own model's bounds, and the simulator's integration of it on every RK4
sub-step (against the closed-form solution of the linear ODE it makes)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ltl_coord_core.control.failsafe import FailsafeDesign, energy, force
from ltl_coord_core.sim.dynamics import team_from_arrays
from ltl_coord_core.sim.integrator import Braked, HeldInputIntegrator

PERIOD = 0.01  # [s] T (the paper's)
HELD_AGE = 0.05  # [s]
LOOP_STEP = 0.01  # [s] the paper's integration step


def _braked_run(b, g, alpha, w1, w2, law, x_hold, x, v, h, steps):
    """The test's own RK4 of eq. (1) under the law (not the project's integrator): positions and
    velocities after each step of h [s]."""
    binv = np.linalg.inv(b)

    def rhs(t, y):
        xx, vv = y[:3], y[3:]
        f = alpha * np.linalg.norm(xx) * math.sin(w1 * t + w2) * vv  # section IV's f_i
        u = force(law, x_hold, xx, vv)
        return np.concatenate((vv, binv @ (u - f - g)))

    y = np.concatenate((x, v))
    out = [y.copy()]
    t = 0.0
    for _ in range(steps):
        k1 = rhs(t, y)
        k2 = rhs(t + h / 2, y + h / 2 * k1)
        k3 = rhs(t + h / 2, y + h / 2 * k2)
        k4 = rhs(t + h, y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += h
        out.append(y.copy())
    arr = np.array(out)
    return arr[:, :3], arr[:, 3:]


vec = st.tuples(*[st.floats(-1.0, 1.0)] * 3).map(np.array)


@settings(max_examples=40, deadline=None)
@given(
    b=st.floats(0.5, 5.0),
    anisotropy=st.floats(1.0, 2.0),
    alpha=st.floats(0.0, 2.0),
    w=st.tuples(st.floats(0.5, 3.0), st.floats(0.0, 6.3)),
    x=st.tuples(*[st.floats(-12.0, 12.0)] * 3).map(np.array),
    v_dir=vec,
    speed=st.floats(0.0, 3.0),
    accel=st.floats(0.0, 30.0),
    extra=vec,
    margin=st.one_of(st.floats(0.005, 5.0), st.just(math.inf)),
)
def test_braked_robot_stays_within_its_stated_stopping_distance_and_its_speed_decays(
    b, anisotropy, alpha, w, x, v_dir, speed, accel, extra, margin
) -> None:
    inertia = np.diag([b, b * anisotropy, b])
    gravity = inertia @ np.array([0.0, 0.0, -9.81])
    design = FailsafeDesign(inertia, gravity, alpha, HELD_AGE, PERIOD, LOOP_STEP)
    norm = np.linalg.norm(v_dir)
    v = v_dir / norm * speed if norm > 1e-9 else np.zeros(3)
    law = design.law(x, v, accel, margin)
    # any admissible state at engagement: |v_e| <= |v| + A tau, |x_e - x| <= V tau
    tau = HELD_AGE + PERIOD
    v_bound = speed + accel * tau
    n_extra = np.linalg.norm(extra)
    dv = extra / n_extra * min(n_extra, 1.0) * accel * tau if n_extra > 1e-9 else np.zeros(3)
    v_e = v + dv
    x_e = x + v_e * tau * 0.5
    h = 1e-3
    xs, vs = _braked_run(inertia, gravity, alpha, w[0], w[1], law, x_e, x_e, v_e, h, 3000)
    lam_max, lam_min = b * anisotropy, b
    # |x - x_hold| <= D (the stated distance) at every sample
    reach = np.linalg.norm(xs - x_e, axis=1)
    assert reach.max() <= law.stop_distance * (1 + 1e-6) + 1e-12, (reach.max(), law)
    # E never grows (energy argument), and the speed stays within V sqrt(lambda_max / lambda_min)
    e = np.array([energy(inertia, law.k_p, x_e, xi, vi) for xi, vi in zip(xs, vs)])
    assert np.all(np.diff(e) <= 1e-9 * max(e[0], 1e-12)), np.diff(e).max()
    speeds = np.linalg.norm(vs, axis=1)
    assert speeds.max() <= v_bound * math.sqrt(lam_max / lam_min) * (1 + 1e-9) + 1e-12
    # the speed decays: after 3 s it is a fraction of what it was at engagement
    if np.linalg.norm(v_e) > 1e-6:
        assert speeds[-1] <= 0.5 * np.linalg.norm(v_e), (speeds[-1], np.linalg.norm(v_e), law)
        assert e[-1] < e[0]


def test_stated_distance_is_the_quarter_margin_target_when_the_loop_allows() -> None:
    """Independent arithmetic: b = 1, no uncertainty, at rest at the origin with A = 0 and margin
    0.4 m: V = 0 so K_p is its floor lambda MIN_RATE^2 = 4 N/m, D = 0; with speed 1 m/s, V = 1,
    target 0.1 m, K_p = 1 * (1 / 0.1)^2 = 100 N/m, K_v = 2 sqrt(100) = 20 N*s/m."""
    design = FailsafeDesign(np.eye(3), (0.0, 0.0, -9.81), 0.0, HELD_AGE, PERIOD, LOOP_STEP)
    law = design.law(np.zeros(3), np.zeros(3), 0.0, 0.4)
    assert law.k_p == 4.0 and law.stop_distance == 0.0 and law.k_v == 4.0
    law = design.law(np.zeros(3), np.array([1.0, 0.0, 0.0]), 0.0, 0.4)
    assert math.isclose(law.k_p, 100.0) and math.isclose(law.k_v, 20.0)
    assert math.isclose(law.stop_distance, 0.1)
    assert law.gravity == (0.0, 0.0, -9.81)


def test_stiffness_cap_states_the_longer_distance_it_gives() -> None:
    """A 1 mm margin asks for K_p = (V / 0.25 mm)^2: far past K_v <= lambda_min / h; the law keeps
    K_v within the cap and states D = V sqrt(lambda / K_p) for the K_p it uses."""
    design = FailsafeDesign(np.eye(3), (0.0, 0.0, 0.0), 0.0, HELD_AGE, PERIOD, LOOP_STEP)
    law = design.law(np.zeros(3), np.array([1.0, 0.0, 0.0]), 0.0, 1e-3)
    assert law.k_v <= 1.0 / LOOP_STEP * (1 + 1e-9)
    assert law.k_v > 0.99 / LOOP_STEP
    assert math.isclose(law.stop_distance, 1.0 * math.sqrt(1.0 / law.k_p))
    assert law.stop_distance > 0.25e-3


def test_integrator_applies_the_law_on_every_substep_as_the_linear_ode_solution() -> None:
    """No uncertainty, B = b I, g compensated: b e'' + K_v e' + K_p e = 0 from e = 0, e' = v0. Its
    closed form (distinct real roots r1, r2: e = v0 (e^{r1 t} - e^{r2 t}) / (r1 - r2)) against the
    simulator's integration of the braked row, with a second, free row held at zero force."""
    b, kv, kp = 1.5, 30.0, 60.0
    params = team_from_arrays(
        [b, 1.0], [[0.0, 0.0, -b * 9.81], [0.0, 0.0, 0.0]], [0.0, 0.0], [1.0, 1.0], [0.0, 0.0]
    )
    integ = HeldInputIntegrator(params, 0.01, 0.001)
    x_hold = (1.0, 2.0, 3.0)
    v0 = np.array([0.3, -0.2, 0.5])
    state = np.zeros((2, 2, 3))
    state[0, 0] = x_hold
    state[1, 0] = v0
    braked = Braked((0,), ((0.0, 0.0, -b * 9.81),), (kv,), (kp,), (x_hold,))
    u = np.zeros((2, 3))
    t = 0.0
    for _ in range(50):
        state = integ.advance(t, state, u, None, None, braked)
        t += 0.01
    disc = math.sqrt(kv * kv - 4 * b * kp)
    r1, r2 = (-kv + disc) / (2 * b), (-kv - disc) / (2 * b)
    e = v0 * (math.exp(r1 * t) - math.exp(r2 * t)) / (r1 - r2)
    de = v0 * (r1 * math.exp(r1 * t) - r2 * math.exp(r2 * t)) / (r1 - r2)
    assert np.allclose(state[0, 0] - np.array(x_hold), e, atol=1e-9)
    assert np.allclose(state[1, 0], de, atol=1e-8)
    assert np.array_equal(state[:, 1], np.zeros((2, 3)))  # the free row, zero force and g = 0
    # the reference path (a right-hand side other than eq. (1)'s fast one) gives the same
    from ltl_coord_core.sim.dynamics import dynamics

    ref = HeldInputIntegrator(params, 0.01, 0.001, rhs=lambda t, s, u, p: dynamics(t, s, u, p))
    s2 = np.zeros((2, 2, 3))
    s2[0, 0] = x_hold
    s2[1, 0] = v0
    t = 0.0
    for _ in range(50):
        s2 = ref.advance(t, s2, u, None, None, braked)
        t += 0.01
    assert np.allclose(s2, state, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(
    k=st.integers(0, 4),
    data=st.data(),
)
def test_the_margin_the_law_uses_is_the_hold_rules_smallest_margin(k, data):
    """The agent takes the margin of its failsafe law from its sample-time rule's last request;
    against the vectorised restatement (`smallest_margin`)."""
    from ltl_coord_core.control.failsafe import smallest_margin
    from ltl_coord_core.control.sample_time import SampleTimeRule

    coords = st.floats(-6.0, 6.0)
    x = np.array(data.draw(st.tuples(coords, coords, coords)))
    pos = np.array([data.draw(st.tuples(coords, coords, coords)) for _ in range(k)]).reshape(k, 3)
    radii = np.array([data.draw(st.floats(0.1, 1.0)) for _ in range(k)])
    d_cons = np.array([data.draw(st.floats(3.0, 8.0)) for _ in range(k)])
    initial = np.array([data.draw(st.booleans()) for _ in range(k)], dtype=bool)
    rule = SampleTimeRule(PERIOD, 0.5, 4.0, np.eye(3), (0.0, 0.0, -9.81), 1.0)
    rule.request(0, x, np.zeros(3), np.zeros(3), pos, np.zeros((k, 3)), radii, d_cons, initial)
    want = smallest_margin(x, 0.5, 4.0, pos, radii, d_cons, initial)
    assert (
        rule.last_margin == pytest.approx(want, rel=1e-12, abs=1e-12) if k else rule.last_margin == math.inf
    )


@pytest.mark.parametrize("held_age_max", [0.05, 0.5])
def test_an_agent_states_its_distance_for_the_runs_held_age(scenario, plans, held_age_max) -> None:
    """The agent's law assumes the delay the simulator really allows before it engages:
    tau = held_age_max + T (module doc), so a longer hold states a longer stopping distance."""
    from ltl_coord_core.agent_session import AgentSession
    from ltl_coord_core.clock import SteadyClock

    session = AgentSession.from_scenario(scenario, 1, plans[1], SteadyClock(), held_age_max=held_age_max)
    assert session.core.failsafe.tau == pytest.approx(held_age_max + scenario.simulation.control_period)


def test_the_orchestrator_hands_the_agents_the_runs_held_age(tmp_path) -> None:
    from ltl_coord_cli.launch.node_commands import agent_command

    cmd = agent_command(1, tmp_path / "s.yaml", "realtime", held_age_max=0.3)
    assert cmd[cmd.index("held_age_max:=0.3") - 1] == "-p"
    assert not any(a.startswith("held_age_max:=") for a in agent_command(1, tmp_path / "s.yaml"))
