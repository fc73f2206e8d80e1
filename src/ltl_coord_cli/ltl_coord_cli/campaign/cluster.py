"""Where a campaign's runs execute: a Dask `LocalCluster` of single-threaded worker processes, or
the workers of a running `dask scheduler` (the campaign is then that cluster's client).

- `--jobs J`: a LocalCluster of J worker processes, one thread each, started for the campaign and
  stopped after it; its scheduler runs in the campaign's process, which sets its bound on worker
  deaths per task (`ALLOWED_FAILURES`);
- `--scheduler tcp://HOST:PORT` (or DASK_SCHEDULER_ADDRESS): a cluster someone operates, whose
  workers were started with the project's environment (`source scripts/env.sh; dask worker
  tcp://HOST:PORT`, see docs/campaigns.md); the bound on worker deaths is that scheduler's own
  (`distributed.scheduler.allowed-failures`, Dask's default 3). The connection waits at most
  `connect_timeout`, then at most `worker_timeout` for a first worker.

Dask's own log lines are off; the campaign reports lost workers and failed runs itself.
"""

from __future__ import annotations

import importlib.util
import logging
import re
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from ltl_coord_cli.errors import CliError
from ltl_coord_core.exit_codes import ExitCode

SCHEDULER_ENV = "DASK_SCHEDULER_ADDRESS"
ALLOWED_FAILURES = 3  # a task whose worker died this many times is an error (KilledWorker)
CONNECT_TIMEOUT = 20.0  # [s] wall to reach a --scheduler
WORKER_TIMEOUT = 60.0  # [s] wall for a first worker to join a --scheduler
WORKER_SETUP = "ltl_coord_cli.campaign.worker_setup"  # preloaded by the local cluster's workers
_ADDRESS = re.compile(
    r"(?P<scheme>tcp|tls)://(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(?P<port>[0-9]{1,5})"
)


def parse_scheduler(text: str, origin: str = "--scheduler") -> str:
    """The scheduler address `text` (tcp://HOST:PORT or tls://HOST:PORT); CliError (exit 2) else."""
    m = _ADDRESS.fullmatch(text.strip())
    if not m or not 0 < int(m["port"]) < 65536:
        raise CliError(f"{origin} must be a Dask scheduler address tcp://HOST:PORT, got {text!r}")
    return text.strip()


def dashboard_available() -> bool:
    """Dask's dashboard needs its optional dependency bokeh."""
    return importlib.util.find_spec("bokeh") is not None


@dataclass
class Engine:
    """The connected cluster: its client and how the campaign names it."""

    client: Any  # distributed.Client
    description: str  # "local cluster, 2 worker processes" or "scheduler tcp://..."
    scheduler: str | None  # the --scheduler address (None: a local cluster)
    jobs: int | None  # the local cluster's worker processes (None: a --scheduler)
    dashboard: str | None  # the dashboard's address when it runs

    def worker_threads(self) -> dict[str, int]:
        """Worker address -> threads, as the scheduler knows them now."""
        return dict(self.client.nthreads())


def _quiet_dask_logs() -> None:
    """Dask's log lines in this process off: the campaign says itself what happened to its runs
    and workers (a result lost with a worker and gathered again is logged there as an error)."""
    for name in ("distributed", "distributed.client", "distributed.scheduler", "distributed.nanny"):
        logging.getLogger(name).setLevel(logging.CRITICAL)


@contextmanager
def local_engine(jobs: int, processes: bool = True) -> Iterator[Engine]:
    """A LocalCluster of `jobs` single-threaded worker processes, closed on exit (with
    `processes=False`, worker threads in this process: what a test that replaces a function of
    the run needs)."""
    import dask
    from distributed import Client, LocalCluster

    _quiet_dask_logs()
    dashboard = ":0" if dashboard_available() else None
    with dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES}):
        cluster = LocalCluster(
            n_workers=jobs,
            threads_per_worker=1,
            processes=processes,
            dashboard_address=dashboard,
            silence_logs=logging.CRITICAL,
            preload=[WORKER_SETUP],
        )
    try:
        client = Client(cluster)
        try:
            link = client.dashboard_link if dashboard else None
            yield Engine(client, f"local cluster, {jobs} worker processes", None, jobs, link)
        finally:
            client.close()
    finally:
        cluster.close()


@contextmanager
def remote_engine(
    address: str, connect_timeout: float = CONNECT_TIMEOUT, worker_timeout: float = WORKER_TIMEOUT
) -> Iterator[Engine]:
    """The client of the scheduler at `address`; CliError (exit 3) when none answers in time or
    no worker joins it in time."""
    from distributed import Client

    _quiet_dask_logs()
    try:
        client = Client(address, timeout=connect_timeout)
    except (OSError, TimeoutError) as exc:
        raise CliError(
            f"--scheduler {address}: no Dask scheduler answered within {connect_timeout:g} s "
            f"({type(exc).__name__}); is `dask scheduler` running there and reachable from here?",
            code=ExitCode.FAULT,
        ) from None
    try:
        try:
            client.wait_for_workers(1, timeout=worker_timeout)
        except TimeoutError:
            raise CliError(
                f"--scheduler {address}: no worker joined the scheduler within {worker_timeout:g} s "
                "(start some with `dask worker " + address + "`, see docs/campaigns.md)",
                code=ExitCode.FAULT,
            ) from None
        services = client.scheduler_info().get("services", {})
        link = client.dashboard_link if dashboard_available() and "dashboard" in services else None
        yield Engine(client, f"scheduler {address}", address, None, link)
    finally:
        client.close()
