"""Scenario validation rules not covered by tests/test_scenario.py (every rule has a test
with the exact message and key path). Same base scenario and helpers as that file."""

from __future__ import annotations

from test_scenario import base, error_of


def test_seed_nonnegative():
    d = base()
    d["simulation"]["seed"] = -1
    assert error_of(d) == ("simulation.seed", "must be >= 0, got -1")


def test_a_hat0_finite():
    d = base()
    d["simulation"]["a_hat0"] = float("nan")
    assert error_of(d) == ("simulation.a_hat0", "must be finite, got nan")


def test_unknown_simulation_key():
    d = base()
    d["simulation"]["dt"] = 0.01
    assert error_of(d) == (
        "simulation.dt",
        "unknown key (allowed: duration, control_period, integration_step, seed, a_hat0)",
    )


def test_name_must_be_string():
    d = base()
    d["name"] = 5
    assert error_of(d) == ("name", "must be a string, got number 5")


def test_description_must_be_string():
    d = base()
    d["description"] = ["x"]
    assert error_of(d) == ("description", "must be a string, got a list")


def test_section_must_be_mapping():
    d = base()
    d["gains"] = [1.0, 2.0]
    assert error_of(d) == ("gains", "must be a mapping, got a list")


def test_mapping_keys_must_be_strings():
    d = base()
    d["points"] = {1: [10.0, 0.0, 0.0]}
    assert error_of(d) == ("points", "keys must be strings, got 1")


def test_points_not_empty():
    d = base()
    d["points"] = {}
    assert error_of(d) == ("points", "at least one point of interest is required")


def test_agents_must_be_list():
    d = base()
    d["agents"] = {"id": 1}
    assert error_of(d) == ("agents", "must be a list of agents, got a mapping")


def test_agents_not_empty():
    d = base()
    d["agents"] = []
    assert error_of(d) == ("agents", "at least one agent is required")


def test_agent_entry_must_be_mapping():
    d = base()
    d["agents"][1] = "agent two"
    assert error_of(d) == ("agents[1]", "must be a mapping, got string 'agent two'")


def test_agent_id_at_least_one():
    d = base()
    d["agents"][0]["id"] = 0
    assert error_of(d) == ("agents[0].id", "must be >= 1, got 0")


def test_agent_id_integer():
    d = base()
    d["agents"][0]["id"] = "one"
    assert error_of(d) == ("agents[0].id", "must be an integer, got string 'one'")


def test_priority_integer():
    d = base()
    d["agents"][2]["priority"] = True
    assert error_of(d) == ("agents[2].priority", "must be an integer, got boolean true")


def test_unknown_agent_default_key():
    d = base()
    d["agent_defaults"]["colour"] = "red"
    assert error_of(d) == (
        "agent_defaults.colour",
        "unknown key (allowed: radius, d_con, inertia, gravity, uncertainty, fbar_scale, a_bar)",
    )


def test_random_range_must_be_pair():
    d = base()
    d["agents"][0]["inertia"] = {"random": [1.0]}
    assert error_of(d) == ("agents[0].inertia.random", "must be a list [lo, hi], got a list")


def test_random_range_unknown_key():
    d = base()
    d["agents"][0]["inertia"] = {"uniform": [1.0, 2.0]}
    assert error_of(d) == ("agents[0].inertia.uniform", "unknown key (allowed: random)")


def test_inertia_matrix_shape():
    d = base()
    d["agents"][0]["inertia"] = [[1.0, 0.0], [0.0, 1.0]]
    assert error_of(d) == ("agents[0].inertia", "must be a scalar, a 3x3 list of rows or {random: [lo, hi]}")


def test_inertia_matrix_entries_numbers():
    d = base()
    d["agents"][0]["inertia"] = [[1.0, 0.0, 0.0], [0.0, "x", 0.0], [0.0, 0.0, 1.0]]
    assert error_of(d) == ("agents[0].inertia[1][1]", "must be a number, got string 'x'")


def test_inertia_wrong_type():
    d = base()
    d["agents"][0]["inertia"] = "heavy"
    assert error_of(d) == (
        "agents[0].inertia",
        "must be a scalar, a 3x3 list of rows or {random: [lo, hi]}, got string 'heavy'",
    )


def test_gravity_unknown_key():
    d = base()
    d["agents"][1]["gravity"] = {"g": [0.0, 0.0, -9.81]}
    assert error_of(d) == ("agents[1].gravity.g", "unknown key (allowed: acceleration)")


def test_gravity_acceleration_vector():
    d = base()
    d["agents"][1]["gravity"] = {"acceleration": [0.0, -9.81]}
    assert error_of(d) == (
        "agents[1].gravity.acceleration",
        "must be a list of 3 numbers [x, y, z], got a list of length 2",
    )


def test_alpha_random_range_nonnegative():
    d = base()
    d["agents"][2]["uncertainty"] = {"alpha": {"random": [-1.0, 1.0]}, "w1": 1.0, "w2": 1.0}
    assert error_of(d) == ("agents[2].uncertainty.alpha.random", "alpha range must be >= 0, got lo = -1")


def test_uncertainty_missing_key():
    d = base()
    d["agents"][2]["uncertainty"] = {"alpha": 1.0, "w1": 1.0}
    assert error_of(d) == ("agents[2].uncertainty.w2", "required key missing")


def test_uncertainty_not_finite():
    d = base()
    d["agents"][2]["uncertainty"] = {"alpha": 1.0, "w1": float("inf"), "w2": 1.0}
    assert error_of(d) == ("agents[2].uncertainty.w1", "must be finite, got inf")


def test_services_must_be_list():
    d = base()
    d["agents"][0]["services"] = "r1"
    assert error_of(d) == ("agents[0].services", "must be a list of service names, got string 'r1'")


def test_service_name_not_empty():
    d = base()
    d["agents"][0]["labels"]["c1"] = ["r1", ""]
    assert error_of(d) == ("agents[0].labels.c1[1]", "service name must not be empty")


def test_service_not_duplicated():
    d = base()
    d["agents"][0]["services"] = ["r1", "b1", "r1"]
    assert error_of(d) == ("agents[0].services[2]", "duplicate service 'r1'")


def test_service_name_string():
    d = base()
    d["agents"][0]["labels"]["c1"] = [7]
    assert error_of(d) == ("agents[0].labels.c1[0]", "must be a string, got number 7")


def test_labels_must_be_mapping():
    d = base()
    d["agents"][0]["labels"] = ["c1"]
    assert error_of(d) == ("agents[0].labels", "must be a mapping, got a list")


def test_d_con_positive():
    d = base()
    d["agents"][1]["d_con"] = 0.0
    assert error_of(d) == ("agents[1].d_con", "must be > 0, got 0")


def test_fbar_scale_not_a_number():
    d = base()
    d["agent_defaults"]["fbar_scale"] = None
    assert error_of(d) == ("agent_defaults.fbar_scale", "must be a number, got nothing")
