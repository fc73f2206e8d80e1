"""Scenario files: every validation rule with its exact message, random draws, the paper file."""

from __future__ import annotations

import copy
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from ltl_coord_core.ltl.errors import LtlSyntaxError
from ltl_coord_core.ltl.parser import parse_ltl
from ltl_coord_core.scenario import (
    ScenarioError,
    default_scenario_path,
    load_scenario,
    parse_scenario,
)

TOP_ALLOWED = "points, agents, gains, simulation, name, description, agent_defaults"
AGENT_ALLOWED = (
    "id, priority, initial_position, labels, formula, radius, d_con, inertia, "
    "gravity, uncertainty, fbar_scale, a_bar, services"
)


def base() -> dict:
    """Three agents on a line 3 m apart (edges (1,2), (2,3)), r = 1 m, d_con = 4 m."""
    return {
        "name": "line",
        "points": {"c1": [10.0, 0.0, 0.0], "c2": [0.0, 10.0, 0.0]},
        "agent_defaults": {
            "radius": 1.0,
            "d_con": 4.0,
            "inertia": 1.5,
            "gravity": [0.0, 0.0, -9.81],
            "uncertainty": {"alpha": 1.0, "w1": 1.5, "w2": 1.5},
            "fbar_scale": 1.0,
        },
        "agents": [
            {
                "id": i,
                "priority": i,
                "initial_position": [3.0 * (i - 1), 0.0, 0.0],
                "labels": {"c1": [f"r{i}"], "c2": [f"b{i}"]},
                "formula": f"G F r{i} & G F b{i}",
            }
            for i in (1, 2, 3)
        ],
        "gains": {
            "mu_c": 3.0,
            "mu": 25.0,
            "mu_a": 0.1,
            "mu_con": 0.1,
            "mu_col": 0.1,
            "beta_col_bar": 1.0,
            "beta_con_bar": 1.0,
            "beta": 1.0,
        },
        "simulation": {
            "duration": 10.0,
            "control_period": 0.01,
            "integration_step": 0.005,
            "seed": 7,
            "a_hat0": 0.0,
        },
    }


def parse(data: dict):
    return parse_scenario(yaml.safe_dump(data, sort_keys=False))


def error_of(data: dict) -> tuple[str, str]:
    with pytest.raises(ScenarioError) as info:
        parse(data)
    return info.value.key, info.value.message


def test_base_is_valid():
    sc = parse(base())
    assert [a.id for a in sc.agents] == [1, 2, 3]
    assert sc.name == "line"
    assert sc.simulation.substeps == 2 and sc.simulation.steps == 1000
    a = sc.agents[1]
    np.testing.assert_array_equal(a.inertia, 1.5 * np.eye(3))
    assert a.labels == {"c1": frozenset({"r2"}), "c2": frozenset({"b2"})}
    assert a.services == frozenset({"r2", "b2"})


# ---------------------------------------------------------------- unknown / missing keys


def test_unknown_top_level_key():
    d = base()
    d["pointz"] = d.pop("points")
    assert error_of(d) == ("pointz", f"unknown key (allowed: {TOP_ALLOWED})")


def test_unknown_agent_key_typo():
    d = base()
    d["agents"][1]["radious"] = 1.0
    assert error_of(d) == ("agents[1].radious", f"unknown key (allowed: {AGENT_ALLOWED})")


def test_unknown_gain_key():
    d = base()
    d["gains"]["mu_colx"] = 1.0
    assert error_of(d) == (
        "gains.mu_colx",
        "unknown key (allowed: mu_c, mu, mu_a, mu_con, mu_col, beta_col_bar, beta_con_bar, beta, adaptation)",
    )


def test_unknown_uncertainty_key():
    d = base()
    d["agents"][0]["uncertainty"] = {"alpha": 1.0, "w1": 1.0, "w2": 1.0, "w3": 1.0}
    assert error_of(d) == ("agents[0].uncertainty.w3", "unknown key (allowed: alpha, w1, w2)")


