"""`ltl-coord campaign --ros-runs M`: the first M scenarios also through the ROS backend (lockstep,
one process per agent), compared with their in-process runs event for event and bit for bit —
including a near-contact start where the adaptive sample-and-hold shortens holds, so the
distributed run must follow the same variable time grid. Plus the comparison itself (no ROS)."""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np
import pytest

from ltl_coord_cli.campaign import cluster, ros
from ltl_coord_cli.campaign import run as campaign
from ltl_coord_cli.main import main as cli_main
from ltl_coord_core.control.hybrid import GoalEvent

NEAR_CONTACT = (Path(__file__).parent / "data" / "near_contact_events.yaml").read_text()


def _traj(rows=4):
    return {
        "time": np.arange(rows) * 0.01,
        "x": np.arange(rows * 6, dtype=float).reshape(rows, 2, 3),
        "v": np.zeros((rows, 2, 3)),
        "mode": np.zeros((rows, 2), dtype=np.int8),
    }


def test_comparison_finds_an_event_and_a_single_bit_of_difference():
    ev = GoalEvent(0, 0.44, 1, "a1", frozenset({"p1"}), 0, (0.0, 0.8, 0.0))
    ref = _traj()
    as_json = [{"turn": 0, "time": 0.44, "agent": 1, "point": "a1", "services": ["p1"], "plan_index": 0}]
    assert ros.compare_runs([ev], ref, as_json, _traj()) == (True, True, 0.0, "")
    later = [{**as_json[0], "time": 0.45}]
    equal_events, equal_traj, _, diff = ros.compare_runs([ev], ref, later, _traj())
    assert not equal_events and equal_traj and diff.startswith("event 0: ros (0, 0.45")
    nudged = _traj()
    nudged["x"][2, 1, 0] = np.nextafter(nudged["x"][2, 1, 0], np.inf)
    equal_events, equal_traj, max_dx, diff = ros.compare_runs([ev], ref, as_json, nudged)
    assert equal_events and not equal_traj and 0 < max_dx < 1e-14 and "differ in x" in diff
    equal_events, equal_traj, max_dx, diff = ros.compare_runs([ev], ref, as_json, _traj(5))
    assert not equal_traj and max_dx is None and "ros 5 rows, in-process 4" in diff


@pytest.mark.integration
def test_ros_subset_equals_the_inprocess_runs(tmp_path, monkeypatch, capsys):
    generated = campaign.scenario_text
    monkeypatch.setattr(
        campaign, "scenario_text", lambda spec: NEAR_CONTACT if spec.index == 0 else generated(spec)
    )
    # worker threads in this process, so that they run the replaced scenario_text (the ROS runs
    # on workers of other hosts: test_campaign_dask.py)
    monkeypatch.setattr(cluster, "local_engine", functools.partial(cluster.local_engine, processes=False))
    out = tmp_path / "camp"
    code = cli_main(
        [
            "campaign",
            "--runs",
            "2",
            "--ros-runs",
            "2",
            "--seed",
            "3",
            "--duration",
            "2",
            "--agents",
            "2-3",
            "--jobs",
            "2",
            "--out",
            str(out),
            "--regressions",
            str(tmp_path / "reg"),
            "--json",
        ]
    )
    data = json.loads(capsys.readouterr().out)
    assert code == 0, data["ros_detail"]
    assert data["ok"] and data["totals"]["ros_runs"] == 2 and data["totals"]["ros_mismatches"] == 0
    near, generated_run = data["ros_detail"]
    assert [near["index"], generated_run["index"]] == [0, 1]
    for check in (near, generated_run):
        assert check["exit_code"] == 0 and check["cause"] == "" and check["first_difference"] == ""
        assert check["events_equal"] and check["trajectory_equal"] and check["max_position_difference"] == 0.0
    # the near-contact start: shortened holds and goal events (4 within 2 s in-process)
    assert near["shrunk_steps"] > 0 and near["events"] >= 4
    run0 = data["runs_detail"][0]
    assert run0["shrunk_steps"] == near["shrunk_steps"] and run0["steps"] > 200
    assert (Path(near["run_dir"]) / "ros" / "trajectory.npz").exists()
    assert (Path(near["run_dir"]) / "scenario.yaml").read_text() == NEAR_CONTACT


def test_bad_ros_runs_argument_is_a_clean_error(tmp_path, capsys):
    assert cli_main(["campaign", "--runs", "2", "--ros-runs", "3", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ltl-coord campaign: error: --ros-runs must be between 0 and --runs (2)")
