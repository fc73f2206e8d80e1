"""Distributed runs whose participants discover each other through the run's own Fast DDS
discovery server (`ltl_coord_cli.launch.discovery`), and the `--discovery` choices.

Reference of the large team: its in-process run (`ltl_coord_core.sim.inprocess`, written
independently of the ROS nodes); lockstep must reproduce it exactly.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cli_run import assert_gone, start_run, wait_for_children
from ltl_coord_cli.errors import CliError
from ltl_coord_cli.launch import discovery
from ltl_coord_cli.launch.options import RunOptions
from ltl_coord_cli.launch.orchestrate import run_distributed
from ltl_coord_core.exit_codes import ExitCode
from ltl_coord_core.scenario_gen import write_scenario
from ltl_coord_core.sim import rundir
from ltl_coord_core.sim.inprocess import run_inprocess

ROOT = Path(__file__).resolve().parent.parent
LARGE_TEAM = 30  # agents: 32 participants, the most the localhost discovery reaches
LARGE_DURATION = 20.0  # [s] sim


def _cli(*argv: str, timeout: float = 180.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ltl_coord_cli.main", *argv],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=timeout,
    )


# --------------------------------------------------------------------------- choices


def test_modes_that_cannot_work_with_the_hosts_are_refused():
    with pytest.raises(CliError, match="--discovery subnet needs --hosts netns"):
        discovery.check_mode("subnet", "local", False)
    with pytest.raises(CliError, match="--discovery static needs --hosts netns"):
        discovery.check_mode("static", "local", False)
    with pytest.raises(CliError, match="cannot reach the other virtual hosts"):
        discovery.check_mode("localhost", "netns", False)
    with pytest.raises(CliError, match="--static-peers is --discovery static"):
        discovery.check_mode("server", "netns", True)
    for mode in ("auto", "localhost", "server"):
        discovery.check_mode(mode, "local", False)


def test_auto_keeps_the_simple_discovery_while_the_team_fits_it():
    from ltl_coord_cli.launch.team_size import LOCALHOST_PARTICIPANTS

    assert discovery.resolve_mode("auto", "local", False, LOCALHOST_PARTICIPANTS) == "localhost"
    assert discovery.resolve_mode("auto", "local", False, LOCALHOST_PARTICIPANTS + 1) == "server"
    assert discovery.resolve_mode("auto", "netns", False, 100) == "subnet"
    assert discovery.resolve_mode("auto", "netns", True, 3) == "static"
    assert discovery.resolve_mode("server", "local", False, 3) == "server"


def test_the_leased_port_skips_a_port_in_use_and_one_another_run_holds(tmp_path, monkeypatch):
    from ltl_coord_cli.launch.domain_lease import acquire_port

    monkeypatch.setenv("LTL_COORD_LOCK_DIR", str(tmp_path / "locks"))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind((discovery.LOCALHOST, 0))
        taken = busy.getsockname()[1]
        candidates = range(taken, taken + 3)
        first = acquire_port(candidates, discovery.port_free)
        second = acquire_port(candidates, discovery.port_free)
        try:
            # `taken` is bound by this test; the second lease does not get the first's port
            assert first.port == taken + 1 and second.port == taken + 2
            with pytest.raises(RuntimeError, match="in use or leased"):
                acquire_port(candidates, discovery.port_free)
        finally:
            first.release()
            second.release()


def test_a_graph_tool_finds_a_live_runs_server_and_ignores_a_dead_ones(tmp_path, monkeypatch):
    monkeypatch.setenv("LTL_COORD_LOCK_DIR", str(tmp_path / "locks"))
    env: dict[str, str] = {}
    assert discovery.tool_environment(150, env) == {}
    with discovery.served_record(150, "127.0.0.1:7301"):
        assert discovery.tool_environment(150, env) == {
            "ROS_DISCOVERY_SERVER": "127.0.0.1:7301",
            "ROS_SUPER_CLIENT": "TRUE",
        }
        assert discovery.tool_environment(151, env) == {}
    assert discovery.tool_environment(150, env) == {}
    # a record left by a run that was killed (its PID is gone) is not followed
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / "locks" / "domain-150.server").write_text(f"127.0.0.1:7301 {dead.pid}\n")
    assert discovery.tool_environment(150, env) == {}
    # the user's own server wins
    assert (
        discovery.tool_environment(150, {"ROS_DISCOVERY_SERVER": "10.0.0.1:11811"})["ROS_SUPER_CLIENT"]
        == "TRUE"
    )


def test_a_discovery_port_in_use_is_refused_before_anything_starts(tmp_path):
    out = tmp_path / "run"
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind((discovery.LOCALHOST, 0))
        port = busy.getsockname()[1]
        result = _cli("run", "--discovery", "server", "--discovery-port", str(port), "--out", str(out))
    assert result.returncode == ExitCode.USAGE, result.stderr
    assert f"--discovery-port {port}" in result.stderr and "in use" in result.stderr
    assert "Traceback" not in result.stderr
    assert not out.exists() and not list(tmp_path.glob(".run.partial-*"))


def test_discovery_options_need_the_ros_backend(tmp_path):
    result = _cli("run", "--backend", "inprocess", "--discovery", "server", "--out", str(tmp_path / "r"))
    assert result.returncode == ExitCode.USAGE and "--discovery needs --backend ros" in result.stderr


# --------------------------------------------------------------------------- live runs


@pytest.mark.integration
def test_a_killed_discovery_server_is_a_fault_naming_it(tmp_path):
    out = tmp_path / "run"
    cli = start_run("--discovery", "server", "--duration", "1000", "--out", str(out))
    try:
        children = wait_for_children(cli, count=7)  # server, simulator, 5 agents
        server = next(p for p in children if "fast-discovery-server" in " ".join(p.cmdline()))
        # time has started when the simulator says so: the server dies during the run
        wait_for_log(cli, "time starts")
        server.kill()
        _, stderr = cli.communicate(timeout=120)
    finally:
        if cli.poll() is None:
            cli.kill()
    assert cli.returncode == ExitCode.FAULT, stderr
    assert "discovery_server" in stderr and "killed by signal 9" in stderr, stderr
    assert_gone(children)
    summary = rundir.read_summary(out)  # the simulator still wrote the run directory
    assert summary["backend"] == "ros" and summary["steps"] > 0
    assert (out / "discovery_server.log").exists() and rundir.read_events(out) is not None


def wait_for_log(cli: subprocess.Popen, text: str, timeout: float = 120.0) -> None:
    """Until a child's command line says the run's simulator logged `text` (its log file in the
    staging directory the orchestrator writes to)."""
    import time

    import psutil

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert cli.poll() is None, cli.communicate()
        for p in psutil.Process(cli.pid).children(recursive=True):
            cmd = p.cmdline()
            out = next((c.split(":=", 1)[1] for c in cmd if c.startswith("out_dir:=")), None)
            if out is not None:
                log = Path(out) / "simulator.log"
                if log.exists() and text in log.read_text(errors="replace"):
                    return
        time.sleep(0.1)
    raise AssertionError(f"the simulator did not log {text!r}")


@pytest.fixture(scope="module")
def large_team(tmp_path_factory):
    base = tmp_path_factory.mktemp("large")
    scenario = write_scenario(base / "team.yaml", LARGE_TEAM, 7)
    return scenario


def _graph_lists(domain: int) -> tuple[subprocess.CompletedProcess, subprocess.CompletedProcess]:
    topics = _cli("topic", "list", "--domain", str(domain), "--wait", "60")
    nodes = _cli("node", "list", "--domain", str(domain), "--wait", "60")
    return topics, nodes


@pytest.mark.slow  # opt-in: starts of 30+ agents through the server are not reliable yet (docs/limitations.md)
def test_a_30_agent_team_under_the_server_equals_its_inprocess_run_and_shows_its_graph(large_team, tmp_path):
    out = tmp_path / "run"
    listed: dict[str, Any] = {}

    def inspect(children) -> None:
        listed["lists"] = _graph_lists(int(os.environ["ROS_DOMAIN_ID"]))
        # still running when both lists returned: they saw the team during the run
        listed["alive"] = children[0].popen.poll() is None

    options = RunOptions(
        scenario=Path(large_team.path).resolve(),
        agent_ids=tuple(a.id for a in large_team.agents),
        out_dir=out,
        duration=LARGE_DURATION,
        mode="lockstep",
        progress=False,
        discovery="server",
    )
    outcome = run_distributed(options, on_started=inspect)
    assert outcome.exit_code == ExitCode.OK, outcome.cause
    topics, nodes = listed["lists"]
    assert topics.returncode == 0 and nodes.returncode == 0, topics.stderr + nodes.stderr
    assert listed["alive"], "the run ended before the lists returned"
    node_names = set(nodes.stdout.split())
    assert {f"/agent_{a.id}/agent" for a in large_team.agents} | {"/simulator"} <= node_names
    topic_names = {line.split()[0] for line in topics.stdout.splitlines() if line.strip()}
    for a in large_team.agents:
        assert any(t.startswith(f"/agent_{a.id}/") for t in topic_names), (a.id, sorted(topic_names))
    assert (out / "discovery_server.log").exists()

    reference = run_inprocess(large_team, duration=LARGE_DURATION)
    events = rundir.read_events(out)
    got = [
        (e["turn"], e["agent"], e["point"], sorted(e["services"]), e["plan_index"], e["time"]) for e in events
    ]
    want = [(e.turn, e.agent, e.point, sorted(e.services), e.plan_index, e.time) for e in reference.events]
    assert got == want
    traj = rundir.read_trajectory(out)
    ref = reference.trajectory
    for key in ("x", "mode", "agent_ids"):
        np.testing.assert_array_equal(traj[key], ref[key])
    summary = rundir.read_summary(out)
    assert summary["collisions"] == [] and summary["connectivity_breaks"] == []


@pytest.mark.integration
def test_a_2_agent_team_under_the_localhost_discovery_runs_as_before(tmp_path):
    """No server, no ROS_DISCOVERY_SERVER, and the run equal to its in-process run."""
    scenario = write_scenario(tmp_path / "pair.yaml", 2, 7)
    out = tmp_path / "run"
    result = _cli(
        "run",
        str(tmp_path / "pair.yaml"),
        "--discovery",
        "localhost",
        "--duration",
        "5",
        "--out",
        str(out),
        "--no-plot",
        "--no-animation",
    )
    assert result.returncode == 0, result.stderr
    assert "ROS_DISCOVERY_SERVER" not in result.stderr and "discovery server" not in result.stderr
    assert "3 processes (simulator + 2 agents)" in result.stderr
    assert not (out / "discovery_server.log").exists()
    reference = run_inprocess(scenario, duration=5.0)
    traj, ref = rundir.read_trajectory(out), reference.trajectory
    for key in ("x", "mode", "agent_ids"):
        np.testing.assert_array_equal(traj[key], ref[key])
    assert [e["turn"] for e in rundir.read_events(out)] == [e.turn for e in reference.events]


class _LateEndpointsGraph:
    """A graph whose second node's endpoints arrive `late` spins after its name (as under load)."""

    def __init__(self, late: int) -> None:
        self.spins = 0
        self.late = late

    def spin_once(self, timeout_sec: float) -> None:
        import time

        self.spins += 1
        time.sleep(timeout_sec)

    def get_name(self) -> str:
        return "_ltl_coord_cli_1"

    def get_namespace(self) -> str:
        return "/"

    def _arrived(self) -> bool:
        return self.spins >= self.late

    def get_node_names_and_namespaces(self):
        return [("agent", "/agent_1"), ("agent", "/agent_2"), ("_ltl_coord_cli_2", "/")]

    def get_topic_names_and_types(self):
        topics = [("/agent_1/state", ["ltl_coord_msgs/msg/AgentState"])]
        return topics + ([("/agent_2/state", ["ltl_coord_msgs/msg/AgentState"])] if self._arrived() else [])

    def get_publishers_info_by_topic(self, topic):
        return []

    def get_subscriptions_info_by_topic(self, topic):
        return []

    def get_publisher_names_and_types_by_node(self, name, ns):
        if ns == "/agent_1" or (ns == "/agent_2" and self._arrived()):
            return [(f"{ns}/state", ["ltl_coord_msgs/msg/AgentState"])]
        return []  # the other tool's hidden node has none: it is not waited for

    def get_subscriber_names_and_types_by_node(self, name, ns):
        return []