def test_missing_required_gain():
    d = base()
    del d["gains"]["mu"]
    assert error_of(d) == ("gains.mu", "required key missing")


def test_missing_key_neither_in_agent_nor_defaults():
    d = base()
    del d["agent_defaults"]["radius"]
    assert error_of(d) == ("agents[0].radius", "required key missing (not in agent_defaults either)")


def test_duplicate_yaml_key_rejected():
    text = yaml.safe_dump(base(), sort_keys=False).replace("  mu: 25.0\n", "  mu: 25.0\n  mu: 2.0\n")
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text)
    line = text.splitlines().index("  mu: 2.0") + 1
    assert (info.value.key, info.value.message) == (
        "mu",
        f"duplicate key at line {line} (first at line {line - 1})",
    )


def test_top_level_must_be_mapping():
    with pytest.raises(ScenarioError) as info:
        parse_scenario("- 1\n- 2\n")
    assert (info.value.key, info.value.message) == ("(top level)", "must be a mapping, got a list")


def test_empty_file(tmp_path):
    p = tmp_path / "empty.yaml"
    p.write_text("")
    with pytest.raises(ScenarioError) as info:
        load_scenario(p)
    assert str(info.value) == f"{p}: scenario file is empty"


def test_missing_file(tmp_path):
    p = tmp_path / "nope.yaml"
    with pytest.raises(ScenarioError) as info:
        load_scenario(p)
    assert str(info.value) == f"{p}: cannot read scenario file: No such file or directory"


def test_yaml_syntax_error():
    with pytest.raises(ScenarioError) as info:
        parse_scenario("points: [1, 2\n")
    assert info.value.key == ""
    assert info.value.message.startswith("YAML syntax error at line 2, column 1:")


def test_file_errors_name_the_file_and_key(tmp_path):
    d = base()
    d["gains"]["mu"] = -1
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(d))
    with pytest.raises(ScenarioError) as info:
        load_scenario(p)
    assert str(info.value) == f"{p}: gains.mu: must be > 0, got -1"


# ---------------------------------------------------------------- numbers, gains and steps


@pytest.mark.parametrize(
    "gain", ["mu_c", "mu", "mu_a", "mu_con", "mu_col", "beta_col_bar", "beta_con_bar", "beta"]
)
def test_gains_positive(gain):
    d = base()
    d["gains"][gain] = 0.0
    assert error_of(d) == (f"gains.{gain}", "must be > 0, got 0")


def test_gain_not_a_number():
    d = base()
    d["gains"]["mu"] = "fast"
    assert error_of(d) == ("gains.mu", "must be a number, got string 'fast'")


def test_gain_boolean_is_not_a_number():
    d = base()
    d["gains"]["mu"] = True
    assert error_of(d) == ("gains.mu", "must be a number, got boolean true")


def test_gain_not_finite():
    text = yaml.safe_dump(base(), sort_keys=False).replace("mu_c: 3.0", "mu_c: .inf")
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text)
    assert (info.value.key, info.value.message) == ("gains.mu_c", "must be finite, got inf")


@pytest.mark.parametrize("key", ["duration", "control_period", "integration_step"])
def test_steps_positive(key):
    d = base()
    d["simulation"][key] = -0.01
    assert error_of(d) == (f"simulation.{key}", "must be > 0, got -0.01")


def test_control_period_multiple_of_integration_step():
    d = base()
    d["simulation"]["integration_step"] = 0.003
    assert error_of(d) == (
        "simulation.integration_step",
        "control_period 0.01 s must be an integer multiple of integration_step 0.003 s",
    )


def test_integration_step_longer_than_period():
    d = base()
    d["simulation"]["integration_step"] = 0.02
    assert error_of(d) == (
        "simulation.integration_step",
        "control_period 0.01 s must be an integer multiple of integration_step 0.02 s",
    )


