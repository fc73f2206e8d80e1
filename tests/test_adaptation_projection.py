"""The bounded adaptation law (`ltl_coord_core.control.adaptation`): the projection of eq. (4).

Expected values come from the module doc's definitions re-derived here: the fade c(a) written out
piecewise, the projected ODE integrated numerically by a fine RK4, the paper's step by `adapt`.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from ltl_coord_core.control.adaptation import (
    LAYER,
    AdaptationLaw,
    ProjectionBounds,
    adapt,
    adapt_projected,
    adaptation_rate,
    projection_term,
)
from ltl_coord_core.scenario import default_scenario_path, parse_scenario
from ltl_coord_core.sim.inprocess import run_inprocess

finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False, allow_infinity=False)
vectors = st.lists(finite, min_size=3, max_size=3)
lows = st.floats(min_value=0.0, max_value=50.0)
widths = st.floats(min_value=1e-3, max_value=100.0)
gains = st.floats(min_value=1e-9, max_value=1e3)
periods = st.floats(min_value=1e-6, max_value=10.0)
fractions = st.floats(min_value=0.0, max_value=1.0)


def c_of(low: float, bar: float, a: float) -> float:
    """c(a) of the module doc, written out: 0 below a_in = bar - 0.1 (bar - low), linear to 1 at bar."""
    inner = bar - 0.1 * (bar - low)
    if a <= inner:
        return 0.0
    if a >= bar:
        return 1.0
    return (a - inner) / (bar - inner)


def ode_step(low: float, bar: float, a: float, rate: float, period: float, n: int = 4000) -> float:
    """da/dt = (1 - c(a)) rate over `period`, by RK4 with n steps (the oracle of the closed form)."""
    h = period / n

    def f(y: float) -> float:
        return (1.0 - c_of(low, bar, y)) * rate

    for _ in range(n):
        k1 = f(a)
        k2 = f(a + 0.5 * h * k1)
        k3 = f(a + 0.5 * h * k2)
        k4 = f(a + h * k3)
        a += h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return a


@settings(max_examples=400, deadline=None)
@given(lows, widths, fractions, vectors, vectors, gains, st.floats(0.0, 1e3), periods, st.integers(1, 40))
def test_estimate_never_leaves_its_bounds(low, width, where, x, v, mu_a, fbar_scale, period, steps) -> None:
    bounds = ProjectionBounds(low, low + width)
    law = AdaptationLaw(mu_a, fbar_scale, bounds)
    a = low + where * width
    for _ in range(steps):
        nxt = law.step(a, x, v, period)
        assert low <= nxt <= bounds.bar
        assert nxt >= a  # the projected rate is >= 0, like eq. (4)'s
        a = nxt


@settings(max_examples=300, deadline=None)
@given(lows, widths, fractions, vectors, vectors, gains, st.floats(1e-3, 1e3), periods)
def test_equal_to_the_papers_law_below_the_layer(low, width, where, x, v, mu_a, fbar_scale, period) -> None:
    bounds = ProjectionBounds(low, low + width)
    a = low + where * width
    paper = adapt(a, mu_a, fbar_scale, x, v, period)
    assume(paper <= bounds.inner)
    # bit for bit: the same float operations as eq. (4)
    assert AdaptationLaw(mu_a, fbar_scale, bounds).step(a, x, v, period) == paper
    assert AdaptationLaw(mu_a, fbar_scale, None).step(a, x, v, period) == paper


@settings(max_examples=300, deadline=None)
@given(lows, widths, fractions, fractions, st.floats(0.0, 1e3), gains)
def test_lyapunov_term_of_the_projection_is_not_positive(low, width, where, truth, rate, mu_a) -> None:
    bar = low + width
    bounds = ProjectionBounds(low, bar)
    a_hat = low + where * width
    a_true = truth * bounds.inner  # a_i inside the bounds: 0 <= a_i <= a_in
    term = projection_term(bounds, a_hat, a_true, rate, mu_a)
    assert term <= 0.0
    # the module doc's form: -c(a_hat) (a_hat - a_i) y / mu_a
    expected = -c_of(low, bar, a_hat) * (a_hat - a_true) * rate / mu_a
    assert term == pytest.approx(expected, rel=1e-9, abs=1e-12 * (1 + abs(expected)))


@settings(max_examples=200, deadline=None)
@given(lows, widths, fractions, fractions, st.floats(0.0, 1e3), periods)
def test_a_sample_step_moves_the_estimate_no_farther_from_the_truth(
    low, width, where, truth, rate, period
) -> None:
    """The discrete counterpart of the Lyapunov term: with a_i <= a_in, |a_hat(t_{k+1}) - a_i| is at
    most what eq. (4)'s step gives, so V's adaptation term grows no more than under the paper's law."""
    bounds = ProjectionBounds(low, low + width)
    a = low + where * width
    a_true = truth * bounds.inner
    projected = adapt_projected(bounds, a, rate, period)
    paper = a + period * rate
    assert abs(projected - a_true) <= abs(paper - a_true) * (1 + 1e-12)


