"""Inspection, recording, checker and plots against a live distributed team:
`ltl-coord run` (realtime mode, the paper scenario, shortened) in the background, recorded by
`ltl-coord bag record` started before it; `node list`, `topic list/info/echo/hz` while it runs; then the bag
is compared with the run's own trajectory and events, and `check`/`plot` run on its directory."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from cli_run import wait_for_nodes
from ltl_coord_cli.outputs.checker import CHECKS

ROOT = Path(__file__).resolve().parent.parent
# realtime mode, half speed: the team is up for DURATION / RATE = 60 s of wall time however fast
# or loaded the host is, long enough for the inspections
DURATION = 30.0  # [s] of sim time
RATE = 0.5  # sim seconds per wall second
AGENTS = (1, 2, 3, 4, 5)

pytestmark = pytest.mark.integration


def _env() -> dict[str, str]:
    env = dict(os.environ)
    return env


def cli(*argv: str, timeout: float = 90.0):
    return subprocess.run(
        [sys.executable, "-m", "ltl_coord_cli.main", *argv],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=timeout,
    )


def cli_until(ok, *argv: str, attempts: int = 3):
    """`cli(*argv)` again (at most `attempts` times) until `ok(result)`: graph discovery on a
    loaded host is eventually complete, not at a fixed time."""
    for _ in range(attempts):
        result = cli(*argv)
        if ok(result):
            break
    return result


@pytest.fixture(scope="module")
def team(tmp_path_factory):
    base = tmp_path_factory.mktemp("live")
    out, bag = base / "run", base / "team.mcap"
    recorder = subprocess.Popen(
        [sys.executable, "-m", "ltl_coord_cli.main", "bag", "record", str(bag)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
    )
    # the recorder's graph node is up before the team starts: it sees every topic appear
    wait_for_nodes(lambda names: any(n.endswith(f"_{recorder.pid}") for n in names))
    log = open(base / "run.log", "w")  # noqa: SIM115 - closed in the finally below, after the run
    run = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "ltl_coord_cli.main",
            "run",
            "--mode",
            "realtime",
            "--rate",
            str(RATE),
            "--duration",
            str(DURATION),
            "--out",
            str(out),
            "--quiet",
            "--force-rate",
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
        env=_env(),
    )
    try:
        started = cli("topic", "echo", "/clock", "--once", "--wait", "60", "--timeout", "60", timeout=150)
        assert started.returncode == 0, started.stderr + (base / "run.log").read_text()
        yield {"out": out, "bag": bag, "run": run, "recorder": recorder, "log": base / "run.log"}
    finally:
        for proc in (run, recorder):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout=60)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
        log.close()


@pytest.fixture(scope="module")
def finished(team):
    """The run waited to its end, then the recorder stopped (the bag finished)."""
    code = team["run"].wait(timeout=600)
    assert code == 0, team["log"].read_text()
    team["recorder"].send_signal(signal.SIGINT)
    _out, err = team["recorder"].communicate(timeout=60)
    assert team["recorder"].returncode == 0, err
    return team


def test_node_list_shows_the_simulator_and_every_agent(team):
    expected = {"/simulator"} | {f"/agent_{a}/agent" for a in AGENTS}
    r = cli_until(lambda r: expected <= set(r.stdout.split()), "node", "list")
    assert r.returncode == 0, r.stderr
    assert expected <= set(r.stdout.split()), r.stdout


def test_topic_list_shows_every_team_topic_with_its_type(team):
    expected = {
        "/clock [rosgraph_msgs/msg/Clock]",
        "/events [ltl_coord_msgs/msg/GoalReached]",
        "/team/poses [geometry_msgs/msg/PoseArray]",
        "/team/markers [visualization_msgs/msg/MarkerArray]",
        "/monitor [ltl_coord_msgs/msg/MonitorStatus]",
    }
    types = {
        "observation": "Observation",
        "state": "AgentState",
        "control": "ControlInput",
        "status": "AgentStatus",
        "plan": "Plan",
    }
    expected |= {f"/agent_{a}/{t} [ltl_coord_msgs/msg/{ty}]" for a in AGENTS for t, ty in types.items()}
    r = cli_until(lambda r: expected <= set(r.stdout.splitlines()), "topic", "list", "-t")
    assert r.returncode == 0, r.stderr
    assert expected <= set(r.stdout.splitlines()), expected - set(r.stdout.splitlines())


def test_topic_info_of_the_event_and_control_topics(team):
    r = cli_until(lambda r: "Publisher count: 5" in r.stdout, "topic", "info", "/events")
    assert r.returncode == 0, r.stderr
    text = r.stdout
    assert "Type: ltl_coord_msgs/msg/GoalReached" in text and "Publisher count: 5" in text
    pubs = text.split("Publisher count: 5")[1].split("Subscription count:")[0]
    for a in AGENTS:
        assert f"/agent_{a}/agent  QoS: RELIABLE, TRANSIENT_LOCAL" in pubs
    subs = text.split("Subscription count:")[1]
    assert "/simulator  QoS: RELIABLE, TRANSIENT_LOCAL" in subs
    r = cli_until(
        lambda r: "/simulator  QoS" in r.stdout and "Publisher count: 1" in r.stdout,
        "topic",
        "info",
        "/agent_2/control",
    )
    lines = r.stdout.splitlines()
    assert "Publisher count: 1" in lines  # the simulator subscribes, and so does the recorder
    # realtime: a command is sensor data, the newest on time or none (best effort, keep last 1)
    assert any(ln.startswith("  /agent_2/agent  QoS: BEST_EFFORT, VOLATILE") for ln in lines), lines
    assert any(ln.startswith("  /simulator  QoS: BEST_EFFORT, VOLATILE") for ln in lines), lines


def test_echo_shows_the_latched_plan_and_live_poses(team):
    from ltl_coord_core.scenario import default_scenario_path, load_scenario

    formula = load_scenario(default_scenario_path()).agent(3).formula
    r = cli("topic", "echo", "/agent_3/plan", "--once", "--timeout", "30")
    assert r.returncode == 0, r.stderr
    plan = yaml.safe_load(r.stdout.split("---")[0])
    assert plan["agent_id"] == 3 and plan["formula"] == formula and plan["suffix"]
    r = cli("topic", "echo", "/team/poses", "--once", "--timeout", "30")
    assert r.returncode == 0, r.stderr
    poses = yaml.safe_load(r.stdout.split("---")[0])
    assert len(poses["poses"]) == len(AGENTS)


def test_echo_csv_of_an_agent_state(team):
    r = cli("topic", "echo", "/agent_1/state", "--csv", "--count", "3", "--timeout", "30")
    assert r.returncode == 0, r.stderr
    header, *rows = r.stdout.splitlines()
    names = header.split(",")
    steps = [int(dict(zip(names, row.split(",")))["step"]) for row in rows]
    assert len(rows) == 3 and steps == sorted(steps)
    assert all(dict(zip(names, row.split(",")))["agent_id"] == "1" for row in rows)


def test_hz_of_the_clock(team):
    r = cli("topic", "hz", "/clock", "--duration", "2")
    assert r.returncode == 0, r.stderr
    rate = float(r.stdout.split("final: average rate: ")[1].split()[0])
    assert rate > 1.0  # realtime: /clock after each catch-up batch of steps


def test_bag_matches_the_runs_own_log(finished):
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message

    from ltl_coord_cli.outputs.message_dict import get_message_class

    out = finished["out"]
    summary = json.loads((out / "summary.json").read_text())
    events = [ln for ln in (out / "events.jsonl").read_text().splitlines() if ln.strip()]
    with np.load(out / "trajectory.npz") as data:
        x, ids = data["x"], list(data["agent_ids"])
    states: dict[int, list[tuple[int, tuple[float, float, float]]]] = {a: [] for a in AGENTS}
    counts: dict[str, int] = {}
    with open(finished["bag"], "rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages(log_time_order=False):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic.endswith("/state"):
                m = deserialize_message(message.data, get_message_class(schema.name))
                states[m.agent_id].append((m.step, (m.position.x, m.position.y, m.position.z)))
    # transient-local topics: the whole history, whenever the recorder joined
    assert counts.get("/events", 0) == len(events)
    for a in AGENTS:
        assert counts.get(f"/agent_{a}/plan") == 1, counts
    for a in AGENTS:
        # realtime mode publishes the state after each catch-up batch of steps: a subset of the
        # steps, in order, each exactly the run's own trajectory sample. A step can come twice: the
        # simulator sends the current step's state again to an agent that asks to resume before
        # its first answer (on a loaded host an agent's request can cross the start)
        steps = [k for k, _ in states[a]]
        assert len(set(steps)) >= 100, f"agent {a}: only {len(set(steps))} states recorded"
        assert steps == sorted(steps) and steps[-1] <= summary["steps"]
        col = ids.index(a)
        for k, position in states[a]:
            assert position == tuple(x[k, col]), (a, k)


def test_check_and_plot_on_the_distributed_run(finished, tmp_path):
    r = cli("check", str(finished["out"]))
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.splitlines()[-1] == f"verdict: PASS ({len(CHECKS)}/{len(CHECKS)} checks passed)"
    r = cli("plot", str(finished["out"]), "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    assert len(r.stdout.split()) == 5
