"""The random scenario generator: every output loads, satisfies Assumption 2 (checked here with our
own distance computations on the raw YAML, not through the loader) and is reproducible by seed."""

from __future__ import annotations

import itertools
import math

import pytest
import yaml

from ltl_coord_core.scenario import load_scenario
from ltl_coord_core.scenario_gen import GeneratorOptions, generate_scenario, write_scenario

SIZES = range(2, 21)
SEEDS = range(6)


def _dist(p, q) -> float:
    return math.sqrt(sum((a - b) ** 2 for a, b in zip(p, q)))


def _assumption_2(doc: dict) -> dict:
    """Collision-free, no pair on its threshold, initial graph connected; returns the extremes."""
    agents = doc["agents"]
    ids = [a["id"] for a in agents]
    parent = {i: i for i in ids}

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    min_clearance, max_edge_ratio = math.inf, 0.0
    for a, b in itertools.combinations(agents, 2):
        d = _dist(a["initial_position"], b["initial_position"])
        clearance = d - a["radius"] - b["radius"]
        assert clearance > 0.0, f"agents {a['id']} and {b['id']} overlap at t0 ({clearance} m)"
        limit = min(a["d_con"], b["d_con"])
        assert d != limit
        if d < limit:
            parent[find(a["id"])] = find(b["id"])
            max_edge_ratio = max(max_edge_ratio, d / limit)
        min_clearance = min(min_clearance, clearance)
    roots = {find(i) for i in ids}
    assert len(roots) == 1, f"initial graph has {len(roots)} components"
    return {"min_clearance": min_clearance, "max_edge_ratio": max_edge_ratio}


@pytest.mark.parametrize("n", SIZES)
def test_generated_scenarios_load_and_satisfy_assumption_2(n, tmp_path):
    for seed in SEEDS:
        path = tmp_path / f"gen-{n}-{seed}.yaml"
        scenario = write_scenario(path, n, seed)
        doc = yaml.safe_load(path.read_text())
        assert len(doc["agents"]) == n == len(scenario.agents)
        _assumption_2(doc)
        radii = [a["radius"] for a in doc["agents"]]
        for a in doc["agents"]:
            # sensing-radius rule: d_con,i > max_j (r_i + r_j)
            assert a["d_con"] > a["radius"] + max(radii)
            services = {s for ss in a["labels"].values() for s in ss}
            assert services and all(s.startswith(f"s{a['id']}_") for s in services)
            assert all(name in doc["points"] for name in a["labels"])
        assert sorted(a.priority for a in scenario.agents) == list(range(1, n + 1))
        assert load_scenario(path).simulation.seed == seed


def test_near_contact_pairs_and_near_dcon_edges_occur():
    opt = GeneratorOptions()
    near_contact = near_dcon = 0
    for n, seed in itertools.product((5, 8, 12), range(10)):
        extremes = _assumption_2(yaml.safe_load(generate_scenario(n, seed)[0]))
        near_contact += extremes["min_clearance"] <= opt.contact_clearance[1]
        near_dcon += extremes["max_edge_ratio"] >= opt.dcon_ratio[0]
    assert near_contact >= 15 and near_dcon >= 15


@pytest.mark.parametrize("n", (2, 7, 20))
def test_same_seed_same_file_different_seed_different_file(n):
    texts = [generate_scenario(n, seed)[0] for seed in (11, 11, 12)]
    assert texts[0] == texts[1]
    assert texts[0] != texts[2]


def test_file_written_is_the_generated_text(tmp_path):
    text, _ = generate_scenario(6, 4)
    write_scenario(tmp_path / "a.yaml", 6, 4)
    assert (tmp_path / "a.yaml").read_text() == text


def test_plans_exist_for_generated_tasks():
    from ltl_coord_core.ltl.planner import plan_for_formula

    for n, seed in ((3, 0), (6, 1), (10, 2)):
        scenario = generate_scenario(n, seed)[1]
        points = {k: tuple(float(c) for c in v) for k, v in scenario.points.items()}
        for a in scenario.agents:
            plan = plan_for_formula(
                a.formula, points, a.labels, tuple(a.initial_position), services=a.services, agent_id=a.id
            )
            assert plan.suffix


def test_bad_arguments_are_rejected():
    with pytest.raises(ValueError, match="n_agents"):
        generate_scenario(0, 1)
    with pytest.raises(ValueError, match="seed"):
        generate_scenario(3, -1)
    with pytest.raises(ValueError, match="d_con range"):
        generate_scenario(3, 1, GeneratorOptions(radius=(0.5, 2.0), d_con=(3.0, 4.0)))
