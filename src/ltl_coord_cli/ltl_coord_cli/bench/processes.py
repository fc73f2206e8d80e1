"""Process helpers of the ROS benchmarks: a leased domain, spawning children, stopping exactly them.

Children run in their own process group (so a stop reaches their helpers too, and nothing else);
they are stopped by pid: SIGINT, then SIGTERM, then SIGKILL after grace periods.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterable, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

GRACE = (3.0, 2.0)  # [s] after SIGINT, after SIGTERM


@contextmanager
def leased_domain():
    """A ROS_DOMAIN_ID of our own for the block (see ltl_coord_cli.launch.domain_lease)."""
    from ltl_coord_cli.launch.domain_lease import acquire_domain_id

    lease = acquire_domain_id()
    try:
        yield lease.domain_id
    finally:
        lease.release()


def child_env(
    domain_id: int, extra: Mapping[str, str] | None = None, drop: Iterable[str] = ()
) -> dict[str, str]:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_COLORIZED_OUTPUT"] = "0"
    for key in drop:
        env.pop(key, None)
    env.update(extra or {})
    return env


@dataclass
class Child:
    name: str
    popen: subprocess.Popen
    log: Path | None = None

    @property
    def pid(self) -> int:
        return self.popen.pid


def spawn(
    name: str, cmd: list[str], env: Mapping[str, str], log_dir: Path | None = None, stdin=subprocess.DEVNULL
) -> Child:
    """Start `cmd`; stdout is a pipe (JSON results), stderr goes to `log_dir/<name>.log` or nowhere."""
    log = (log_dir / f"{name}.log") if log_dir is not None else None
    if log is None:
        popen = subprocess.Popen(
            cmd,
            stdin=stdin,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            env=dict(env),
            start_new_session=True,
            text=True,
        )
        return Child(name, popen, log)
    with open(log, "wb") as err:  # the child keeps its own descriptor of the log
        popen = subprocess.Popen(
            cmd,
            stdin=stdin,
            stdout=subprocess.PIPE,
            stderr=err,
            env=dict(env),
            start_new_session=True,
            text=True,
        )
    return Child(name, popen, log)


def python_module(module: str, *args: str) -> list[str]:
    return [sys.executable, "-m", module, *args]


def stop(children: Iterable[Child]) -> None:
    """Stop every live child (its process group): SIGINT, SIGTERM, SIGKILL; reap all (the
    orchestrator's `stop_children`, with the benchmarks' shorter grace periods)."""
    from ltl_coord_cli.launch.processes import stop_children

    stop_children(list(children), GRACE)


def json_lines(child: Child, timeout: float) -> list[dict]:
    """The JSON lines a child printed on stdout (waits for it to exit, at most `timeout` [s])."""
    try:
        out, _ = child.popen.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        return []
    rows = []
    for line in (out or "").splitlines():
        line = line.strip()
        if line.startswith("{"):
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                pass
    return rows


def load() -> dict:
    """Load averages and core count now: the benchmarks share the machine, say how busy it was."""
    one, five, fifteen = os.getloadavg()
    return {
        "load_1min": round(one, 2),
        "load_5min": round(five, 2),
        "load_15min": round(fifteen, 2),
        "cores": os.cpu_count(),
    }
