"""The campaign's client: submits every run not yet in the journal to the Dask cluster, writes each
finished run's outputs and its journal line, and makes the report from the journal.

- Runs are Dask tasks of `run.run_one` (a pure function of seed and index); the ROS comparisons
  (`ros.ros_task`) are submitted once their scenario's in-process run has come back without an
  error, ahead of the in-process runs still waiting (a higher priority: they take longest).
- At most `WINDOW_PER_THREAD` tasks per worker thread (at least `WINDOW_MIN`) are submitted at a
  time, and a finished task's result is released as soon as it is journaled, so a campaign of any
  length holds a bounded number of futures and a lost worker takes no finished result with it.
- A worker that dies mid-task has its tasks executed again on another worker by the scheduler, at
  most `cluster.ALLOWED_FAILURES` times (Dask's `allowed-failures`). Dask counts a death against
  every task the worker held, the one that killed it and any other that ran or waited beside it,
  so a task given up that way (KilledWorker) may be innocent: it is executed once more alone, with
  nothing else submitted until it is done (a fresh key: Dask's count starts again). Given up
  alone too, the run is an error outcome naming its (seed, index), not retried again; completed,
  it counts as any other run. A task that raises is an error outcome too, its traceback kept in
  `run-<index>/error.txt`. Lost workers are counted and named.
- Ctrl-C (or SIGTERM), or the scheduler lost: the tasks still out are cancelled and
  `CampaignStopped` names what the journal holds and the command that resumes the campaign.
"""

from __future__ import annotations

import datetime
import signal
import threading
import time as wallclock
import traceback
import uuid
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ltl_coord_cli.campaign import journal as journal_file
from ltl_coord_cli.campaign.cluster import Engine
from ltl_coord_cli.campaign.journal import Contents, Journal
from ltl_coord_cli.campaign.progress import Progress
from ltl_coord_cli.campaign.regressions import run_dir_of, save_regression, write_run_dir
from ltl_coord_cli.campaign.report import CampaignReport
from ltl_coord_cli.campaign.ros import ROS_SUBDIR, STEP_TIMEOUT, RosCheck, RosRunResult, ros_check, ros_task
from ltl_coord_cli.campaign.run import CampaignOptions, RunOutcome, RunResult, error_outcome, run_one, spec_of
from ltl_coord_core.exit_codes import ExitCode

TICK = 1.0  # [s] wall: the longest the client waits before it looks at the cluster again
WINDOW_PER_THREAD = 4  # tasks submitted ahead per worker thread
WINDOW_MIN = 16
NO_WORKER_TIMEOUT = 300.0  # [s] wall without any worker in the cluster before the campaign stops


class CampaignStopped(Exception):
    """The campaign stopped before its end (interrupted, scheduler lost); the runs so far are kept."""

    def __init__(self, reason: str, code: int, held: int, total: int) -> None:
        super().__init__(reason)
        self.reason = reason
        self.code = code
        self.held = held  # runs in the journal
        self.total = total


