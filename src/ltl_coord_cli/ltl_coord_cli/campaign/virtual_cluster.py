"""A Dask cluster on the project's virtual hosts (`ltl_coord_cli.launch.hosts`), for the tests and
`bench campaign`.

`dask scheduler` on host `scheduler` (198.18.0.1), one `dask worker` (a nanny and its worker
process, one thread) on each host `worker_<i>`, and a host `client` for the campaign's client,
every one in its own network namespace with a private /dev/shm, joined by a bridge: the client and
the workers share no network stack and the campaign directory is written by the client only (the
workers' own scratch space is a directory of their own). The processes run this interpreter and
inherit this process's environment (the project's, from scripts/env.sh), as a user starts them
with the commands of docs/campaigns.md.

Readiness is a condition each process reports: the scheduler writes its `--scheduler-file`, a
worker logs `Registered to:`; `start` waits for those (bounded by `timeout`, and failing at once
when a process exits). Needs root (`hosts.unsupported` says why not).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import IO

from ltl_coord_cli.launch.hosts import NetworkPlan, VirtualHosts

SCHEDULER_PORT = 8786  # Dask's usual port, on the scheduler's own host
READY_TIMEOUT = 120.0  # [s] wall for the scheduler and every worker to be up
REGISTERED = "Registered to:"  # the line a worker logs once the scheduler knows it


class ClusterError(RuntimeError):
    """A process of the virtual cluster did not come up; the message names it and its log."""


class VirtualCluster:
    """Scheduler, `workers` workers and the client's host; a context manager (all stopped on exit)."""

    def __init__(self, workers: int = 2, log_dir: Path | None = None) -> None:
        self.names = [f"worker_{i}" for i in range(workers)]
        self.plan = NetworkPlan.for_nodes(["scheduler", *self.names, "client"])
        self.hosts = VirtualHosts(self.plan)
        self._tmp = tempfile.TemporaryDirectory(prefix="ltl-coord-dask-")
        self.log_dir = Path(log_dir) if log_dir is not None else Path(self._tmp.name)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.procs: dict[str, subprocess.Popen] = {}
        self._logs: list[IO[bytes]] = []

    @property
    def address(self) -> str:
        return f"tcp://{self.plan.host('scheduler').address}:{SCHEDULER_PORT}"

    def log(self, node: str) -> Path:
        return self.log_dir / f"{node}.log"

    def __enter__(self) -> VirtualCluster:
        try:
            self.hosts.setup()
            self.start()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _spawn(self, node: str, cmd: list[str]) -> subprocess.Popen:
        log = open(self.log(node), "ab")  # noqa: SIM115 (the process's log until `close`)
        self._logs.append(log)
        proc = subprocess.Popen(
            self.hosts.command(node, cmd),
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # a process group of its own: `kill` reaches nanny and worker
        )
        self.procs[node] = proc
        return proc

    def _wait(self, node: str, ready, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        proc = self.procs[node]
        while not ready():
            if proc.poll() is not None:
                raise ClusterError(
                    f"{node} exited with {proc.returncode} before it was ready (log {self.log(node)})"
                )
            if time.monotonic() > deadline:
                raise ClusterError(f"{node} not ready within {timeout:g} s (log {self.log(node)})")
            time.sleep(0.05)

    def start(self, timeout: float = READY_TIMEOUT) -> None:
        """Start the scheduler, then the workers; return once every worker is registered."""
        scratch = Path(self._tmp.name)
        info = scratch / "scheduler.json"
        host = self.plan.host("scheduler").address
        self._spawn(
            "scheduler",
            [
                sys.executable,
                "-m",
                "distributed.cli.dask_scheduler",
                "--host",
                host,
                "--port",
                str(SCHEDULER_PORT),
                "--no-dashboard",
                "--scheduler-file",
                str(info),
            ],
        )
        self._wait("scheduler", lambda: _scheduler_file_ready(info), timeout)
        for name in self.names:
            self.start_worker(name, wait=False)
        for name in self.names:
            self._wait(name, lambda n=name: REGISTERED in self.log(n).read_text(errors="replace"), timeout)

    def start_worker(self, name: str, wait: bool = True, timeout: float = READY_TIMEOUT) -> None:
        work = Path(self._tmp.name) / name
        work.mkdir(exist_ok=True)
        self._spawn(
            name,
            [
                sys.executable,
                "-m",
                "distributed.cli.dask_worker",
                self.address,
                "--host",
                self.plan.host(name).address,
                "--nthreads",
                "1",
                "--nworkers",
                "1",
                "--name",
                name,
                "--no-dashboard",
                "--local-directory",
                str(work),
            ],
        )
        if wait:
            self._wait(name, lambda: REGISTERED in self.log(name).read_text(errors="replace"), timeout)

    def client_command(self, cmd: list[str]) -> list[str]:
        """`cmd` run on the client's host."""
        return self.hosts.command("client", cmd)

    def kill(self, node: str) -> None:
        """SIGKILL every process of `node` (a worker: its nanny and its worker process)."""
        proc = self.procs[node]
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()

    def close(self) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGTERM)
                except ProcessLookupError:
                    continue
        for proc in self.procs.values():
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        for log in self._logs:
            log.close()
        self._logs.clear()
        self.hosts.close()
        self._tmp.cleanup()


def _scheduler_file_ready(path: Path) -> bool:
    try:
        return "address" in json.loads(path.read_text())
    except (OSError, ValueError):
        return False
