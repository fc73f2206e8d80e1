"""Where a node process's CPU goes, from its own instrumentation (no profiler).

With the environment variable ``LTL_COORD_CPU_SPLIT`` set to a directory, a node spun by
:func:`ltl_coord_ros.spinning.spin_until_done` (and the messaging floor's echo processes) times,
in the thread that runs them, every callback it runs and every ``publish`` call, and writes one
JSON report per process into that directory when it stops. Its process CPU is then split:

- ``startup``: everything before the first per-step message (imports, planning, discovery);
- ``publish``: inside ``Publisher.publish`` (rclpy -> rmw -> Fast DDS write path, on this thread);
- ``python``: inside the callbacks, less their publish calls (the project's Python: decoding,
  the session, encoding, tags);
- ``executor``: the executor's thread outside the callbacks (its wake-ups, the take of each
  message and its hand-over to Python);
- ``dds_threads``: the process's other threads (Fast DDS reception, its event thread: heartbeats,
  acknowledgements, the listener that wakes the executor);
- ``shutdown``: from the end of spinning to the report, written at interpreter exit (`atexit`):
  destroying the node, ``rclpy.try_shutdown``.

The timers cost CPU of their own (a thread-CPU read is a system call: 1.7 us each measured on the
2-core VM under load), inside the parts they time; the report estimates it (``timers_ns``: the
reads made after the first per-step message times the cost of one, measured at the report).

The parts add up to the process CPU at the report by construction; the report also holds that
total, which the benchmark compares with what the operating system counted (the interpreter's
own finalization after `atexit` is the only CPU not in a part). Thread CPU comes
from ``CLOCK_THREAD_CPUTIME_ID`` (two reads per callback and per publish). Nothing here imports
rclpy: it wraps whatever node-like object it is handed (its ``publishers``, ``subscriptions``,
``timers``, ``services`` and ``create_*`` methods).
"""

from __future__ import annotations

import atexit
import itertools
import json
import os
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ENV = "LTL_COORD_CPU_SPLIT"
FORMAT = "ltl-coord-cpu-split"
VERSION = 1
PARTS = ("startup", "publish", "python", "executor", "dds_threads", "shutdown")


@dataclass
class CpuSplit:
    """The accumulators of one process. ``per_step_topics``: the last name component of the
    topics whose first message ends the start-up (the observation, the command)."""

    per_step_topics: frozenset[str]
    thread_clock: Callable[[], int] = time.thread_time_ns  # this thread's CPU [ns]
    process_clock: Callable[[], int] = time.process_time_ns  # the process's CPU [ns]
    publish_ns: int = 0  # [ns] inside publish, after the mark
    callback_ns: int = 0  # [ns] inside callbacks (their publishes included), after the mark
    publishes: int = 0
    callbacks: int = 0
    mark: tuple[int, int] | None = None  # (process, thread) CPU [ns] at the first per-step message
    end: tuple[int, int] | None = None  # (process, thread) CPU [ns] when spinning ended

    def _now(self) -> tuple[int, int]:
        """(process CPU, this thread's CPU) [ns]."""
        return self.process_clock(), self.thread_clock()

    def _set_mark(self) -> None:
        self.mark = self._now()

    def wrap_callback(self, fn: Callable[..., Any], per_step: bool) -> Callable[..., Any]:
        clock = self.thread_clock

        def timed(*args: Any) -> Any:
            if per_step and self.mark is None:
                self._set_mark()
            if self.mark is None:
                return fn(*args)
            t0 = clock()
            try:
                return fn(*args)
            finally:
                self.callback_ns += clock() - t0
                self.callbacks += 1

        return timed

    def wrap_publish(self, fn: Callable[[Any], None]) -> Callable[[Any], None]:
        clock = self.thread_clock

        def timed(msg: Any) -> None:
            if self.mark is None:
                fn(msg)
                return
            t0 = clock()
            try:
                fn(msg)
            finally:
                self.publish_ns += clock() - t0
                self.publishes += 1

        return timed

    def ended(self) -> None:
        """Spinning ended (call it in the thread that ran the callbacks)."""
        self.end = self._now()

    def read_cost_ns(self, reads: int = 2000) -> float:
        """The CPU of one read of the thread clock [ns], timed by that clock over `reads` reads
        (between the first read and the last lie `reads` + 1 reads' worth)."""
        clock = self.thread_clock
        t0 = clock()
        for _ in range(reads):
            clock()
        return (clock() - t0) / (reads + 1)

    def report(self, name: str) -> dict[str, Any]:
        """The split [ns] as a versioned record; call it in the thread that ran the callbacks."""
        read_ns = self.read_cost_ns()
        process, thread = self._now()
        end = self.end if self.end is not None else (process, thread)
        mark = self.mark if self.mark is not None else end
        executor_thread = end[1] - mark[1]  # this thread's CPU from the mark to the end [ns]
        parts = {
            "startup": mark[0],
            "publish": self.publish_ns,
            "python": self.callback_ns - self.publish_ns,
            "executor": executor_thread - self.callback_ns,
            "dds_threads": (end[0] - mark[0]) - executor_thread,
            "shutdown": process - end[0],
        }
        return {
            "format": FORMAT,
            "version": VERSION,
            "node": name,
            "pid": os.getpid(),
            "marked": self.mark is not None,
            "parts_ns": parts,
            "process_ns": process,
            "publishes": self.publishes,
            "callbacks": self.callbacks,
            # two reads per timed callback and per timed publish
            "timers_ns": 2 * (self.publishes + self.callbacks) * read_ns,
        }