class _Lost(Exception):
    """The cluster is gone from under the campaign (the scheduler, or every worker for too long)."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


@dataclass(frozen=True)
class Task:
    kind: str  # "run" or "ros"
    index: int
    alone: bool = False  # executed with nothing else on the cluster (after a KilledWorker)


@contextmanager
def _signals_as_interrupt() -> Iterator[None]:
    """Ctrl-C (SIGINT) and SIGTERM (a batch system ending the job) raise KeyboardInterrupt while
    the block runs. SIGINT too is set here: a process started in the background of a script
    inherits it ignored, and Python then raises nothing for it (`ltl-coord run` does the same)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def _raise(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    previous = {sig: signal.signal(sig, _raise) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _deaths(exc: BaseException) -> str:
    """How often the workers executing a KilledWorker's task died: "4 times" or "repeatedly"."""
    allowed = getattr(exc, "allowed_failures", None)  # deaths tolerated: it ran allowed + 1 times
    return f"{allowed + 1} times" if isinstance(allowed, int) else "repeatedly"


def _killed_worker_message(exc: BaseException, seed: int, index: int) -> str:
    times = _deaths(exc)
    return (
        f"crashed its worker {times} running alone (Dask KilledWorker; campaign seed {seed}, "
        f"run {index}): not retried again"
    )


class _Client:
    """The campaign's side of the loop: what each finished task becomes on disk and in the journal."""

    def __init__(
        self,
        options: CampaignOptions,
        out_dir: Path,
        regression_dir: Path | None,
        journal: Journal,
        contents: Contents,
        progress: Progress,
    ) -> None:
        self.options = options
        self.out_dir = out_dir
        self.regression_dir = regression_dir
        self.journal = journal
        self.runs = dict(contents.runs)
        self.ros = dict(contents.ros)
        self.progress = progress

    def run_done(self, result: RunResult) -> RunOutcome:
        o = result.outcome
        if o.index in self.runs:  # never counted twice, whatever the cluster did
            return self.runs[o.index]
        spec = spec_of(self.options.seed, o.index, self.options.agents, self.options.duration)
        if o.violated and self.regression_dir is not None:
            o = replace(o, regression=str(save_regression(self.regression_dir, spec, o, result.text)))
        if o.violated and result.record is not None:
            write_run_dir(run_dir_of(self.out_dir, o.index), result.record)
        return self._journal_run(o)

    def run_failed(self, index: int, message: str, traceback_text: str = "") -> RunOutcome:
        if index in self.runs:
            return self.runs[index]
        spec = spec_of(self.options.seed, index, self.options.agents, self.options.duration)
        if traceback_text:
            target = run_dir_of(self.out_dir, index)
            target.mkdir(parents=True, exist_ok=True)
            (target / "error.txt").write_text(message + "\n" + traceback_text, encoding="utf-8")
            message += f" (traceback in {target / 'error.txt'})"
        return self._journal_run(error_outcome(spec, message))

    def _journal_run(self, o: RunOutcome) -> RunOutcome:
        self.journal.run(o)
        self.runs[o.index] = o
        self.progress.run_finished(o.violated, bool(o.error))
        if o.violated or o.error:
            self.progress.say(
                f"campaign: run {o.index} (campaign seed {self.options.seed}, N={o.n_agents}, scenario seed "
                f"{o.scenario_seed}): {o.error or o.first_violation}"
                + (f" -> {o.regression}" if o.regression else "")
            )
        return o

    def ros_done(self, result: RosRunResult) -> None:
        if result.index in self.ros:
            return
        self._journal_ros(ros_check(result, self.out_dir / ROS_SUBDIR))

    def ros_failed(self, index: int, message: str) -> None:
        if index in self.ros:
            return
        self._journal_ros(RosCheck(index, -1, message, 0, False, False, None, 0, "", 0.0, ""))

    def _journal_ros(self, c: RosCheck) -> None:
        self.journal.ros(c)
        self.ros[c.index] = c
        self.progress.say(
            f"campaign: ros run {c.index}: exit {c.exit_code}, "
            f"{'equal to' if c.ok else 'DIFFERS from'} the in-process run"
            + (f" ({c.cause or c.first_difference})" if not c.ok else "")
        )

    def ros_ready(self, index: int) -> bool:
        o = self.runs.get(index)
        return index < self.options.ros_runs and o is not None and not o.error and index not in self.ros


def run_campaign(
    options: CampaignOptions,
    out_dir: Path,
    regression_dir: Path | None,
    engine: Engine,
    journal: Journal,
    contents: Contents,
    progress: Progress,
    step_timeout: float = STEP_TIMEOUT,
    run_fn: Callable[..., RunResult] = run_one,
    ros_fn: Callable[..., RosRunResult] = ros_task,
) -> CampaignReport:
    """Execute every run (and ROS comparison) `contents` does not hold yet on `engine`; the report
    is made from the journal. CampaignStopped when interrupted or when the scheduler is lost."""
    from distributed import wait
    from distributed.client import FuturesCancelledError

    client = engine.client
    side = _Client(options, out_dir, regression_dir, journal, contents, progress)
    journal.session(datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"), engine.description)
    wall0 = wallclock.perf_counter()
    todo: deque[Task] = deque(Task("run", k) for k in range(options.runs) if k not in side.runs)
    ros_todo: deque[Task] = deque(Task("ros", k) for k in range(options.ros_runs) if side.ros_ready(k))
    pending: dict[Any, Task] = {}
    suspects: deque[Task] = deque()  # given up by Dask beside a dying worker: to execute alone
    seen_workers: set[str] = set()
    workers_lost = 0
    no_worker_since: float | None = None
    token = uuid.uuid4().hex[:8]
    lost_scheduler = f"lost the connection to the scheduler {engine.scheduler or '(local)'}"
    jobs = engine.jobs or sum(engine.worker_threads().values())
    args = (options.seed, options.agents, options.duration)

    def submit(task: Task) -> None:
        seed, agents, duration = args
        key = f"campaign-{task.kind}-{task.index}-{token}" + ("-alone" if task.alone else "")
        if task.kind == "run":
            future = client.submit(
                run_fn, seed, task.index, agents, duration, keep_violating=True, key=key, pure=False
            )
        else:
            future = client.submit(
                ros_fn, seed, task.index, agents, duration, step_timeout, key=key, pure=False, priority=1
            )
        pending[future] = task

    def collect(future: Any, task: Task) -> bool:
        """Journal the finished task; False when its result went with a lost worker before it
        came here (Dask executes it again: the future stays out)."""
        from distributed import KilledWorker

        if future.status == "finished":
            try:
                result = future.result()
            except Exception:  # lost meanwhile: its status says what now
                pass
            else:
                if task.kind == "run":
                    side.run_done(result)
                    if side.ros_ready(task.index):
                        ros_todo.append(Task("ros", task.index))
                else:
                    side.ros_done(result)
                return True
        if future.status != "error":
            return False
        exc = future.exception()
        if isinstance(exc, KilledWorker) and not task.alone:
            suspects.append(replace(task, alone=True))
            name = f"{'ros run' if task.kind == 'ros' else 'run'} {task.index}"
            progress.say(
                f"campaign: {name} (campaign seed {options.seed}) was on a worker that died "
                f"{_deaths(exc)}: executing it alone to tell whether it is the cause"
            )
            return True
        if isinstance(exc, KilledWorker):
            message = _killed_worker_message(exc, options.seed, task.index)
            trace = ""
        else:
            message = f"the task raised {type(exc).__name__}: {exc}"
            trace = "".join(traceback.format_tb(future.traceback()))
        if task.kind == "run":
            side.run_failed(task.index, message, trace)
        else:
            side.ros_failed(task.index, message)
        return True

    def threads() -> dict[str, int]:
        try:
            return engine.worker_threads()
        except OSError:  # distributed's CommClosedError among them
            raise _Lost(lost_scheduler) from None

    def look_at_cluster() -> None:
        nonlocal workers_lost, no_worker_since
        now_workers = set(threads())
        for address in sorted(seen_workers - now_workers):
            workers_lost += 1
            progress.say(
                f"campaign: worker {address} left the cluster ({workers_lost} lost so far); "
                "the runs it was executing execute again elsewhere"
            )
        seen_workers.clear()
        seen_workers.update(now_workers)
        progress.workers = len(now_workers)
        if now_workers:
            no_worker_since = None
        elif no_worker_since is None:
            no_worker_since = wallclock.monotonic()
        elif wallclock.monotonic() - no_worker_since > NO_WORKER_TIMEOUT:
            raise _Lost(f"no worker in the cluster for {NO_WORKER_TIMEOUT:g} s")

    def stopped(reason: str, code: int) -> CampaignStopped:
        if pending:
            try:
                client.cancel(list(pending), force=True)
            except Exception:  # the scheduler may be gone: nothing left to cancel there
                pass
            pending.clear()
        # counted from the file once closed (what an interrupt left in its buffer is written then),
        # not from the table: an interrupt can fall between a run's line and its table entry
        journal.close()
        return CampaignStopped(reason, code, journal_file.held_runs(journal.path), options.runs)

    try:
        with _signals_as_interrupt():
            look_at_cluster()
            progress.tick(force=True)
            while todo or ros_todo or pending or suspects:
                if suspects or any(t.alone for t in pending.values()):
                    if suspects and not pending:  # the others drained: the next suspect alone
                        submit(suspects.popleft())
                else:
                    window = max(WINDOW_MIN, WINDOW_PER_THREAD * sum(threads().values()))
                    while ros_todo and len(pending) < window:
                        submit(ros_todo.popleft())
                    while todo and len(pending) < window:
                        submit(todo.popleft())
                try:
                    done, _ = wait(list(pending), timeout=TICK, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    done = set()
                except FuturesCancelledError:
                    raise _Lost(lost_scheduler) from None
                for future in done:
                    if future.status == "cancelled":
                        raise _Lost(lost_scheduler)
                    if collect(future, pending[future]):
                        del pending[future]
                        future.release()
                look_at_cluster()
                progress.tick()
    except KeyboardInterrupt:
        raise stopped("interrupted", ExitCode.INTERRUPTED) from None
    except _Lost as lost:
        raise stopped(lost.reason, ExitCode.FAULT) from None
    progress.close()
    held = journal_file.read(journal.path)
    return CampaignReport(
        options,
        engine.description,
        jobs,
        wallclock.perf_counter() - wall0,
        tuple(held.runs[k] for k in sorted(held.runs)),
        tuple(held.ros[k] for k in sorted(held.ros)),
        resumed_runs=len(contents.runs),
        workers_lost=workers_lost,
    )
