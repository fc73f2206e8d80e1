"""Starting `ltl-coord run` as a child process and finding its node processes, shared by the
integration tests that kill, suspend or interrupt parts of a distributed run."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import psutil

ROOT = Path(__file__).resolve().parents[1]


def start_run(*args: str) -> subprocess.Popen:
    """`python -m ltl_coord_cli.main run ARGS` from the repository root, output captured."""
    return subprocess.Popen([sys.executable, "-m", "ltl_coord_cli.main", "run", *args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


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


def wait_for_start(cli: subprocess.Popen, out: Path, timeout: float = 90.0) -> list[psutil.Process]:
    """The orchestrator's 6 children once the simulator logged that time started."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert cli.poll() is None, cli.communicate()
        log = out / "simulator.log"
        if log.exists() and "time starts" in log.read_text(errors="replace"):
            children = psutil.Process(cli.pid).children(recursive=True)
            if len(children) >= 6:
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
