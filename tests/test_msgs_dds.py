"""Every ltl_coord_msgs type crosses DDS between two separate processes unchanged."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ltl_coord_cli.outputs.message_dict import message_to_dict
from msg_samples import sample_messages

HERE = Path(__file__).resolve().parent
NODE = HERE / "msg_exchange_node.py"

pytestmark = pytest.mark.integration


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(HERE), env.get("PYTHONPATH", "")])
    return env


def test_every_message_type_round_trips_between_processes():
    pub = subprocess.Popen(
        [sys.executable, str(NODE), "pub"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=_env(),
    )
    try:
        assert pub.stdout.readline().strip() == "published"
        sub = subprocess.run(
            [sys.executable, str(NODE), "sub", "30"], capture_output=True, text=True, env=_env(), timeout=60
        )
        assert sub.returncode == 0, sub.stderr
        received = json.loads(sub.stdout.strip().splitlines()[-1])
    finally:
        pub.stdin.close()
        pub.wait(timeout=20)
    expected = {name: message_to_dict(msg) for name, msg in sample_messages().items()}
    assert sorted(received) == sorted(expected), "a message type did not arrive"
    for name, fields in expected.items():
        assert received[name] == fields, f"{name} changed in transit"
    # Spot checks written out by hand, independent of the converter used on both sides.
    assert received["AgentState"]["step"] == 2**40 + 7
    assert received["AgentState"]["position"] == {"x": 1.25, "y": -2.5, "z": 3.75}
    assert received["GoalReached"]["services"] == ["m5", "ünïcødé_service"]
    assert received["Observation"]["neighbor_ids"] == [1, 5, 4]
    assert received["Observation"]["neighbor_velocities"][2] == {"x": -2.5, "y": 3.5, "z": 4.5}
    assert [s["point"] for s in received["Plan"]["suffix"]] == ["c1", "c3", "c4"]
    assert received["MonitorStatus"]["min_clearance_pair"] == [1, 3]
    assert received["ControlInput"]["event_turn"] == 42
    assert received["AgentStatus"]["header"]["stamp"] == {"sec": 16, "nanosec": 123_456_789}


def test_message_fields_carry_units_in_their_definitions():
    """REP 103 / project rule: every numeric field of our .msg files documents its unit."""
    numeric = ("float64", "float32")
    msg_dir = HERE.parent / "src" / "ltl_coord_msgs" / "msg"
    missing = []
    for path in sorted(msg_dir.glob("*.msg")):
        lines = path.read_text().splitlines()
        for i, line in enumerate(lines):
            words = line.split()
            if not words or words[0].startswith("#") or "=" in line:
                continue
            if words[0] in numeric or words[0] in (
                "geometry_msgs/Point",
                "geometry_msgs/Vector3",
                "geometry_msgs/Point[]",
                "float64[]",
            ):
                comment = lines[i - 1] if i else ""
                if "[" not in comment:
                    missing.append(f"{path.name}: {line.strip()}")
    assert not missing, "fields without a unit in brackets: " + "; ".join(missing)
