"""`ltl-coord topic list|info|echo|hz` and `node list` against a
live stand-in team (`team_publisher.py`, its own process, the run's topic names and QoS)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from cli_run import wait_for_nodes

ROOT = Path(__file__).resolve().parent.parent
PUBLISHER = ROOT / "tests" / "team_publisher.py"

pytestmark = pytest.mark.integration


def _env(**extra) -> dict[str, str]:
    env = dict(os.environ)
    env.update(extra)
    return env


@pytest.fixture(scope="module")
def team():
    proc = subprocess.Popen(
        [sys.executable, str(PUBLISHER)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
    )
    try:
        assert proc.stdout.readline().strip() == "ready", proc.stderr.read()
        wait_for_nodes(lambda names: {"/agent_1/agent", "/simulator"} <= names)
        yield proc
    finally:
        proc.stdin.close()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def cli(*argv: str, env: dict[str, str] | None = None, timeout: float = 60.0):
    return subprocess.run(
        [sys.executable, "-m", "ltl_coord_cli.main", *argv],
        capture_output=True,
        text=True,
        env=env or _env(),
        timeout=timeout,
    )


def _documents(out: str) -> list[dict]:
    return [yaml.safe_load(doc) for doc in out.split("---\n") if doc.strip()]


def test_node_list(team):
    r = cli("node", "list")
    assert r.returncode == 0, r.stderr
    names = r.stdout.split()
    assert "/agent_1/agent" in names and "/simulator" in names
    assert not [n for n in names if n.rsplit("/", 1)[-1].startswith("_")]


def test_topic_list_with_types(team):
    r = cli("topic", "list", "-t")
    assert r.returncode == 0, r.stderr
    lines = set(r.stdout.splitlines())
    for line in (
        "/events [ltl_coord_msgs/msg/GoalReached]",
        "/agent_1/plan [ltl_coord_msgs/msg/Plan]",
        "/agent_1/state [ltl_coord_msgs/msg/AgentState]",
        "/monitor [ltl_coord_msgs/msg/MonitorStatus]",
        "/clock [rosgraph_msgs/msg/Clock]",
    ):
        assert line in lines
    plain = cli("topic", "list")
    assert "/events" in plain.stdout.split() and "[" not in plain.stdout


def test_topic_info_shows_type_endpoints_and_qos(team):
    r = cli("topic", "info", "/events")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[:3] == ["Topic: /events", "Type: ltl_coord_msgs/msg/GoalReached", "Publisher count: 1"]
    assert lines[3].split() == ["/agent_1/agent", "QoS:", "RELIABLE,", "TRANSIENT_LOCAL"]
    assert "Subscription count: 0" in lines
    monitor = cli("topic", "info", "monitor")  # relative name resolves to /monitor
    assert "/simulator  QoS: BEST_EFFORT, VOLATILE" in monitor.stdout


def test_echo_replays_the_event_history_in_turn_order(team):
    r = cli("topic", "echo", "/events", "--count", "3", "--timeout", "20")
    assert r.returncode == 0, r.stderr
    docs = _documents(r.stdout)
    assert [(d["turn"], d["agent_id"], d["point"], d["services"]) for d in docs] == [
        (0, 1, "c2", ["b1"]),
        (1, 2, "c4", ["m2"]),
        (2, 3, "c4", ["m3"]),
    ]
    assert docs[1]["header"]["stamp"] == {"sec": 20, "nanosec": 0}
    assert docs[2]["position"] == {"x": 2.0, "y": -1.5, "z": 2.25}


def test_echo_once_of_a_latched_plan(team):
    r = cli("topic", "echo", "/agent_1/plan", "--once", "--timeout", "20")
    assert r.returncode == 0, r.stderr
    (plan,) = _documents(r.stdout)
    assert plan["formula"] == "G F (r1 & X (g1 & X (m1 & X b1)))"
    assert plan["prefix"] == []
    assert plan["suffix"] == [
        {"point": "c2", "position": {"x": -5.0, "y": 0.0, "z": 5.0}, "services": ["b1"]}
    ]


def test_echo_of_a_best_effort_topic(team):
    # a reliable subscription would not match the best-effort publisher: nothing would arrive
    r = cli("topic", "echo", "/monitor", "--once", "--timeout", "20")
    assert r.returncode == 0, r.stderr
    (doc,) = _documents(r.stdout)
    assert doc["min_clearance"] == 0.5 and doc["min_clearance_pair"] == [1, 3]


def test_echo_csv(team):
    r = cli("topic", "echo", "/agent_1/state", "--csv", "--count", "2", "--timeout", "20")
    assert r.returncode == 0, r.stderr
    header, *rows = r.stdout.splitlines()
    names = header.split(",")
    assert names[:3] == ["header.stamp.sec", "header.stamp.nanosec", "header.frame_id"]
    assert len(rows) == 2
    for row in rows:
        fields = dict(zip(names, row.split(",")))
        assert fields["header.frame_id"] == "world" and fields["velocity.x"] == "0.5"
        # the stand-in moves x = 0.01 step [m]
        assert float(fields["position.x"]) == pytest.approx(0.01 * int(fields["step"]))


def test_hz_measures_the_50_hz_state_topic(team):
    r = cli("topic", "hz", "/agent_1/state", "--duration", "3")
    assert r.returncode == 0, r.stderr
    final = [line for line in r.stdout.splitlines() if line.startswith("final: average rate: ")]
    assert final, r.stdout
    rate = float(final[0].split("average rate: ")[1])
    assert 40.0 < rate < 60.0
    assert "std dev:" in r.stdout and "window:" in r.stdout


def test_domain_option_overrides_the_environment(team):
    env = _env()
    ours = env.pop("ROS_DOMAIN_ID")
    r = cli("topic", "list", "--domain", ours, env=env)
    assert r.returncode == 0 and "/events" in r.stdout.split()


def test_unknown_topic_is_a_clean_error(team):
    r = cli("topic", "echo", "/no_such_topic", "--wait", "1")
    assert r.returncode == 2
    assert "no publisher on /no_such_topic" in r.stderr and "Traceback" not in r.stderr
    r = cli("topic", "info", "/no_such_topic", "--wait", "1")
    assert r.returncode == 2 and "topic /no_such_topic is not on the graph" in r.stderr
