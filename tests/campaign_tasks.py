"""Run functions with planted faults for the campaign engine's tests. The local cluster's worker
processes import this module by name: tests/ is on their sys.path, inherited from pytest's."""

from __future__ import annotations

import os
import time
from pathlib import Path

from ltl_coord_cli.campaign.run import RunResult, run_one

RAISING_RUN = 1  # its task raises, every time
CRASHING_RUN = 2  # its task kills the worker process that executes it, every time
STRUCK_RUN = 0  # its task kills its worker its first STRUCK_DEATHS times (`struck_then_fine`)
STRUCK_DEATHS = 4  # Dask's allowed failures + 1: given up, as a task beside a crashing one can be
COUNTER_DIR = "LTL_COORD_TEST_COUNTER_DIR"  # where `struck_then_fine` counts its executions


def crash_or_raise(
    campaign_seed: int,
    index: int,
    agents: tuple[int, int],
    duration: float,
    keep_violating: bool = False,
    record: bool = False,
) -> RunResult:
    if index == CRASHING_RUN:
        os._exit(17)
    if index == RAISING_RUN:
        raise RuntimeError(f"planted failure of run {index}")
    return run_one(campaign_seed, index, agents, duration, keep_violating, record)


def struck_then_fine(
    campaign_seed: int,
    index: int,
    agents: tuple[int, int],
    duration: float,
    keep_violating: bool = False,
    record: bool = False,
) -> RunResult:
    """Run STRUCK_RUN's first STRUCK_DEATHS executions kill their worker (what Dask does to an
    innocent task that waited on a worker another task killed, that many times); then it runs.
    Its executions are counted in files under $LTL_COORD_TEST_COUNTER_DIR (every worker process
    of the local cluster sees them)."""
    if index == STRUCK_RUN:
        counter = Path(os.environ[COUNTER_DIR])
        with open(counter / f"run-{index}-{os.getpid()}-{time.monotonic_ns()}", "x"):
            pass
        if len(list(counter.iterdir())) <= STRUCK_DEATHS:
            os._exit(17)
    return run_one(campaign_seed, index, agents, duration, keep_violating, record)