@pytest.mark.parametrize(
    ("low", "bar", "a", "rate", "period"),
    [
        (0.0, 8.0, 7.0, 30.0, 0.01),  # crosses into the layer during the period
        (0.0, 8.0, 7.5, 30.0, 0.01),  # starts inside the layer
        (0.0, 8.0, 0.0, 1.0, 10.0),  # from the low bound, through the layer in one long hold
        (1.0, 2.0, 1.85, 0.3, 0.5),
        (0.0, 8.0, 7.9, 2.0, 0.2),
        (0.0, 8.0, 7.2, 0.0, 0.01),  # no rate: stays
    ],
)
def test_closed_form_step_matches_the_integrated_ode(low, bar, a, rate, period) -> None:
    bounds = ProjectionBounds(low, bar)
    assert adapt_projected(bounds, a, rate, period) == pytest.approx(
        ode_step(low, bar, a, rate, period), abs=1e-9
    )


def test_step_is_continuous_at_the_layer_edge() -> None:
    bounds = ProjectionBounds(0.0, 8.0)
    rate, period = 10.0, 0.01
    edge = bounds.inner - period * rate  # the paper's step lands on a_in from here
    below = adapt_projected(bounds, math.nextafter(edge, -math.inf), rate, period)
    above = adapt_projected(bounds, math.nextafter(edge, math.inf), rate, period)
    assert below <= bounds.inner <= above
    assert above - below < 1e-12


def test_extreme_rates_end_at_the_bound() -> None:
    bounds = ProjectionBounds(0.0, 8.0)
    assert adapt_projected(bounds, 3.0, math.inf, 0.01) == 8.0
    assert adapt_projected(bounds, 3.0, 1e300, 1.0) == 8.0
    # a value above a_bar (not reachable by the law) is brought back to it
    assert adapt_projected(bounds, 9.0, 1.0, 0.01) == 8.0


def test_bounds_reject_an_empty_range() -> None:
    for low, bar in [(1.0, 1.0), (2.0, 1.0), (-1.0, 1.0), (0.0, math.inf), (math.nan, 1.0)]:
        with pytest.raises(ValueError):
            ProjectionBounds(low, bar)


def test_layer_width() -> None:
    bounds = ProjectionBounds(1.0, 11.0)
    assert bounds.delta == pytest.approx(LAYER * 10.0)
    assert bounds.inner == pytest.approx(11.0 - LAYER * 10.0)


def test_law_uses_eq4_rate() -> None:
    x = np.array([3.0, 0.0, 4.0])  # ||x|| = 5
    v = np.array([1.0, 2.0, 2.0])  # ||v||^2 = 9
    bounds = ProjectionBounds(0.0, 8.0)
    # deep in the layer: the closed form with y = 0.1 * 2 * 5 * 9 = 9
    a = 7.5
    expected = 8.0 - (8.0 - a) * math.exp(-0.01 * 9.0 / 0.8)
    assert adaptation_rate(0.1, 2.0, x, v) == pytest.approx(9.0)
    assert AdaptationLaw(0.1, 2.0, bounds).step(a, x, v, 0.01) == pytest.approx(expected, rel=1e-14)


def _fast_adaptation_scenario(law: str):
    """The paper scenario with a tenfold adaptation gain and, for the projection, a_bar = 2.5
    (inner edge 2.25, just above the uncertainty bound a_i < 2): agent 1 reaches it within 60 s."""
    d = yaml.safe_load(default_scenario_path().read_text())
    d["gains"]["mu_a"] = 1.0
    d["gains"]["adaptation"] = law
    if law == "projection":
        d["agent_defaults"]["a_bar"] = 2.5
    return parse_scenario(yaml.safe_dump(d))


def test_a_run_whose_bound_is_reached_keeps_the_estimate_there_and_every_invariant(plans) -> None:
    bounded = run_inprocess(_fast_adaptation_scenario("projection"), duration=60.0, plans=plans)
    s = bounded.summary
    assert s["ok"] and not s["collisions"] and not s["connectivity_breaks"] and not s["non_finite"]
    a = np.asarray(bounded.trajectory["a_hat"])
    assert np.isfinite(a).all()
    assert a.max() <= 2.5 and np.all(np.diff(a, axis=0) >= 0.0)
    assert 2.5 - s["a_hat_final"]["1"] < 1e-3  # agent 1's estimate sits at its bound
    assert s["goals_reached"] >= 1
    # the same gain under eq. (4) goes past the bound: the projection is what held it
    paper = run_inprocess(_fast_adaptation_scenario("paper"), duration=60.0, plans=plans)
    assert paper.summary["a_hat_max"] > 2.6
