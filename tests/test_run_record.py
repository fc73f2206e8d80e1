"""`ltl-coord run --record`: the distributed run writes a ROS 2 bag (MCAP) of every team topic."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from ltl_coord_cli.bag_info import read_bag_info

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.integration


def test_recorded_bag_holds_every_command_and_the_plans(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run(
        [
            str(ROOT / "scripts" / "ltl-coord"),
            "run",
            "--duration",
            "3",
            "--record",
            "--no-plot",
            "--quiet",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    info = read_bag_info(out / "run.mcap")
    counts = {t.name: t.count for t in info.topics}
    types = {t.name: t.type for t in info.topics}
    # Lockstep: the simulator publishes the observations of steps k = 0..K (K = summary["steps"])
    # and every agent answers each with exactly one command; the recorder was matched before time
    # started, so the bag must hold all K + 1 of them.
    for aid in range(1, 6):
        assert counts[f"/agent_{aid}/observation"] == summary["steps"] + 1, aid
        assert counts[f"/agent_{aid}/control"] == summary["steps"] + 1, aid
        assert types[f"/agent_{aid}/observation"] == "ltl_coord_msgs/msg/Observation"
        assert counts[f"/agent_{aid}/plan"] == 1
        assert types[f"/agent_{aid}/state"] == "ltl_coord_msgs/msg/AgentState"
    assert "/clock" in counts and "/monitor" in counts