def test_duration_shorter_than_period():
    d = base()
    d["simulation"]["duration"] = 0.001
    assert error_of(d) == ("simulation.duration", "must be at least one control_period (0.01 s), got 0.001")


def test_seed_integer():
    d = base()
    d["simulation"]["seed"] = 1.5
    assert error_of(d) == ("simulation.seed", "must be an integer, got number 1.5")


def test_position_needs_three_numbers():
    d = base()
    d["agents"][2]["initial_position"] = [1.0, 2.0]
    assert error_of(d) == (
        "agents[2].initial_position",
        "must be a list of 3 numbers [x, y, z], got a list of length 2",
    )


def test_point_coordinate_must_be_number():
    d = base()
    d["points"]["c2"] = [0.0, "x", 0.0]
    assert error_of(d) == ("points.c2[1]", "must be a number, got string 'x'")


def test_radius_positive_from_defaults():
    d = base()
    d["agent_defaults"]["radius"] = -1.0
    assert error_of(d) == ("agent_defaults.radius", "must be > 0, got -1")


# ---------------------------------------------------------------- ids and priorities


def test_duplicate_id():
    d = base()
    d["agents"][2]["id"] = 1
    assert error_of(d) == ("agents[2].id", "duplicate agent id 1 (also agents[0])")


def test_priorities_distinct():
    d = base()
    d["agents"][1]["priority"] = 1
    assert error_of(d) == (
        "agents[1].priority",
        "agent 2: priority 1 already used by agent 1 (priorities must be distinct)",
    )


def test_priorities_normalised_by_rank():
    d = base()
    for agent, p in zip(d["agents"], (10, -3, 7)):
        agent["priority"] = p
    sc = parse(d)
    assert [a.priority for a in sc.agents] == [3, 1, 2]


def test_agents_sorted_by_id():
    d = base()
    d["agents"].reverse()
    sc = parse(d)
    assert [a.id for a in sc.agents] == [1, 2, 3]
    np.testing.assert_array_equal(sc.agents[2].initial_position, [6.0, 0.0, 0.0])


# ---------------------------------------------------------------- Assumption 2, sensing radii


def test_overlap_rejected():
    d = base()
    d["agents"][1]["initial_position"] = [1.5, 0.0, 0.0]
    assert error_of(d) == (
        "agents[1].initial_position",
        "agents 1 and 2 overlap at t0 (Assumption 2): distance 1.5 m <= r_1 + r_2 = 2 m",
    )


def test_touching_counts_as_overlap():
    d = base()
    d["agents"][1]["initial_position"] = [2.0, 0.0, 0.0]
    assert error_of(d)[1] == "agents 1 and 2 overlap at t0 (Assumption 2): distance 2 m <= r_1 + r_2 = 2 m"


def test_edge_on_sensing_boundary_rejected():
    d = base()
    d["agents"][1]["initial_position"] = [4.0, 0.0, 0.0]
    d["agents"][2]["initial_position"] = [7.0, 0.0, 0.0]
    assert error_of(d) == (
        "agents[1].initial_position",
        "initial edge (1, 2) is not strictly inside d_con (Assumption 2): distance 4 m = min(d_con) 4 m",
    )


def test_disconnected_graph_rejected():
    d = base()
    d["agents"][2]["initial_position"] = [8.0, 0.0, 0.0]  # 5 m from agent 2
    assert error_of(d) == (
        "agents",
        "initial graph is not connected (Assumption 2): agents 3 cannot be reached from agent 1 "
        "through edges ||x_i - x_j|| <= min(d_con_i, d_con_j)",
    )


def test_edge_uses_min_of_both_sensing_radii():
    d = base()
    d["agents"][2]["initial_position"] = [6.5, 0.0, 0.0]  # 3.5 m from agent 2
    d["agents"][2]["d_con"] = 3.2  # agent 3 cannot sense agent 2: no edge
    key, message = error_of(d)
    assert key == "agents" and message.startswith("initial graph is not connected (Assumption 2): agents 3 ")