def _topic_leaf(topic: str) -> str:
    return topic.rstrip("/").rsplit("/", 1)[-1]


def instrument(node: Any, split: CpuSplit) -> None:
    """Wrap the node's publishers' ``publish``, its subscriptions', timers' and services'
    callbacks, and its ``create_*`` methods so that later entities are wrapped too."""
    for pub in list(node.publishers):
        pub.publish = split.wrap_publish(pub.publish)
    for sub in list(node.subscriptions):
        sub.callback = split.wrap_callback(sub.callback, _topic_leaf(sub.topic_name) in split.per_step_topics)
    for entity in itertools.chain(node.timers, node.services):
        entity.callback = split.wrap_callback(entity.callback, False)
    create_publisher, create_subscription = node.create_publisher, node.create_subscription
    create_timer, create_service = node.create_timer, node.create_service

    def publisher(*args: Any, **kwargs: Any) -> Any:
        pub = create_publisher(*args, **kwargs)
        pub.publish = split.wrap_publish(pub.publish)
        return pub

    def subscription(msg_type: Any, topic: str, callback: Any, *args: Any, **kwargs: Any) -> Any:
        per_step = _topic_leaf(topic) in split.per_step_topics
        return create_subscription(msg_type, topic, split.wrap_callback(callback, per_step), *args, **kwargs)

    def timer(period: float, callback: Any, *args: Any, **kwargs: Any) -> Any:
        return create_timer(period, split.wrap_callback(callback, False), *args, **kwargs)

    def service(srv_type: Any, name: str, callback: Any, *args: Any, **kwargs: Any) -> Any:
        return create_service(srv_type, name, split.wrap_callback(callback, False), *args, **kwargs)

    node.create_publisher = publisher
    node.create_subscription = subscription
    node.create_timer = timer
    node.create_service = service


def from_environment(per_step_topics: Iterable[str]) -> CpuSplit | None:
    """A split if ``LTL_COORD_CPU_SPLIT`` names a directory to report to, else None."""
    return CpuSplit(frozenset(per_step_topics)) if os.environ.get(ENV) else None


def report_at_exit(split: CpuSplit, name: str) -> None:
    """Mark the end of spinning now and write the report when the interpreter exits."""
    split.ended()
    atexit.register(write_report, split, name)


def write_report(split: CpuSplit, name: str) -> Path | None:
    """Write this process's report into the ``LTL_COORD_CPU_SPLIT`` directory (None if unset)."""
    directory = os.environ.get(ENV)
    if not directory:
        return None
    record = split.report(name)
    path = Path(directory) / f"{name.strip('/').replace('/', '.') or 'node'}-{record['pid']}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(record) + "\n")
    tmp.replace(path)
    return path


def read_reports(directory: Path) -> list[dict[str, Any]]:
    """Every report in `directory` (``ValueError`` naming a file of another format or version)."""
    out = []
    for path in sorted(directory.glob("*.json")):
        record = json.loads(path.read_text())
        if record.get("format") != FORMAT or record.get("version") != VERSION:
            raise ValueError(f"{path}: not a {FORMAT} report of version {VERSION}")
        if sorted(record.get("parts_ns", {})) != sorted(PARTS):
            raise ValueError(f"{path}: parts_ns must hold exactly {', '.join(PARTS)}")
        out.append(record)
    return out
