"""`ltl-coord check`, the independent checker: a real in-process run passes; doctored
copies of it (an overlap, a broken edge, a skipped turn, two active agents, a goal not reached, a
wrong service, a plan that misses its task) are each caught with their message; an incomplete run
directory is a clean error (exit 2)."""

from __future__ import annotations

import ast
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from ltl_coord_cli.main import main
from ltl_coord_cli.outputs.checker import CHECKS

ROOT = Path(__file__).resolve().parent.parent
DURATION = 125.0  # [s] of the paper run: the first goals of agents 1, 2, 3 (t ~ 44, 70, 123 s)


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory) -> Path:
    from ltl_coord_core.scenario import default_scenario_path, load_scenario
    from ltl_coord_core.sim.inprocess import run_inprocess

    out = tmp_path_factory.mktemp("paper_run")
    result = run_inprocess(load_scenario(default_scenario_path()), duration=DURATION, out_dir=out)
    assert result.ok and len(result.events) >= 3
    return out


@pytest.fixture
def copy(paper_run, tmp_path) -> Path:
    target = tmp_path / "run"
    shutil.copytree(paper_run, target)
    return target


def _check(capsys, run_dir: Path) -> tuple[int, str, str]:
    code = main(["check", str(run_dir)])
    out, err = capsys.readouterr()
    return code, out, err


def _verdict(out: str, name: str) -> str:
    line = next(ln for ln in out.splitlines() if ln.startswith(name))
    return line[len(name) :].split()[0]


def _events(run_dir: Path) -> list[dict]:
    return [json.loads(ln) for ln in (run_dir / "events.jsonl").read_text().splitlines() if ln]


def _write_events(run_dir: Path, events: list[dict]) -> None:
    (run_dir / "events.jsonl").write_text("".join(json.dumps(e) + "\n" for e in events))


def _edit_trajectory(run_dir: Path, edit) -> None:
    path = run_dir / "trajectory.npz"
    with np.load(path) as data:
        arrays = {k: data[k].copy() for k in data.files}
    edit(arrays)
    np.savez(path, **arrays)


def test_untouched_run_passes_every_check(capsys, paper_run):
    code, out, err = _check(capsys, paper_run)
    assert code == 0, out + err
    assert out.splitlines()[-1] == f"verdict: PASS ({len(CHECKS)}/{len(CHECKS)} checks passed)"
    summary = json.loads((paper_run / "summary.json").read_text())
    # the monitor saw every sub-step, so its minimum is at most the minimum over the samples
    shown = float(out.split("min clearance ")[1].split(" m")[0])
    assert shown >= summary["min_clearance"] - 5e-5
    assert f"{len(summary['goal_times'])} turns, agents 1 2 3" in out


def test_an_overlap_is_caught_with_agents_and_time(capsys, copy):
    k = 1000  # sample at t = 10 s

    def overlap(a):
        # agent 4 (column 3) put 1.5 m from agent 2 (column 1): r_2 + r_4 = 2 m
        a["x"][k, 3] = a["x"][k, 1] + np.array([1.5, 0.0, 0.0])

    _edit_trajectory(copy, overlap)
    code, out, _ = _check(capsys, copy)
    assert code == 1
    assert _verdict(out, "no overlap") == "FAIL"
    assert "agents 2 and 4 overlap at t = 10.00 s: distance 1.5000 m < r_2 + r_4 = 2 m (1 samples)" in out
    assert out.splitlines()[-1].startswith("verdict: FAIL")


def test_a_broken_initial_edge_is_caught(capsys, copy):
    def stretch(a):
        # initial edge (1, 2): agent 2 moved 4.5 m away from agent 1 at t = 20 s; d_con = 4 m
        a["x"][2000, 1] = a["x"][2000, 0] + np.array([0.0, 0.0, 4.5])

    _edit_trajectory(copy, stretch)
    code, out, _ = _check(capsys, copy)
    assert code == 1
    assert _verdict(out, "connectivity") == "FAIL"
    assert "initial edge (1, 2) broken at t = 20.00 s: distance 4.5000 m >= d_con = 4 m" in out


def test_a_skipped_turn_is_caught(capsys, copy):
    events = _events(copy)
    del events[1]  # agent 2's turn 1 vanishes: turns 0, 2, ...
    _write_events(copy, events)
    code, out, _ = _check(capsys, copy)
    assert code == 1
    assert _verdict(out, "turns in priority order") == "FAIL"
    assert "turn 1 skipped: event 1 of events.jsonl has turn 2 (agent 3" in out
    assert "turn 2 taken by agent 3 (priority 3); priority order wants priority 2 (agent 2)" in out


def test_two_active_agents_are_caught(capsys, copy):
    def both(a):
        a["mode"][500:510, 4] = 1  # agent 5 also active during [5, 5.1) s, agent 1 is

    _edit_trajectory(copy, both)
    code, out, _ = _check(capsys, copy)
    assert code == 1
    assert _verdict(out, "one active agent") == "FAIL"
    assert "2 agents active at t = 5.00 s (agents [1, 5]); exactly one expected (10 samples)" in out


def test_an_event_far_from_its_point_is_caught(capsys, copy):
    events = _events(copy)
    events[0]["time"] = 1.0  # agent 1 claims c2 at t = 1 s, while still near the origin
    _write_events(copy, events)
    code, out, _ = _check(capsys, copy)
    assert code == 1
    assert _verdict(out, "goal reached at events") == "FAIL"
    assert "turn 0: agent 1 is " in out and " m from c2 at t = 1.00 s, not within r = 1 m" in out


