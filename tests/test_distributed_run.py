"""The distributed run: the simulator node and one OS process per agent (6 processes for the paper
scenario), started and supervised by `ltl_coord_cli.launch.orchestrate` / `ltl-coord run`.

Reference: the in-process run (`ltl_coord_core.sim.inprocess`, written independently of the ROS nodes)
of the same scenario and seed. Lockstep mode must reproduce it: same goal events (agents, points,
services, turns; times within one control period) and positions within 1e-6 m.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

from cli_run import assert_gone, start_run, wait_for_sim_time, wait_for_start
from ltl_coord_cli.launch.options import RunOptions
from ltl_coord_cli.launch.orchestrate import run_distributed
from ltl_coord_core.sim import rundir
from ltl_coord_core.sim.inprocess import run_inprocess

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parent.parent
# The paper run's first goal event is at t = 44.48 s (agent 1 at c2); 46 s also covers the
# hand-over to agent 2 (active from 44.49 s on) in about 150 steps.
SHORT_DURATION = 46.0  # [s]


def _own_topics_only(ns: str, names: set[str]) -> set[str]:
    """Topics outside namespace `ns` other than the team's event topic."""
    return {t for t in names if not t.startswith(ns + "/") and t != "/events"}


class GraphProbe:
    """Reads each agent node's subscriptions and publications from the ROS graph while the run is on."""

    def __init__(self, agent_ids) -> None:
        self.agent_ids = tuple(agent_ids)
        self.subscriptions: dict[int, set[str]] = {}
        self.publications: dict[int, set[str]] = {}
        self.observed: dict[str, object] = {}

    def __call__(self, children) -> None:
        import rclpy
        from rclpy._rclpy_pybind11 import NodeNameNonExistentError

        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
        node = rclpy.create_node("graph_probe", context=ctx)
        try:
            deadline = time.monotonic() + 20.0
            for aid in self.agent_ids:
                ns = f"/agent_{aid}"
                while True:
                    try:
                        subs = {t for t, _ in node.get_subscriber_names_and_types_by_node("agent", ns)}
                        pubs = {t for t, _ in node.get_publisher_names_and_types_by_node("agent", ns)}
                    except NodeNameNonExistentError:  # not discovered by this new node yet
                        subs, pubs = set(), set()
                    if {f"{ns}/observation", "/events"} <= subs or time.monotonic() > deadline:
                        break
                    time.sleep(0.1)
                self.subscriptions[aid] = subs
                self.publications[aid] = pubs
            self._observe(node, ctx)
        finally:
            node.destroy_node()
            rclpy.try_shutdown(context=ctx)

    def _observe(self, node, ctx) -> None:
        """One message of each observer topic (best-effort, as RViz would subscribe)."""
        import rclpy
        from geometry_msgs.msg import PoseArray
        from visualization_msgs.msg import MarkerArray

        from ltl_coord_msgs.msg import MonitorStatus
        from ltl_coord_ros import qos

        for topic, kind in (
            ("/team/poses", PoseArray),
            ("/team/markers", MarkerArray),
            ("/monitor", MonitorStatus),
        ):
            node.create_subscription(
                kind, topic, lambda m, t=topic: self.observed.setdefault(t, m), qos.OBSERVER
            )
        executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        deadline = time.monotonic() + 20.0
        while len(self.observed) < 3 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        executor.shutdown()


@pytest.fixture(scope="module")
def short_run(scenario, tmp_path_factory):
    out = tmp_path_factory.mktemp("distributed") / "run"
    probe = GraphProbe(a.id for a in scenario.agents)
    options = RunOptions(
        scenario=Path(scenario.path).resolve(),
        agent_ids=probe.agent_ids,
        out_dir=out,
        duration=SHORT_DURATION,
        mode="lockstep",
        progress=False,
    )
    outcome = run_distributed(options, on_started=probe)
    return outcome, probe, out


@pytest.fixture(scope="module")
def short_reference(scenario):
    return run_inprocess(scenario, duration=SHORT_DURATION)


def _check_against_reference(out: Path, reference, period: float) -> None:
    events = rundir.read_events(out)
    assert reference.events, "the reference run must contain a goal event"
    got = [(e["turn"], e["agent"], e["point"], sorted(e["services"]), e["plan_index"]) for e in events]
    want = [(e.turn, e.agent, e.point, sorted(e.services), e.plan_index) for e in reference.events]
    assert got == want
    for e, r in zip(events, reference.events):
        assert abs(e["time"] - r.time) <= period + 1e-12
    traj = rundir.read_trajectory(out)
    ref = reference.trajectory
    assert traj["x"].shape == ref["x"].shape
    assert float(np.max(np.abs(traj["x"] - ref["x"]))) <= 1e-6  # [m]
    np.testing.assert_array_equal(traj["mode"], ref["mode"])
    np.testing.assert_array_equal(traj["agent_ids"], ref["agent_ids"])


def _check_invariants(out: Path) -> dict:
    summary = rundir.read_summary(out)
    assert summary["backend"] == "ros"
    assert summary["collisions"] == [] and summary["connectivity_breaks"] == []
    assert summary["non_finite"] == [] and summary["hybrid_violations"] == []
    assert summary["min_clearance"] > 0 and summary["max_edge_ratio"] < 1
    return summary