def test_the_graph_tools_wait_until_every_node_seen_shows_its_endpoints():
    from ltl_coord_cli.launch.ros_graph import DISCOVERY_SETTLE, Observer

    # the endpoints of agent_2 arrive well after the graph has been quiet for the settle time
    late = int(3 * DISCOVERY_SETTLE / 0.05)
    graph = _LateEndpointsGraph(late)
    obs = Observer(graph, None, graph, 0)  # type: ignore[arg-type]
    obs.settle(longest=60.0)
    assert graph.spins >= late
    assert obs.nodes_without_endpoints(obs.snapshot()) == 0


@pytest.mark.integration
@pytest.mark.slow  # opt-in: starts of 30+ agents through the server are not reliable yet (docs/limitations.md)
def test_a_40_agent_team_runs_and_keeps_every_invariant(tmp_path):
    """Refused by the localhost discovery's participant limit; `auto` takes the server."""
    write_scenario(tmp_path / "team40.yaml", 40, 7)
    out = tmp_path / "run"
    result = _cli(
        "run",
        str(tmp_path / "team40.yaml"),
        "--duration",
        "10",
        "--out",
        str(out),
        "--no-plot",
        "--no-animation",
        timeout=1200,
    )
    assert result.returncode == 0, result.stderr
    assert "ROS_DISCOVERY_SERVER=127.0.0.1:" in result.stderr and "40 agents" in result.stderr
    summary = rundir.read_summary(out)
    assert summary["sim_time"] == pytest.approx(10.0)
    assert summary["collisions"] == [] and summary["connectivity_breaks"] == []
    assert summary["non_finite"] == [] and summary["hybrid_violations"] == []
    assert summary["ok"] and summary["active_overlap_steps"] == 0
    # the checker recomputes the invariants from the trajectory on its own
    check = _cli("check", str(out))
    assert check.returncode == 0, check.stdout + check.stderr
