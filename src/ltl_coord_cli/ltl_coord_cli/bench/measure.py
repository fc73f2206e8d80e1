"""Measuring helpers shared by the benchmarks: an in-process time limit, machine facts, tables."""

from __future__ import annotations

import datetime
import os
import platform
import signal
import sys
import threading
from collections.abc import Sequence
from contextlib import contextmanager
from typing import Any


class TimeLimitExceeded(Exception):
    """The measured call ran past its time limit."""


@contextmanager
def time_limit(seconds: float):
    """Raise `TimeLimitExceeded` inside the block after `seconds` [s] (SIGALRM; main thread only).

    Off the main thread (or on a platform without SIGALRM) the block runs without a limit.
    """
    usable = hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()
    if not usable or seconds <= 0:
        yield
        return

    def _expire(signum, frame):
        raise TimeLimitExceeded(f"over {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, _expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def machine() -> dict:
    """CPU model, core count, OS and Python of this run, for the JSON record."""
    model = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {
        "cpu": model,
        "cores": os.cpu_count(),
        "os": platform.platform(),
        "python": sys.version.split()[0],
    }


def record_header(kind: str, quick: bool) -> dict[str, Any]:
    """The first keys of every benchmark's JSON record: kind, start (UTC), quick, machine, load."""
    from ltl_coord_cli.bench.processes import load

    return {
        "kind": kind,
        "started": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "quick": quick,
        "machine": machine(),
        "load_before": load(),
    }


def table(headers: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """A fixed-width text table; the first column left-aligned, the others right-aligned."""
    cells = [[str(h) for h in headers]] + [["" if c is None else str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]

    def fmt(row):
        first = row[0].ljust(widths[0])
        rest = [c.rjust(w) for c, w in zip(row[1:], widths[1:])]
        return "  ".join([first] + rest).rstrip()

    rule = "  ".join("-" * w for w in widths)
    return "\n".join([fmt(cells[0]), rule] + [fmt(r) for r in cells[1:]])