def test_lockstep_run_reproduces_the_inprocess_run(short_run, short_reference, scenario):
    outcome, _, out = short_run
    assert outcome.exit_code == 0 and not outcome.cause, outcome.cause
    _check_against_reference(out, short_reference, scenario.simulation.control_period)
    summary = _check_invariants(out)
    assert summary["ok"] and summary["mode"] == "lockstep"
    assert summary["steps"] == round(SHORT_DURATION / scenario.simulation.control_period)
    assert summary["goals_reached"] >= 1
    # one OS process per node, one log file each
    assert sorted(c.name for c in outcome.children) == [
        "agent_1",
        "agent_2",
        "agent_3",
        "agent_4",
        "agent_5",
        "simulator",
    ]
    assert len({c.popen.pid for c in outcome.children}) == 6
    for c in outcome.children:
        assert c.log_path.parent == out and c.log_path.stat().st_size > 0


def test_exactly_one_agent_is_active_at_every_step(short_run):
    _, _, out = short_run
    modes = rundir.read_trajectory(out)["mode"]
    assert np.all(modes.sum(axis=1) == 1)
    # the hand-over happened: agent 1 first, agent 2 after the first event
    assert modes[0, 0] == 1 and modes[-1, 1] == 1


def test_agents_subscribe_only_to_their_observation_and_the_events(short_run):
    _, probe, _ = short_run
    for aid in probe.agent_ids:
        ns = f"/agent_{aid}"
        subs = probe.subscriptions[aid]
        # rclpy nodes publish /rosout and /parameter_events; they subscribe to /parameter_events
        # only when a parameter event handler is used (we use none) — allowed explicitly here so
        # the test states exactly what it tolerates.
        assert _own_topics_only(ns, subs) - {"/parameter_events"} == set(), (aid, subs)
        # one per-step input (no state, sensing or /clock: no use_sim_time) and the events
        assert {f"{ns}/observation", "/events"} <= subs, (aid, subs)
        assert not {f"{ns}/state", f"{ns}/sensing", "/clock"} & subs, (aid, subs)
        pubs = probe.publications[aid]
        assert {f"{ns}/control", f"{ns}/status", f"{ns}/plan", "/events"} <= pubs, (aid, pubs)
        assert _own_topics_only(ns, pubs) - {"/rosout", "/parameter_events"} == set(), (aid, pubs)


def test_observer_topics_show_the_team(short_run, scenario):
    _, probe, _ = short_run
    poses = probe.observed["/team/poses"]
    assert len(poses.poses) == len(scenario.agents) and poses.header.frame_id == "world"
    markers = probe.observed["/team/markers"].markers
    spheres = [m for m in markers if m.ns == "agents"]
    assert sorted(m.id for m in spheres) == [a.id for a in scenario.agents]
    assert all(m.scale.x == pytest.approx(2.0) for m in spheres)  # diameter 2 r_i, r_i = 1 m
    labels = {m.text.split()[0] for m in markers if m.ns == "point_labels"}
    assert labels == set(scenario.points)
    assert len([m for m in markers if m.ns == "initial_edges"]) == 5  # E(x(0)) of the paper scenario
    monitor = probe.observed["/monitor"]
    assert monitor.min_clearance > 0 and 0 < monitor.max_edge_ratio < 1 and monitor.collisions == 0


def _agent_process(children: list[psutil.Process], agent_id: int) -> psutil.Process:
    for p in children:
        if f"agent_id:={agent_id}" in p.cmdline():
            return p
    raise AssertionError(f"no process for agent {agent_id}")