def test_d_con_must_exceed_largest_radius_sum():
    d = base()
    d["agents"][1]["radius"] = 1.2
    d["agents"][0]["d_con"] = 2.1  # r_1 + r_2 = 2.2
    assert error_of(d) == (
        "agents[0].d_con",
        "agent 1: d_con = 2.1 m must exceed max_j (r_i + r_j) = 2.2 m (with agent 2)",
    )


# ---------------------------------------------------------------- inertia, gravity, uncertainty


def test_inertia_matrix_not_positive_definite():
    d = base()
    d["agents"][0]["inertia"] = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]]
    assert error_of(d) == (
        "agents[0].inertia",
        "agent 1: B_i must be positive definite, smallest eigenvalue is -1",
    )


def test_inertia_matrix_not_symmetric():
    d = base()
    d["agents"][0]["inertia"] = [[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    assert error_of(d) == ("agents[0].inertia", "agent 1: B_i must be symmetric")


def test_inertia_scalar_nonpositive():
    d = base()
    d["agents"][2]["inertia"] = 0
    assert error_of(d) == ("agents[2].inertia", "agent 3: B_i = b I_3 must be positive definite, got b = 0")


def test_inertia_random_range_positive():
    d = base()
    d["agent_defaults"]["inertia"] = {"random": [0.0, 2.0]}
    assert error_of(d) == ("agent_defaults.inertia.random", "inertia range must be positive, got lo = 0")


def test_random_range_ordered():
    d = base()
    d["agents"][0]["inertia"] = {"random": [2.0, 1.0]}
    assert error_of(d) == ("agents[0].inertia.random", "needs lo < hi, got [2, 1]")


def test_inertia_full_matrix_kept():
    d = base()
    m = [[2.0, 0.5, 0.0], [0.5, 1.0, 0.0], [0.0, 0.0, 3.0]]
    d["agents"][0]["inertia"] = m
    np.testing.assert_array_equal(parse(d).agents[0].inertia, np.array(m))


def test_gravity_from_acceleration():
    d = base()
    d["agents"][0]["inertia"] = [[2.0, 0.0, 0.0], [0.0, 3.0, 0.0], [0.0, 0.0, 4.0]]
    d["agents"][0]["gravity"] = {"acceleration": [1.0, 0.0, -10.0]}
    np.testing.assert_allclose(parse(d).agents[0].gravity, [2.0, 0.0, -40.0])


def test_alpha_nonnegative():
    d = base()
    d["agents"][0]["uncertainty"] = {"alpha": -0.5, "w1": 1.0, "w2": 1.0}
    assert error_of(d) == ("agents[0].uncertainty.alpha", "must be >= 0 (Assumption 1), got -0.5")


def test_fbar_scale_positive():
    d = base()
    d["agent_defaults"]["fbar_scale"] = 0.0
    assert error_of(d) == ("agent_defaults.fbar_scale", "must be > 0, got 0")


def random_base() -> dict:
    d = base()
    d["agent_defaults"]["inertia"] = {"random": [1.0, 2.0]}
    d["agent_defaults"]["uncertainty"] = {
        "alpha": {"random": [0.5, 0.75]},
        "w1": {"random": [1.0, 2.0]},
        "w2": {"random": [1.0, 2.0]},
    }
    return d


def draws(sc) -> dict[int, tuple[float, float, float, float]]:
    return {a.id: (float(a.inertia[0, 0]), a.alpha, a.w1, a.w2) for a in sc.agents}


def test_random_draws_in_range_and_reproducible():
    first = draws(parse(random_base()))
    again = draws(parse(random_base()))
    assert first == again
    for b, alpha, w1, w2 in first.values():
        assert 1.0 <= b < 2.0 and 0.5 <= alpha < 0.75 and 1.0 <= w1 < 2.0 and 1.0 <= w2 < 2.0
    assert len({v for values in first.values() for v in values}) == 12  # all distinct


def test_random_draws_independent_of_agent_order():
    d = random_base()
    reference = draws(parse(d))
    for order in itertools.permutations(range(3)):
        e = copy.deepcopy(d)
        e["agents"] = [d["agents"][k] for k in order]
        assert draws(parse(e)) == reference


def test_random_draw_independent_of_other_parameters_being_random():
    d = random_base()
    reference = draws(parse(d))
    d["agent_defaults"]["uncertainty"]["w1"] = 1.25
    changed = draws(parse(d))
    assert {i: (v[0], v[1], v[3]) for i, v in changed.items()} == {
        i: (v[0], v[1], v[3]) for i, v in reference.items()
    }


def test_random_draws_change_with_seed():
    d = random_base()
    reference = draws(parse(d))
    d["simulation"]["seed"] = 8
    assert all(draws(parse(d))[i] != reference[i] for i in reference)


def test_inertia_draw_is_scalar_times_identity():
    b = parse(random_base()).agents[0].inertia
    np.testing.assert_array_equal(b, b[0, 0] * np.eye(3))


# ---------------------------------------------------------------- points, services, formulas


def test_label_point_must_exist():
    d = base()
    d["agents"][0]["labels"]["c9"] = ["r1"]
    assert error_of(d) == ("agents[0].labels.c9", "unknown point 'c9' (defined: c1, c2)")


def test_label_service_must_be_declared():
    d = base()
    d["agents"][0]["services"] = ["b1"]
    assert error_of(d) == ("agents[0].labels.c1", "service 'r1' is not in services of agent 1")


def test_services_may_extend_labels():
    d = base()
    d["agents"][0]["services"] = ["r1", "b1", "spare"]
    assert parse(d).agents[0].services == frozenset({"r1", "b1", "spare"})


def test_formula_proposition_must_be_a_service():
    d = base()
    d["agents"][0]["formula"] = "G F r1 & F q"
    assert error_of(d) == (
        "agents[0].formula",
        "agent 1: proposition 'q' is not a service of this agent (services: b1, r1)",
    )


def test_formula_must_parse():
    d = base()
    d["agents"][1]["formula"] = "G F (r2 &"
    with pytest.raises(LtlSyntaxError) as parse_error:
        parse_ltl("G F (r2 &")
    assert error_of(d) == ("agents[1].formula", f"agent 2: {parse_error.value}")


def test_formula_must_be_string():
    d = base()
    d["agents"][1]["formula"] = 3
    assert error_of(d) == ("agents[1].formula", "must be a string, got number 3")


# ---------------------------------------------------------------- the paper's scenario


PAPER_POSITIONS = {
    1: [0.0, 0.0, 0.0],
    2: [-2.1, -2.3, 2.0],
    3: [1.3, 1.3, 1.5],
    4: [-2.0, 3.25, 2.2],
    5: [2.0, 2.4, -0.15],
}
PAPER_FORMULAS = {
    1: "G F (r1 & X (g1 & X (m1 & X b1)))",
    2: "F m2 & G F r2 & G F b2",
    3: "F m3 & G F r3 & G F b3",
    4: "G F (g4 & X (b4 & X (m4 & X g4)))",
    5: "r5 & G F b5 & G F (m5 & X g5)",
}


def test_default_path_is_the_core_packages_paper_file():
    # Installed as package data of ltl_coord_core (a symlink into src/ with colcon --symlink-install).
    path = default_scenario_path()
    assert path.parts[-3:] == ("ltl_coord_core", "scenarios", "paper.yaml")
    source = Path(__file__).resolve().parents[1] / "src" / "ltl_coord_core" / "scenarios" / "paper.yaml"
    assert path.read_bytes() == source.read_bytes()


def test_paper_scenario_matches_section_iv():
    sc = load_scenario(default_scenario_path())
    assert sc.name == "paper"
    assert {k: v.tolist() for k, v in sc.points.items()} == {
        "c1": [10.0, 10.0, 10.0],
        "c2": [-5.0, 0.0, 5.0],
        "c3": [5.0, -2.0, -7.0],
        "c4": [0.0, -6.0, 2.0],
    }
    assert [a.id for a in sc.agents] == [1, 2, 3, 4, 5]
    for a in sc.agents:
        assert a.priority == a.id
        assert a.radius == 1.0 and a.d_con == 4.0
        assert a.initial_position.tolist() == PAPER_POSITIONS[a.id]
        b = a.inertia[0, 0]
        np.testing.assert_array_equal(a.inertia, b * np.eye(3))
        assert 1.0 < b < 2.0 and 1.0 < a.w1 < 2.0 and 1.0 < a.w2 < 2.0
        assert a.alpha > 0.0 and a.fbar_scale > 0.0
        i = a.id
        assert a.labels == {"c1": {f"r{i}"}, "c2": {f"b{i}"}, "c3": {f"g{i}"}, "c4": {f"m{i}"}}
        assert a.services == {f"r{i}", f"b{i}", f"g{i}", f"m{i}"}
        assert a.formula == PAPER_FORMULAS[i]
    g = sc.gains
    assert (g.mu_c, g.mu, g.mu_a, g.mu_con, g.mu_col) == (3.0, 25.0, 0.1, 0.1, 0.1)
    s = sc.simulation
    assert s.duration == 1000.0 and s.control_period == 0.01 and s.integration_step <= 0.01


def test_paper_initial_edges_are_the_papers_e0():
    sc = load_scenario(default_scenario_path())
    edges = set()
    for a, b in itertools.combinations(sc.agents, 2):
        if math.dist(a.initial_position, b.initial_position) <= min(a.d_con, b.d_con):
            edges.add((a.id, b.id))
    assert edges == {(1, 2), (1, 3), (3, 4), (3, 5), (1, 5)}


def test_paper_draws_distinct_per_agent():
    sc = load_scenario(default_scenario_path())
    assert len({a.inertia[0, 0] for a in sc.agents}) == 5
    assert len({a.w1 for a in sc.agents}) == 5


# ---------------------------------------------------------------- adaptation law and its bound
# base(): b_i = 1.5 kg, T = 0.01 s, mu = 25, alpha = 1, fbar_scale = 1, workspace R = 10 m (c1):
# the held damper allows a_bar < (2 * 1.5 / 0.01 - 25) / 10 = 27.5; the uncertainty bound a_i <= 1
# must lie at or below the inner edge 0.9 a_bar, so a_bar >= 1 / 0.9.


def test_adaptation_defaults_to_projection_with_default_bound():
    sc = parse(base())
    assert sc.gains.adaptation == "projection"
    assert [a.a_bar for a in sc.agents] == [8.0, 8.0, 8.0]


def test_paper_law_has_no_bound():
    d = base()
    d["gains"]["adaptation"] = "paper"
    sc = parse(d)
    assert sc.gains.adaptation == "paper"
    assert [a.a_bar for a in sc.agents] == [None, None, None]


def test_bound_per_agent_and_in_defaults():
    d = base()
    d["agent_defaults"]["a_bar"] = 5.0
    d["agents"][2]["a_bar"] = 20.0
    assert [a.a_bar for a in parse(d).agents] == [5.0, 5.0, 20.0]


def test_default_bound_shrinks_to_the_stable_range():
    d = base()
    d["agent_defaults"]["inertia"] = 0.2  # (2 * 0.2 / 0.01 - 25) / 10 = 1.5; 0.9 x 1.5 = 1.35
    d["agent_defaults"]["uncertainty"]["alpha"] = 0.5
    assert [a.a_bar for a in parse(d).agents] == pytest.approx([1.35] * 3)


def test_unknown_adaptation_law():
    d = base()
    d["gains"]["adaptation"] = "sigma"
    assert error_of(d) == ("gains.adaptation", "must be one of paper, projection, got string 'sigma'")


def test_bound_with_paper_law_refused():
    d = base()
    d["gains"]["adaptation"] = "paper"
    d["agents"][1]["a_bar"] = 5.0
    assert error_of(d) == ("agents[1].a_bar", "gains.adaptation: paper has no bound; remove the key")


@pytest.mark.parametrize("value", [-1.0, 0.0, 0.5])
def test_bound_not_above_a_hat0(value):
    d = base()
    d["simulation"]["a_hat0"] = 0.5
    d["agents"][0]["a_bar"] = value
    key, message = error_of(d)
    assert key == "agents[0].a_bar"
    assert message == f"agent 1: a_bar = {value:g} must be above simulation.a_hat0 = 0.5"


def test_bound_not_finite():
    text = yaml.safe_dump(base(), sort_keys=False).replace(
        "  fbar_scale: 1.0\n", "  fbar_scale: 1.0\n  a_bar: .inf\n"
    )
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text)
    assert (info.value.key, info.value.message) == ("agent_defaults.a_bar", "must be finite, got inf")


def test_bound_not_a_number():
    d = base()
    d["agents"][2]["a_bar"] = "high"
    assert error_of(d) == ("agents[2].a_bar", "must be a number, got string 'high'")


def test_bound_below_the_uncertainty_bound():
    d = base()
    d["agents"][1]["a_bar"] = 1.1  # inner edge 0.99 < a_i <= 1
    key, message = error_of(d)
    assert key == "agents[1].a_bar"
    assert message == (
        "agent 2: a_bar = 1.1 leaves the uncertainty bound a_i <= alpha / fbar_scale = 1 above the "
        "projection's inner edge; needs a_bar >= 1.11111"
    )
    d["agents"][1]["a_bar"] = 1.0 / 0.9 + 1e-9
    parse(d)


def test_uncertainty_bound_of_a_random_alpha_is_its_range():
    d = base()
    d["agent_defaults"]["uncertainty"]["alpha"] = {"random": [0.5, 3.0]}
    d["agent_defaults"]["fbar_scale"] = 2.0  # a_i <= 3 / 2: needs a_bar >= 1.5 / 0.9
    d["agent_defaults"]["a_bar"] = 1.6
    key, message = error_of(d)
    assert key == "agent_defaults.a_bar"
    assert "alpha / fbar_scale = 1.5 " in message and message.endswith("needs a_bar >= 1.66667")


def test_bound_beyond_the_stable_damper():
    d = base()
    d["agents"][0]["a_bar"] = 27.5
    key, message = error_of(d)
    assert key == "agents[0].a_bar"
    assert message == (
        "agent 1: a_bar = 27.5 makes the held damper (a_bar fbar_scale R + mu) T / b_i >= 2 at the "
        "workspace size R = 10 m (b_i = 1.5 kg); needs a_bar < 27.5"
    )
    d["agents"][0]["a_bar"] = 27.4
    parse(d)


def test_default_bound_refused_when_no_bound_fits():
    d = base()
    d["agent_defaults"]["inertia"] = 0.2  # largest stable 1.5, default 1.35 < 1 / 0.9 ... fits
    d["agent_defaults"]["uncertainty"]["alpha"] = 1.3  # needs 1.3 / 0.9 = 1.444 > 1.35
    key, message = error_of(d)
    assert key == "agents[0].a_bar"
    assert message.startswith("agent 1: the default a_bar = 1.35 (min(8, 0.9 x the largest stable 1.5))")
    assert message.endswith("needs a_bar >= 1.44444; set a_bar or gains.adaptation: paper")
