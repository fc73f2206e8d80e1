"""`ltl-coord check` trusts nothing it can recompute: doctored summaries, a weakened formula in the
run's own scenario copy, a teleport with a forged velocity and forged commands each fail the check
(every case passed before)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from ltl_coord_cli.main import main
from test_checker import _edit_trajectory, _verdict

DURATION = 50.0  # [s] of the paper run: agent 1's first goal (t ~ 44 s)


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory) -> Path:
    from ltl_coord_core.scenario import default_scenario_path, load_scenario
    from ltl_coord_core.sim.inprocess import run_inprocess

    out = tmp_path_factory.mktemp("paper_run")
    result = run_inprocess(load_scenario(default_scenario_path()), duration=DURATION, out_dir=out)
    assert result.ok and len(result.events) == 1 and result.events[0].agent == 1
    return out


@pytest.fixture
def copy(paper_run, tmp_path) -> Path:
    target = tmp_path / "run"
    shutil.copytree(paper_run, target)
    return target


def _check(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(["check", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def _edit_summary(run_dir: Path, edit) -> None:
    path = run_dir / "summary.json"
    summary = json.loads(path.read_text())
    edit(summary)
    path.write_text(json.dumps(summary))


def test_the_untouched_run_passes_and_warns_about_its_own_copy(capsys, paper_run):
    code, out, err = _check(capsys, str(paper_run))
    assert code == 0, out
    assert "warning: checking against the run's own copy" in err and "--scenario FILE" in err
    from ltl_coord_core.scenario import default_scenario_path

    code, out, err = _check(capsys, str(paper_run), "--scenario", str(default_scenario_path()))
    assert code == 0 and "warning" not in err


def test_invented_collisions_fail(capsys, copy):
    fake = {"kind": "collision", "time": 3.0, "agents": [1, 2], "value": -0.5}
    _edit_summary(copy, lambda s: s.update(collisions=[fake] * 7, ok=False))
    code, out, _ = _check(capsys, str(copy))
    assert code == 1 and _verdict(out, "summary matches the record") == "FAIL"
    assert "7 collisions claimed, but no recorded sample overlaps" in out


def test_a_collision_count_that_is_not_a_list_is_bad_input(capsys, copy):
    _edit_summary(copy, lambda s: s.update(collisions=7))
    code, _, err = _check(capsys, str(copy))
    assert code == 2 and "summary.json: collisions must be a list, got 7" in err


def test_a_negative_min_clearance_fails(capsys, copy):
    recorded = json.loads((copy / "summary.json").read_text())["min_clearance"]
    _edit_summary(copy, lambda s: s.update(min_clearance=-3))
    code, out, _ = _check(capsys, str(copy))
    assert code == 1
    assert f"min_clearance = -3 m, but the recorded positions give {recorded:.9g} m" in out


def test_a_sim_time_beyond_the_record_fails(capsys, copy):
    _edit_summary(copy, lambda s: s.update(sim_time=1000.0))
    code, out, _ = _check(capsys, str(copy))
    assert code == 1
    assert f"sim_time = 1000.0, but the last recorded time gives {DURATION:.9g}" in out
    assert f"sim_time 1000.0 s exceeds duration {DURATION!r} s" in out


@pytest.mark.parametrize(
    "key, value",
    [("steps", 4), ("goals_reached", 3), ("a_hat_max", 0.0), ("short_holds", 12), ("first_goal_order", [2])],
)
def test_each_recomputed_figure_is_compared(capsys, copy, key, value):
    _edit_summary(copy, lambda s: s.update({key: value}))
    code, out, _ = _check(capsys, str(copy))
    assert code == 1 and f"{key} = {value!r}" in out


def test_a_weakened_formula_in_the_run_copy_fails_against_the_users_scenario(capsys, copy):
    """The run's copy says agent 1's task is `G F b1` and its plan only loops at c2: checked
    against the copy everything passes; against the user's scenario the plan misses the task."""
    from ltl_coord_core.scenario import default_scenario_path

    scenario = yaml.safe_load((copy / "scenario.yaml").read_text())
    scenario["agents"][0]["formula"] = "G F b1"
    (copy / "scenario.yaml").write_text(yaml.safe_dump(scenario, sort_keys=False))
    first = json.loads((copy / "events.jsonl").read_text().splitlines()[0])
    forged = {
        "prefix": [{"point": first["point"], "services": first["services"]}],
        "suffix": [{"point": "c2", "services": ["b1"]}],
    }
    _edit_summary(copy, lambda s: s["plans"].update({"1": forged}))
    code, out, _ = _check(capsys, str(copy))
    assert code == 0, out
    code, out, _ = _check(capsys, str(copy), "--scenario", str(default_scenario_path()))
    assert code == 1 and _verdict(out, "plans satisfy formulas") == "FAIL"
    assert "agent 1: plan word" in out and "does not satisfy G F (r1 & X (g1 & X (m1 & X b1)))" in out


