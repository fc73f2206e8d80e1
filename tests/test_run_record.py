"""`ltl-coord run --record`: the distributed run writes a ROS 2 bag (MCAP) of every team topic."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from ltl_coord_cli.outputs.bag_info import read_bag_info

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.integration


def _per_step_steps(bag: Path) -> dict[str, list[int]]:
    """The step of every observation and command in the bag, per topic, in the order recorded."""
    from mcap.reader import make_reader

    from ltl_coord_ros import cdr_wire

    out: dict[str, list[int]] = {}
    with open(bag, "rb") as stream:
        for _schema, channel, message in make_reader(stream).iter_messages():
            if channel.topic.endswith("/observation"):
                out.setdefault(channel.topic, []).append(cdr_wire.decode_observation(message.data).step)
            elif channel.topic.endswith("/control"):
                out.setdefault(channel.topic, []).append(cdr_wire.decode_control_input(message.data).step)
    return out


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
    # started, so the bag must hold all K + 1 of them, in order. An observation may come twice:
    # the simulator sends the current one again to an agent whose resume request (repeated every
    # 0.1 s until answered) crossed the start; that agent still answers each step once.
    steps = _per_step_steps(out / "run.mcap")
    every = list(range(summary["steps"] + 1))
    for aid in range(1, 6):
        observed = steps[f"/agent_{aid}/observation"]
        assert sorted(set(observed)) == every and observed == sorted(observed), aid
        assert len(observed) - len(every) <= 1, (aid, len(observed))
        assert steps[f"/agent_{aid}/control"] == every, aid
        assert types[f"/agent_{aid}/observation"] == "ltl_coord_msgs/msg/Observation"
        assert counts[f"/agent_{aid}/plan"] == 1
        assert types[f"/agent_{aid}/state"] == "ltl_coord_msgs/msg/AgentState"
    assert "/clock" in counts and "/monitor" in counts
