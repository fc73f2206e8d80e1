"""Starting `ltl-coord run` as a child process, finding its node processes and waiting on the ROS
graph or the run's clock, shared by the integration tests that kill, suspend or interrupt parts of
a distributed run or inspect a live team."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import psutil

ROOT = Path(__file__).resolve().parents[1]


def start_run(*args: str) -> subprocess.Popen:
    """`python -m ltl_coord_cli.main run ARGS` from the repository root, output captured."""
    return subprocess.Popen(
        [sys.executable, "-m", "ltl_coord_cli.main", "run", *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def wait_for_children(cli: subprocess.Popen, count: int = 6, timeout: float = 90.0) -> list[psutil.Process]:
    """The orchestrator's `count` children as soon as they all exist, before time starts.

    For a run that may end (a fault stops it) a moment after time starts: snapshotting the
    children only once the start is logged would race with that end."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert cli.poll() is None, cli.communicate()
        children = psutil.Process(cli.pid).children(recursive=True)
        if len(children) >= count:
            return children
        time.sleep(0.05)
    raise AssertionError(f"the orchestrator did not start {count} processes")


def wait_for_start(
    cli: subprocess.Popen, out: Path, timeout: float = 90.0, count: int = 6
) -> list[psutil.Process]:
    """The orchestrator's `count` children (the paper team's simulator and 5 agents) once the
    simulator logged that time started."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert cli.poll() is None, cli.communicate()
        log = out / "simulator.log"
        if log.exists() and "time starts" in log.read_text(errors="replace"):
            children = psutil.Process(cli.pid).children(recursive=True)
            if len(children) >= count:
                return children
        time.sleep(0.2)
    raise AssertionError("the distributed run did not start")


def assert_gone(processes: list[psutil.Process], timeout: float = 10.0) -> None:
    """Every process in `processes` exits within `timeout` [s] (no orphans left)."""
    deadline = time.monotonic() + timeout
    alive = processes
    while time.monotonic() < deadline:
        alive = [p for p in processes if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]
        if not alive:
            return
        time.sleep(0.1)
    raise AssertionError(f"orphan processes left: {[(p.pid, p.cmdline()) for p in alive]}")


@contextmanager
def _probe(name: str) -> Iterator[tuple[object, object]]:
    """A node of its own context in this test's ROS domain, with an executor: (node, executor)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
    node = rclpy.create_node(name, context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def wait_for_sim_time(t: float, timeout: float = 90.0) -> None:
    """Block until the run's /clock reaches `t` [s] sim."""
    from rosgraph_msgs.msg import Clock

    from ltl_coord_ros import qos

    with _probe("clock_probe") as (node, executor):
        now = [0.0]
        node.create_subscription(
            Clock,
            qos.CLOCK_TOPIC,
            lambda m: now.__setitem__(0, m.clock.sec + m.clock.nanosec * 1e-9),
            qos.CLOCK,
        )
        deadline = time.monotonic() + timeout
        while now[0] < t:
            assert time.monotonic() < deadline, f"the run's clock did not reach {t:g} s (at {now[0]:g} s)"
            executor.spin_once(timeout_sec=0.05)


def wait_for_nodes(ready: Callable[[set[str]], bool], timeout: float = 60.0) -> set[str]:
    """The fully qualified node names of the ROS graph (hidden ones too) once `ready(names)`."""
    with _probe("_graph_probe") as (node, executor):
        deadline = time.monotonic() + timeout
        while True:
            names = {ns.rstrip("/") + "/" + n for n, ns in node.get_node_names_and_namespaces()}
            if ready(names):
                return names
            assert time.monotonic() < deadline, f"the ROS graph did not get ready: {sorted(names)}"
            executor.spin_once(timeout_sec=0.1)
