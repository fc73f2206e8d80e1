"""The team's processes: each node in its own process group with its log file, stopped as a group.

`spawn` starts one (its stdout and stderr to `<log_dir>/<name>.log`, SIGTERM when this process
dies); `stop_children` stops any set of them (SIGINT, then SIGTERM, then SIGKILL after grace
periods, whole process groups, so nothing is orphaned); `TeamProcesses` is the launch's stage that
owns a run's children and stops them when it is left.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

STOP_GRACE = (5.0, 3.0)  # [s] after SIGINT, after SIGTERM


@dataclass
class Child:
    name: str  # "simulator" or "agent_<id>"
    popen: subprocess.Popen
    log_path: Path

    def last_lines(self, count: int = 8) -> list[str]:
        try:
            lines = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            return []
        return [ln for ln in lines if "RTPS_TRANSPORT_SHM" not in ln][-count:]


def pid_alive(pid: int) -> bool:
    """Whether process `pid` exists (a process of another user counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def die_with_parent() -> None:
    """In the child before exec: SIGTERM when its parent dies (Linux prctl PR_SET_PDEATHSIG)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)
    except OSError:
        pass


def spawn(
    name: str, cmd: list[str], env: dict[str, str], log_dir: Path, log_name: str | None = None
) -> Child:
    log_path = log_dir / f"{log_name or name}.log"
    with open(log_path, "wb") as log:
        popen = subprocess.Popen(
            cmd,
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            env=env,
            start_new_session=True,
            preexec_fn=die_with_parent,
        )
    return Child(name, popen, log_path)


def stop_children(children: list, grace_periods: tuple[float, float] = STOP_GRACE) -> None:
    """SIGINT every live child's process group, then SIGTERM, then SIGKILL, each after the
    previous one's grace period [s]; reap all. `children`: anything with a `popen`."""
    for sig, grace in (
        (signal.SIGINT, grace_periods[0]),
        (signal.SIGTERM, grace_periods[1]),
        (signal.SIGKILL, 2.0),
    ):
        live = [c for c in children if c.popen.poll() is None]
        if not live:
            break
        for c in live:
            try:
                os.killpg(c.popen.pid, sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + grace
        while time.monotonic() < deadline and any(c.popen.poll() is None for c in live):
            time.sleep(0.05)
    for c in children:
        try:
            os.killpg(c.popen.pid, signal.SIGKILL)  # stragglers of a group whose leader exited
        except (ProcessLookupError, PermissionError):
            pass
        c.popen.wait()


def describe_exit(child: Child) -> str:
    code = child.popen.returncode
    how = f"was killed by signal {-code}" if code is not None and code < 0 else f"exited with code {code}"
    tail = "\n    ".join(child.last_lines())
    return f"{child.name} (pid {child.popen.pid}) {how}" + (f"; last log lines:\n    {tail}" if tail else "")


class TeamProcesses:
    """The launch stage that owns a run's processes: `add` starts one and keeps it, `stop` (also
    when the `with` block is left) stops them all in the order they were added, once.

    `place(name, cmd)` is where node `name` runs: its virtual host and security enclave, or `cmd`
    as it is. `children` is the live list: a restarted agent replaces its dead child in it.
    `services` are the run's processes another stage started and stops (the discovery server):
    supervised with the team, a death of one is a fault like a node's."""

    def __init__(
        self, env: dict[str, str], log_dir: Path, place: Callable[[str, list[str]], list[str]]
    ) -> None:
        self.env = env
        self.log_dir = log_dir
        self.place = place
        self.children: list[Child] = []
        self.services: list[Child] = []
        self._stopped = False

    def spawn(
        self, name: str, cmd: list[str], log_name: str | None = None, env: dict[str, str] | None = None
    ) -> Child:
        """Node `name` started where it runs, not kept (a restart replaces a child itself); `env`:
        variables of this node only."""
        full_env = self.env if not env else {**self.env, **env}
        return spawn(name, self.place(name, cmd), full_env, self.log_dir, log_name=log_name)

    def add(self, name: str, cmd: list[str], env: dict[str, str] | None = None) -> Child:
        child = self.spawn(name, cmd, env=env)
        self.children.append(child)
        return child

    def first_dead(self, expected: Callable[[Child], bool] = lambda c: False) -> Child | None:
        """The first child or service that has exited, unless its death is `expected`."""
        return next(
            (c for c in [*self.services, *self.children] if c.popen.poll() is not None and not expected(c)),
            None,
        )

    def stop(self) -> None:
        if not self._stopped:
            self._stopped = True
            stop_children(self.children)

    def __enter__(self) -> TeamProcesses:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