def test_a_missing_scenario_option_file_is_bad_input(capsys, copy, tmp_path):
    code, _, err = _check(capsys, str(copy), "--scenario", str(tmp_path / "nope.yaml"))
    assert code == 2 and "--scenario" in err and "nope.yaml" in err


def test_a_teleport_with_a_forged_velocity_fails(capsys, copy):
    """Agent 3 jumps 0.3 m at t = 20 s with a recorded velocity of 1e6 m/s: no overlap, no broken
    edge, but neither the position nor the velocity follow eq. (1)."""
    k = 2000

    def teleport(a):
        a["x"][k:, 2] += np.array([0.3, 0.0, 0.0])
        a["v"][k, 2] = [1e6, 0.0, 0.0]

    _edit_trajectory(copy, teleport)
    code, out, _ = _check(capsys, str(copy))
    assert code == 1 and _verdict(out, "kinematics follow eq. (1)") == "FAIL"
    assert "agent 3: velocity from t = 19.9900 s to 20.0000 s does not follow eq. (1)" in out
    # (the forged 1e6 m/s widens the bound of the step into t = 20 s; the next step breaks it)
    assert "agent 3: position from t = 20.0000 s to 20.0100 s does not follow eq. (1)" in out


def test_a_teleport_alone_fails_the_position_check(capsys, copy):
    def teleport(a):
        a["x"][3000:, 0] += np.array([0.0, 0.3, 0.0])

    _edit_trajectory(copy, teleport)
    code, out, _ = _check(capsys, str(copy))
    assert code == 1 and "agent 1: position from t = 29.9900 s to 30.0000 s" in out


def _write_bag(path: Path, commands: dict[int, np.ndarray]) -> None:
    """run.mcap with every agent's ControlInput of every step: `commands` agent id -> (K, 3) [N]."""
    from mcap.writer import Writer

    from ltl_coord_ros.cdr_wire import encode_control_input

    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start()
        schema = writer.register_schema("ltl_coord_msgs/msg/ControlInput", "ros2msg", b"")
        for agent, forces in commands.items():
            channel = writer.register_channel(f"/agent_{agent}/control", "cdr", schema)
            for step, force in enumerate(forces):
                data = encode_control_input(
                    0,
                    0,
                    b"",
                    agent,
                    step,
                    tuple(float(f) for f in force),
                    0,
                    -1,
                    0.0,
                    1,
                    0,
                    0.0,
                    0.0,
                    10_000_000,
                    False,
                )
                writer.add_message(channel, step, data, step)
        writer.finish()


def test_forged_applied_commands_are_counted(capsys, copy):
    with np.load(copy / "trajectory.npz") as data:
        u = data["u"][:-1]
        ids = data["agent_ids"].tolist()
    _write_bag(copy / "run.mcap", {agent: u[:, c] for c, agent in enumerate(ids)})
    code, out, _ = _check(capsys, str(copy))
    assert code == 0 and _verdict(out, "applied commands are the agents'") == "PASS"
    assert f"{u.shape[0] * len(ids)} applied commands compared with run.mcap, 0 differ" in out

    def forge(a):
        a["u"][[100, 200, 300], 1] += np.array([0.5, 0.0, 0.0])

    _edit_trajectory(copy, forge)
    code, out, _ = _check(capsys, str(copy))
    assert code == 1 and _verdict(out, "applied commands are the agents'") == "FAIL"
    assert f"3 of {u.shape[0] * len(ids)} applied commands differ from the agents' recorded outputs" in out
    assert "agent 2 at step 100" in out