def test_a_wrong_service_is_caught(capsys, copy):
    events = _events(copy)
    assert events[1]["agent"] == 2 and events[1]["services"] == ["m2"]
    events[1]["services"] = ["r2"]
    _write_events(copy, events)
    code, out, _ = _check(capsys, copy)
    assert code == 1
    assert _verdict(out, "services prefix of plan") == "FAIL"
    assert "agent 2 turn 1: provided {r2} at c4, plan step 0 says {m2} at c4" in out
    assert "agent 2: summary behaviour {m2} differs from its events {r2}" in out


def test_a_plan_that_misses_its_task_is_caught(capsys, copy):
    summary = json.loads((copy / "summary.json").read_text())
    # agent 2's task F m2 & G F r2 & G F b2: a plan that never provides b2 misses it
    summary["plans"]["2"] = {
        "prefix": [{"point": "c4", "services": ["m2"]}],
        "suffix": [{"point": "c1", "services": ["r2"]}],
    }
    (copy / "summary.json").write_text(json.dumps(summary))
    code, out, _ = _check(capsys, copy)
    assert code == 1
    assert _verdict(out, "plans satisfy formulas") == "FAIL"
    assert "agent 2: plan word {m2} ({r2})^w does not satisfy F m2 & G F r2 & G F b2" in out
    assert _verdict(out, "services prefix of plan") == "PASS"


def test_a_missing_file_is_a_clean_error(capsys, copy):
    (copy / "trajectory.npz").unlink()
    code, out, err = _check(capsys, copy)
    assert code == 2 and out == ""
    assert "trajectory.npz is missing" in err and "Traceback" not in err


def test_the_checker_imports_no_control_or_simulator_code():
    cli = ROOT / "src" / "ltl_coord_cli" / "ltl_coord_cli" / "outputs"
    tree = ast.parse((cli / "checker.py").read_text())
    tree_files = ast.parse((cli / "run_files.py").read_text())
    names = [n.module for t in (tree, tree_files) for n in ast.walk(t) if isinstance(n, ast.ImportFrom)]
    names += [
        a.name for t in (tree, tree_files) for n in ast.walk(t) if isinstance(n, ast.Import) for a in n.names
    ]
    assert not [
        m for m in names if m.startswith(("ltl_coord_sim", "ltl_coord_core.sim", "ltl_coord_core.control"))
    ]


def _as_realtime(run_dir: Path) -> None:
    summary = json.loads((run_dir / "summary.json").read_text())
    summary["mode"] = "realtime"
    (run_dir / "summary.json").write_text(json.dumps(summary))


def test_no_active_agent_is_a_violation_in_lockstep_but_a_handover_in_realtime(capsys, copy):
    def nobody(a):
        a["mode"][1:3, :] = 0  # no command held yet at t = 0.01, 0.02 s

    _edit_trajectory(copy, nobody)
    code, out, _ = _check(capsys, copy)
    assert code == 1
    assert "0 agents active at t = 0.01 s (agents []); exactly one expected (2 samples)" in out
    _as_realtime(copy)
    code, out, _ = _check(capsys, copy)
    assert code == 0, out
    assert "realtime: 2 handover samples with no active agent" in out


def test_two_active_agents_are_caught_in_realtime_too(capsys, copy):
    def both(a):
        a["mode"][500:510, 4] = 1

    _edit_trajectory(copy, both)
    _as_realtime(copy)
    code, out, _ = _check(capsys, copy)
    assert code == 1
    assert "2 agents active at t = 5.00 s (agents [1, 5])" in out


def test_a_late_handover_in_realtime_allows_only_the_previous_agent(capsys, copy):
    events = _events(copy)
    step = round(events[0]["time"] / 0.01) + 1  # first sample after turn 0 was applied

    def lagging(a):
        a["mode"][step : step + 3, :] = 0
        a["mode"][step : step + 3, 0] = 1  # agent 1 (turn 0's agent) still held active

    _edit_trajectory(copy, lagging)
    _as_realtime(copy)
    assert _check(capsys, copy)[0] == 0

    def wrong(a):
        a["mode"][step : step + 3, :] = 0
        a["mode"][step : step + 3, 3] = 1  # agent 4: neither the new nor the previous turn's agent

    _edit_trajectory(copy, wrong)
    code, out, _ = _check(capsys, copy)
    assert code == 1 and "agent 4 active at" in out


def test_a_short_handover_overlap_in_realtime_is_allowed_a_long_one_is_not(capsys, copy):
    """Realtime: the previous and the next turn's agents may both be held active for at most
    HANDOVER_OVERLAP_MAX (0.5 s) in a row; any other agent, or longer, is a violation."""
    from ltl_coord_cli.outputs.checker import HANDOVER_OVERLAP_MAX
    from ltl_coord_core.sim.stepper import HANDOVER_OVERLAP_MAX as SIMULATOR_BOUND

    assert HANDOVER_OVERLAP_MAX == SIMULATOR_BOUND == 0.5
    events = _events(copy)
    step = round(events[0]["time"] / 0.01) + 1  # first sample after turn 0 was applied

    def short(a):
        a["mode"][step : step + 3, 0] = 1  # agent 1 still held active beside agent 2: 0.03 s

    _edit_trajectory(copy, short)
    _as_realtime(copy)
    code, out, _ = _check(capsys, copy)
    assert code == 0, out
    assert "3 with both the previous and the next one" in out

    def long(a):
        a["mode"][step : step + 60, 0] = 1  # 0.60 s

    _edit_trajectory(copy, long)
    code, out, _ = _check(capsys, copy)
    assert code == 1 and "two agents active during a hand-over for 0.60 s (at most 0.5 s allowed)" in out