def test_a_bad_scenario_is_reported_before_anything_starts(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text((ROOT / "scenarios" / "paper.yaml").read_text().replace("d_con: 4.0", "d_con: 1.5"))
    out = tmp_path / "run"
    cli = start_run(str(bad), "--out", str(out))
    _, stderr = cli.communicate(timeout=60)
    assert cli.returncode == 2
    assert "d_con" in stderr and "Traceback" not in stderr, stderr
    assert not out.exists()  # nothing was started, no run directory


def test_a_killed_agent_stops_the_run_naming_it_and_leaves_no_orphans(tmp_path):
    out = tmp_path / "run"
    cli = start_run("--duration", "1000", "--out", str(out))
    try:
        children = wait_for_start(cli, out)
        _agent_process(children, 3).kill()
        _, stderr = cli.communicate(timeout=60)
    finally:
        if cli.poll() is None:
            cli.kill()
    assert cli.returncode != 0
    assert "agent_3" in stderr and "killed by signal 9" in stderr, stderr
    assert_gone(children)
    assert (out / "agent_3.log").exists() and (out / "simulator.log").exists()


def test_ctrl_c_stops_every_child_and_keeps_the_partial_run_directory(tmp_path):
    out = tmp_path / "run"
    cli = start_run("--duration", "1000", "--out", str(out))
    try:
        children = wait_for_start(cli, out)
        wait_for_sim_time(1.0)  # interrupted mid-run: some simulated time has passed
        cli.send_signal(signal.SIGINT)  # what Ctrl-C in the terminal sends to the orchestrator
        _, stderr = cli.communicate(timeout=60)
    finally:
        if cli.poll() is None:
            cli.kill()
    assert cli.returncode == 130, stderr
    assert "interrupted" in stderr
    assert_gone(children)
    summary = rundir.read_summary(out)
    assert summary["stop_reason"] == "interrupted" and 0 < summary["sim_time"] < 1000


def test_an_agent_that_stops_answering_is_named_by_the_lockstep_timeout(tmp_path):
    out = tmp_path / "run"
    cli = start_run("--duration", "1000", "--out", str(out), "--step-timeout", "2")
    try:
        children = wait_for_start(cli, out)
        _agent_process(children, 4).suspend()
        _, stderr = cli.communicate(timeout=60)
    finally:
        if cli.poll() is None:
            cli.kill()
    assert cli.returncode != 0
    assert "agent_4 did not answer" in stderr, stderr
    assert_gone(children)
    summary = rundir.read_summary(out)
    assert summary["timed_out_agents"] == [4] and not summary["ok"]


# Realtime mode runs at half the wall-clock rate: on this 2-core machine, shared with other work,
# the six Python processes answered most steps of a rate-1 run too late (71 % of the commands were
# held from the step before) and the one-step delay let the tight initial edge (1, 5) break at
# 22-32 s. At rate 0.5 the same run keeps every invariant (the CLI default stays rate 1).
REALTIME_RATE = "0.5"


def _realtime_run(tmp_path, duration: float) -> dict:
    out = tmp_path / "run"
    t0 = time.monotonic()
    # --force-rate: the budget check is test_realtime_overload's; the rate is low for a loaded host
    cli = start_run(
        "--mode",
        "realtime",
        "--rate",
        REALTIME_RATE,
        "--force-rate",
        "--duration",
        str(duration),
        "--out",
        str(out),
    )
    _, stderr = cli.communicate(timeout=60 + 3 * duration / float(REALTIME_RATE))
    wall = time.monotonic() - t0
    assert cli.returncode == 0, stderr
    summary = _check_invariants(out)
    assert summary["mode"] == "realtime" and summary["steps"] == round(duration / 0.01)
    modes = rundir.read_trajectory(out)["mode"]
    assert np.all(modes.sum(axis=1) <= 1)  # 0 only while an event is in flight (hand-over)
    # the sim time follows the rate history: REALTIME_RATE x wall (one entry), or, when the host
    # could not keep up and the simulator lowered the rate (`--on-overload slow`), the integral of
    # the rates over the wall time
    changes = summary["rate_changes"]
    ends = [c[0] for c in changes[1:]] + [summary["wall_time"]]
    paced = sum((end - wall0) * rate for (wall0, _, rate), end in zip(changes, ends))
    assert summary["sim_time"] == pytest.approx(paced, rel=0.1)
    assert summary["real_time_factor"] == pytest.approx(summary["sim_time"] / summary["wall_time"])
    print(
        f"realtime {duration:g} s at rate {REALTIME_RATE}: wall {wall:.1f} s, late "
        f"{summary['late_commands']}, missing {summary['missing_commands']}, hand-over steps "
        f"{summary['handover_steps']}, real-time factor {summary['real_time_factor']:.3f} "
        f"({summary['slowdowns']} slow-downs, lowest rate {summary['rate_min']:.3g})"
    )
    return summary


def test_realtime_run_keeps_the_invariants(tmp_path):
    _realtime_run(tmp_path, 15.0)


@pytest.mark.slow  # 120 s of wall time at rate 0.5
def test_realtime_run_of_60_s_keeps_the_invariants(tmp_path):
    summary = _realtime_run(tmp_path, 60.0)
    assert summary["goals_reached"] >= 1  # the first goal (44.48 s in lockstep) within 60 s


@pytest.mark.slow  # the full 1000 s; test_lockstep_run_reproduces_the_inprocess_run checks a short one
@pytest.mark.timeout(1200)  # about 3 min of wall time on this machine (real-time factor ~5.6)
def test_full_paper_run_in_lockstep_reproduces_the_inprocess_run(scenario, tmp_path):
    out = tmp_path / "run"
    options = RunOptions(
        scenario=Path(scenario.path).resolve(),
        agent_ids=tuple(a.id for a in scenario.agents),
        out_dir=out,
        duration=scenario.simulation.duration,
        mode="lockstep",
        progress=True,
    )
    t0 = time.monotonic()
    outcome = run_distributed(options)
    wall = time.monotonic() - t0
    assert outcome.exit_code == 0 and not outcome.cause, outcome.cause
    reference = run_inprocess(scenario)
    _check_against_reference(out, reference, scenario.simulation.control_period)
    summary = _check_invariants(out)
    modes = rundir.read_trajectory(out)["mode"]
    assert np.all(modes.sum(axis=1) == 1)
    print(
        f"full paper run: wall {wall:.1f} s, real-time factor {summary['real_time_factor']:.2f}, "
        f"goals {summary['goal_times']}"
    )
