"""`ltl-coord plan`: JSON and text output, errors."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import pytest

from ltl_coord_cli.main import main
from ltl_coord_core.ltl.parser import parse_ltl
from ltl_coord_core.ltl.semantics import holds

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "scenarios" / "paper.yaml"


def _run(capsys, *argv):
    code = main(["plan", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def _paper_yaml_with(tmp_path: Path, old: str, new: str) -> Path:
    text = PAPER.read_text()
    assert old in text
    path = tmp_path / "variant.yaml"
    path.write_text(text.replace(old, new, 1))
    return path


def _dist(p, q) -> float:
    return math.sqrt(sum((a - b) ** 2 for a, b in zip(p, q)))


def test_json_output_of_the_paper_scenario(capsys):
    code, out, err = _run(capsys, "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert list(doc) == ["agents"]
    assert [a["id"] for a in doc["agents"]] == [1, 2, 3, 4, 5]
    points = {
        "c1": [10.0, 10.0, 10.0],
        "c2": [-5.0, 0.0, 5.0],
        "c3": [5.0, -2.0, -7.0],
        "c4": [0.0, -6.0, 2.0],
    }
    starts = {1: [0, 0, 0], 2: [-2.1, -2.3, 2], 3: [1.3, 1.3, 1.5], 4: [-2, 3.25, 2.2], 5: [2, 2.4, -0.15]}
    for agent in doc["agents"]:
        assert list(agent) == ["id", "formula", "prefix", "suffix", "cost"]
        assert list(agent["cost"]) == ["prefix", "suffix", "total"]
        assert agent["suffix"], "the suffix has at least one step"
        for step in agent["prefix"] + agent["suffix"]:
            assert list(step) == ["point", "position", "services"]
            assert step["position"] == points[step["point"]]
            assert step["services"] == sorted(step["services"])
        word = [[frozenset(s["services"]) for s in agent[part]] for part in ("prefix", "suffix")]
        assert holds(parse_ltl(agent["formula"]), *word)
        path = [starts[agent["id"]]] + [s["position"] for s in agent["prefix"]]
        path.append(agent["suffix"][0]["position"])
        loop = [s["position"] for s in agent["suffix"]] + [agent["suffix"][0]["position"]]
        pre = sum(_dist(u, v) for u, v in itertools.pairwise(path))
        suf = sum(_dist(u, v) for u, v in itertools.pairwise(loop))
        assert agent["cost"]["prefix"] == pytest.approx(pre)
        assert agent["cost"]["suffix"] == pytest.approx(suf)
        assert agent["cost"]["total"] == pytest.approx(pre + suf)


def test_explicit_scenario_agent_and_beta(capsys):
    code, out, _ = _run(capsys, str(PAPER), "--agent", "5", "--json", "--beta", "2")
    assert code == 0
    (agent,) = json.loads(out)["agents"]
    assert agent["id"] == 5
    cost = agent["cost"]
    assert cost["total"] == pytest.approx(cost["prefix"] + 2 * cost["suffix"])


def test_human_output_has_one_block_per_agent(capsys):
    code, out, _ = _run(capsys)
    assert code == 0
    for i in range(1, 6):
        assert f"agent {i}: " in out
    assert out.count("suffix (repeated forever):") == 5
    assert "provide r1" in out and "cost: prefix" in out


def test_unknown_agent(capsys):
    code, _, err = _run(capsys, "--agent", "9")
    assert code == 2
    assert "no agent with id 9" in err and "1, 2, 3, 4, 5" in err


def test_unknown_proposition_names_it_and_the_agent(capsys, tmp_path):
    path = _paper_yaml_with(tmp_path, 'formula: "F m3 & G F r3 & G F b3"', 'formula: "F m3 & G F z3"')
    code, _, err = _run(capsys, str(path))
    assert code == 2
    assert "'z3'" in err and "agent 3" in err
    assert "Traceback" not in err


def test_task_without_plan(capsys, tmp_path):
    path = _paper_yaml_with(tmp_path, 'formula: "F m2 & G F r2 & G F b2"', 'formula: "G F r2 & G !r2"')
    code, _, err = _run(capsys, str(path), "--agent", "2")
    assert code == 2
    assert "no plan satisfies the task of agent 2" in err and "unsatisfiable" in err


def test_bad_formula_names_the_agent(capsys, tmp_path):
    path = _paper_yaml_with(tmp_path, 'formula: "F m2 & G F r2 & G F b2"', 'formula: "F m2 &"')
    code, _, err = _run(capsys, str(path))
    assert code == 2
    assert "agents[1].formula" in err and "^" in err  # the scenario loader checks formulas


def test_missing_scenario_and_bad_beta(capsys, tmp_path):
    code, _, err = _run(capsys, str(tmp_path / "nope.yaml"))
    assert code == 2 and "nope.yaml" in err
    code, _, err = _run(capsys, "--beta", "-1")
    assert code == 2 and "--beta" in err


def test_plans_do_not_depend_on_the_hash_seed():
    # Every agent process (ROS backend) and the in-process run must compute the same plans.
    import os
    import subprocess
    import sys

    outputs = []
    for seed in ("1", "2"):
        env = dict(os.environ, PYTHONHASHSEED=seed)
        done = subprocess.run(
            [sys.executable, "-m", "ltl_coord_cli.main", "plan", "--json"],
            capture_output=True,
            text=True,
            env=env,
            timeout=300,
        )
        assert done.returncode == 0, done.stderr
        outputs.append(done.stdout)
    assert outputs[0] == outputs[1]
