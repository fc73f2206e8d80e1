"""The CPU split of a benchmark's processes (`ltl_coord_ros.cpu_split`), per step and per role.

`reporting()` points the processes started inside it at a fresh directory (the environment
variable the nodes and the floor's echo processes read); `summarize()` turns their reports into
microseconds per step for the simulator and the mean agent, plus the sum over all processes that
the benchmark compares with what the operating system counted for the same processes.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ltl_coord_cli.bench.measure import table
from ltl_coord_ros import cpu_split

# the rows of the printed table, in order: (part, what it holds)
PER_STEP = ("publish", "python", "executor", "dds_threads")
LABELS = {
    "publish": "publish path (inside publish calls)",
    "python": "the project's Python (callbacks less their publishes)",
    "executor": "take and executor wake-ups (its thread outside callbacks)",
    "dds_threads": "Fast DDS threads (reception, events, listeners)",
}


@contextmanager
def reporting() -> Iterator[Path]:
    """A fresh report directory in ``LTL_COORD_CPU_SPLIT`` for the processes started inside."""
    previous = os.environ.get(cpu_split.ENV)
    with tempfile.TemporaryDirectory(prefix="cpu-split-") as tmp:
        os.environ[cpu_split.ENV] = tmp
        try:
            yield Path(tmp)
        finally:
            if previous is None:
                os.environ.pop(cpu_split.ENV, None)
            else:
                os.environ[cpu_split.ENV] = previous


def summarize(directory: Path, steps: int) -> dict | None:
    """Per step [us]: each part for the simulator and the mean agent; the start-up [ms] of all
    processes; the sum of every part of every process [us/step]. None without reports."""
    reports = cpu_split.read_reports(directory)
    if not reports or steps <= 0:
        return None
    sims = [r for r in reports if not r["node"].startswith("/agent_")]
    agents = [r for r in reports if r["node"].startswith("/agent_")]

    def mean_part(group: list[dict], part: str) -> float | None:
        if not group:
            return None
        return sum(r["parts_ns"][part] for r in group) / len(group) / steps / 1e3

    out: dict = {
        "steps": steps,
        "processes": len(reports),
        "simulator_us": {p: mean_part(sims, p) for p in PER_STEP},
        "agent_us": {p: mean_part(agents, p) for p in PER_STEP},
        "agents": len(agents),
        "startup_ms": sum(r["parts_ns"]["startup"] for r in reports) / 1e6,
        "shutdown_ms": sum(r["parts_ns"]["shutdown"] for r in reports) / 1e6,
        "parts_total_us": sum(sum(r["parts_ns"].values()) for r in reports) / steps / 1e3,
        "publishes_per_step": sum(r["publishes"] for r in reports) / steps,
        "callbacks_per_step": sum(r["callbacks"] for r in reports) / steps,
        "timers_us": sum(r["timers_ns"] for r in reports) / steps / 1e3,
    }
    out["simulator_us"]["total"] = _total(out["simulator_us"])
    out["agent_us"]["total"] = _total(out["agent_us"])
    return out


def _total(parts: dict) -> float | None:
    values = [parts[p] for p in PER_STEP]
    return None if any(v is None for v in values) else sum(values)


def split_table(columns: list[tuple[str, dict]]) -> str:
    """One column per measured process role (the run's simulator, its mean agent, the same of
    each floor): the parts [us/step] (start-up excluded), then their total."""

    def cell(v: float | None) -> str:
        return "-" if v is None else f"{v:.0f}"

    rows = [[LABELS[p], *(cell(c[p]) for _, c in columns)] for p in PER_STEP]
    rows.append(["total [us/step]", *(cell(c["total"]) for _, c in columns)])
    return table(("CPU per step [us]", *(name for name, _ in columns)), rows)
