"""Barrier functions beta_col / beta_con (paper section III-B): shape, junction, derivatives."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ltl_coord_core.control import barrier

ranges = st.floats(min_value=0.1, max_value=100.0)
plateaus = st.floats(min_value=0.01, max_value=50.0)


def test_value_at_zero_is_zero_and_plateau_beyond_d() -> None:
    d, bb = 12.0, 2.5
    assert barrier.beta(0.0, d, bb) == 0.0
    np.testing.assert_array_equal(barrier.beta([d, 1.5 * d, 1e9], d, bb), [bb, bb, bb])
    np.testing.assert_array_equal(barrier.beta_slope([d, 3 * d], d, bb), [0.0, 0.0])
    np.testing.assert_array_equal(barrier.inv_beta_slope([d, 3 * d], d, bb), [0.0, 0.0])


def test_closed_form_matches_definition() -> None:
    # theta(x) = bb (2 x/d - (x/d)^2), worked by hand: d = 8, bb = 2, x = 2 -> 2 * (0.5 - 0.0625)
    assert barrier.beta(2.0, 8.0, 2.0) == pytest.approx(0.875)
    # theta'(x) = 2 bb (1 - x/d) / d = 4 * 0.75 / 8
    assert barrier.beta_slope(2.0, 8.0, 2.0) == pytest.approx(0.375)
    # d(1/beta)/dx = -theta'/theta^2
    assert barrier.inv_beta_slope(2.0, 8.0, 2.0) == pytest.approx(-0.375 / 0.875**2)


@given(d=ranges, bb=plateaus)
def test_junction_is_c1(d: float, bb: float) -> None:
    eps = 1e-7 * d
    left = float(barrier.beta(d - eps, d, bb))
    right = float(barrier.beta(d + eps, d, bb))
    assert abs(left - bb) <= 1e-9 * bb and right == bb
    # one-sided difference quotients on both sides of the junction tend to 0 (slope of the plateau)
    h = 1e-4 * d
    left_slope = (barrier.beta(d, d, bb) - barrier.beta(d - h, d, bb)) / h
    right_slope = (barrier.beta(d + h, d, bb) - barrier.beta(d, d, bb)) / h
    assert abs(left_slope) <= 1e-3 * bb / d and right_slope == 0.0
    assert abs(float(barrier.beta_slope(d - eps, d, bb))) <= 1e-6 * bb / d


@given(d=ranges, bb=plateaus)
def test_strictly_increasing_then_constant_and_in_range(d: float, bb: float) -> None:
    x = np.linspace(0.0, d, 2001)
    b = barrier.beta(x, d, bb)
    assert np.all(np.diff(b[:-1]) > 0)
    assert np.all((b >= 0) & (b <= bb))
    assert np.all(barrier.beta_slope(x[:-1], d, bb) > 0)
    beyond = barrier.beta(np.linspace(d, 10 * d, 50), d, bb)
    assert np.all(beyond == bb)


@settings(max_examples=200)
@given(d=ranges, bb=plateaus, frac=st.floats(min_value=0.01, max_value=1.5))
def test_slopes_match_central_differences(d: float, bb: float, frac: float) -> None:
    x = frac * d
    if abs(x - d) < 1e-3 * d:
        return  # the second derivative jumps at the junction; central differences straddle it
    h = 1e-6 * d
    fd = (barrier.beta(x + h, d, bb) - barrier.beta(x - h, d, bb)) / (2 * h)
    assert float(barrier.beta_slope(x, d, bb)) == pytest.approx(float(fd), rel=1e-5, abs=1e-9 * bb / d)
    fd_inv = (barrier.inv_beta(x + h, d, bb) - barrier.inv_beta(x - h, d, bb)) / (2 * h)
    got = float(barrier.inv_beta_slope(x, d, bb))
    assert got == pytest.approx(float(fd_inv), rel=1e-5, abs=1e-9 / (bb * d))


def test_broken_invariant_is_never_a_finite_value() -> None:
    d, bb = 12.0, 1.0
    assert np.isnan(barrier.beta(-1e-12, d, bb))
    assert np.isnan(barrier.beta_slope(-0.5, d, bb))
    assert np.isnan(barrier.inv_beta(-3.0, d, bb))
    assert barrier.inv_beta(0.0, d, bb) == np.inf
    assert np.all(np.isnan(barrier.inv_beta_slope([0.0, -1.0, np.nan], d, bb)))
    assert np.isnan(barrier.beta(np.nan, d, bb))


def test_edge_arguments_from_geometry() -> None:
    # two agents r = 1 at distance 2.5, d_con_min = 4: iota = 6.25 - 4, d_col = 16 - 4 = 12
    dist2, rsum, dmin = 2.5**2, 2.0, 4.0
    s = 2.25 / 12.0
    assert barrier.beta_col(dist2, rsum, dmin, 3.0) == pytest.approx(3.0 * (2 * s - s * s))
    # eta = 16 - 6.25, range 16
    s = 9.75 / 16.0
    assert barrier.beta_con(dist2, dmin, 0.5) == pytest.approx(0.5 * (2 * s - s * s))
    # touching spheres: beta_col = 0; edge exactly at d_con_min: beta_con = 0
    assert barrier.beta_col(4.0, 2.0, 4.0, 1.0) == 0.0
    assert barrier.beta_con(16.0, 4.0, 1.0) == 0.0


def test_pair_values_match_scalar_form() -> None:
    pos = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [0.0, 0.0, 2.5]])
    radii = np.array([1.0, 0.5, 1.0])
    d_con = np.array([4.0, 3.5, 5.0])
    pairs = np.array([[0, 1], [0, 2], [1, 2]])
    col = barrier.pair_barrier_values(pos, radii, d_con, pairs, 2.0, "col")
    con = barrier.pair_barrier_values(pos, radii, d_con, pairs, 2.0, "con")
    for m, (i, j) in enumerate(pairs):
        dist2 = float(np.sum((pos[i] - pos[j]) ** 2))
        dmin = min(d_con[i], d_con[j])
        assert col[m] == pytest.approx(barrier.beta_col(dist2, radii[i] + radii[j], dmin, 2.0))
        np.testing.assert_allclose(con[m], barrier.beta_con(dist2, dmin, 2.0), rtol=1e-12)
    # pair (1, 2): distance sqrt(15.25) > d_con_min = 3.5: plateau for col, NaN (broken) for con
    assert col[2] == 2.0 and np.isnan(con[2])
    with pytest.raises(ValueError, match="kind"):
        barrier.pair_barrier_values(pos, radii, d_con, pairs, 2.0, "both")
