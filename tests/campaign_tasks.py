"""Run functions with planted faults for the campaign engine's tests. The local cluster's worker
processes import this module by name: tests/ is on their sys.path, inherited from pytest's."""

from __future__ import annotations

import os

from ltl_coord_cli.campaign.run import RunResult, run_one

RAISING_RUN = 1  # its task raises, every time
CRASHING_RUN = 2  # its task kills the worker process that executes it, every time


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
