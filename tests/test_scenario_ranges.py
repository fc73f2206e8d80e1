"""Scenario numbers outside what the paper's assumptions and double precision allow are refused
with the key and the stated range (each was accepted and the run then failed or ended non-finite)."""

from __future__ import annotations

import pytest

from test_scenario import base, error_of, parse


def _agent_default(key: str, value: object) -> dict:
    d = base()
    d["agent_defaults"][key] = value
    return d


def test_negative_a_hat0_is_refused():
    d = base()
    d["simulation"]["a_hat0"] = -1e6
    assert error_of(d) == ("simulation.a_hat0", "must be in [0, 1e+06], got -1e+06")


def test_a_hat0_zero_and_positive_accepted():
    for value in (0.0, 2.5):
        d = base()
        d["simulation"]["a_hat0"] = value
        assert parse(d).simulation.a_hat0 == value


def test_agent_id_above_uint32_is_refused():
    d = base()
    d["agents"][0]["id"] = 2**32
    assert error_of(d) == ("agents[0].id", "must be in [1, 4294967295] (uint32), got 4294967296")


def test_agent_id_at_uint32_max_is_accepted():
    d = base()
    d["agents"][2]["id"] = 2**32 - 1
    assert max(a.id for a in parse(d).agents) == 2**32 - 1


def test_seed_above_uint32_is_refused():
    d = base()
    d["simulation"]["seed"] = 2**64
    key, message = error_of(d)
    assert key == "simulation.seed" and "[0, 4294967295]" in message


@pytest.mark.parametrize(
    "gain", ["mu_c", "mu", "mu_a", "mu_con", "mu_col", "beta_col_bar", "beta_con_bar", "beta"]
)
def test_huge_gains_are_refused(gain):
    d = base()
    d["gains"][gain] = 1e308
    assert error_of(d) == (f"gains.{gain}", "must be in (0, 1e+06], got 1e+308")


@pytest.mark.parametrize(
    "key, value, where, message",
    [
        (
            "gravity",
            [0.0, 0.0, 1e308],
            "agent_defaults.gravity[2]",
            "must be in [-1e+06, 1e+06] N, got 1e+308",
        ),
        (
            "gravity",
            {"acceleration": [0.0, 0.0, -1e308]},
            "agent_defaults.gravity.acceleration[2]",
            "must be in [-1000, 1000] m/s^2, got -1e+308",
        ),
        ("d_con", 1e308, "agent_defaults.d_con", "must be in (0, 10000] m, got 1e+308"),
        ("radius", 1e308, "agent_defaults.radius", "must be in (0, 100] m, got 1e+308"),
        ("inertia", 1e308, "agent_defaults.inertia", "must be in [0.001, 10000] kg, got 1e+308"),
        ("inertia", 1e-9, "agent_defaults.inertia", "must be in [0.001, 10000] kg, got 1e-09"),
        ("fbar_scale", 1e308, "agent_defaults.fbar_scale", "must be in (0, 1000], got 1e+308"),
        (
            "uncertainty",
            {"alpha": 1e308, "w1": 1.0, "w2": 1.0},
            "agent_defaults.uncertainty.alpha",
            "must be in [0, 1000] 1/s, got 1e+308",
        ),
        (
            "uncertainty",
            {"alpha": 1.0, "w1": {"random": [1.0, 1e308]}, "w2": 1.0},
            "agent_defaults.uncertainty.w1.random[1]",
            "must be in [-10000, 10000] rad/s, got 1e+308",
        ),
    ],
)
def test_huge_agent_numbers_are_refused_with_their_range(key, value, where, message):
    assert error_of(_agent_default(key, value)) == (where, message)


def test_huge_coordinates_are_refused():
    d = base()
    d["points"]["c1"] = [1e308, 0.0, 0.0]
    assert error_of(d) == ("points.c1[0]", "must be in [-10000, 10000] m, got 1e+308")


def test_huge_control_period_is_refused():
    d = base()
    d["simulation"]["control_period"] = 1e308
    assert error_of(d) == ("simulation.control_period", "must be in [1e-06, 10] s, got 1e+308")


def test_huge_duration_is_refused():
    d = base()
    d["simulation"]["duration"] = 1e12
    assert error_of(d) == ("simulation.duration", "must be in (0, 1e+06] s, got 1e+12")


def test_too_many_substeps_are_refused():
    d = base()
    d["simulation"]["control_period"] = 1.0
    d["simulation"]["integration_step"] = 1e-5
    key, message = error_of(d)
    assert key == "simulation.integration_step" and "100000 sub-steps, over the limit of 10000" in message


def test_inertia_matrix_eigenvalue_below_the_range():
    d = base()
    d["agent_defaults"]["inertia"] = [[1e-4, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]
    key, message = error_of(d)
    assert key == "agent_defaults.inertia" and "below the smallest inertia 0.001 kg" in message
