"""A campaign scenario through the ROS backend, compared with its in-process run.

The task (`ros_task`, on a worker) runs the scenario in-process (the reference) and with
`ltl-coord run` (lockstep, one process per agent) in a process of its own on the worker's host,
which leases its own ROS_DOMAIN_ID there (a ROS_DOMAIN_ID in the worker's environment is not
passed on: two workers on one host would share it); it returns the reference's events and
trajectory and the ROS run's whole directory as bytes. The client (`ros_check`) writes that
directory to `<campaign dir>/ros/run-<index>/ros/` (the scenario beside it) and compares it there
with the reference: the event sequences (turn, time, agent, point, services, plan index) must be
equal and the trajectories (time, x, v, mode) bit for bit (the determinism contract); a mismatch
or a failed distributed run makes the campaign fail.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import tempfile
import time as wallclock
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from ltl_coord_cli.campaign.run import RunRecord, run_one, spec_of

ROS_SUBDIR = "ros"  # inside the campaign directory
STEP_TIMEOUT = 30.0  # [s] wall a lockstep step of a ROS run may wait for an agent
TRAJECTORY_KEYS = ("time", "x", "v", "mode")
ERROR_PREFIX = "ltl-coord run: error: "
PR_SET_PDEATHSIG = 1  # linux/prctl.h


@dataclass(frozen=True)
class RosCheck:
    """One scenario run with the ROS backend (lockstep) and compared with its in-process run."""

    index: int
    exit_code: int
    cause: str  # the orchestrator's cause ('' when the distributed run completed)
    events: int  # goal events of the in-process run
    events_equal: bool
    trajectory_equal: bool  # time, x, v and mode bit for bit
    max_position_difference: float | None  # [m]
    shrunk_steps: int  # of the in-process run
    first_difference: str
    wall_time: float  # [s] of the distributed run
    run_dir: str

    @property
    def ok(self) -> bool:
        return self.exit_code in (0, 1) and not self.cause and self.events_equal and self.trajectory_equal


@dataclass(frozen=True)
class RosRunResult:
    """What `ros_task` returns: the ROS run's exit code, cause and files, and the reference."""

    index: int
    text: str  # the scenario YAML
    exit_code: int
    cause: str
    wall_time: float  # [s]
    files: dict[str, bytes] = field(repr=False)  # the ROS run directory, relative path -> content
    reference: RunRecord = field(repr=False)


def _event_rows(events: Iterable[Any]) -> list[tuple[Any, ...]]:
    """(turn, time, agent, point, services, plan index) of GoalEvent objects or events.jsonl dicts."""
    rows = []
    for e in events:
        get: Callable[[str], Any] = e.__getitem__ if isinstance(e, dict) else partial(getattr, e)
        rows.append(
            (
                int(get("turn")),
                float(get("time")),
                int(get("agent")),
                str(get("point")),
                tuple(sorted(get("services"))),
                int(get("plan_index")),
            )
        )
    return rows


def compare_runs(
    ref_events: Iterable[Any],
    ref_traj: Mapping[str, np.ndarray],
    events: Iterable[Any],
    traj: Mapping[str, np.ndarray],
) -> tuple[bool, bool, float | None, str]:
    """(events equal, trajectories equal bit for bit on `TRAJECTORY_KEYS`, max |dx| [m] or None
    when the shapes differ, the first difference in words ('' when equal)) of two runs."""
    want, got = _event_rows(ref_events), _event_rows(events)
    diff = ""
    events_equal = got == want
    if not events_equal:
        first = next((k for k, (a, b) in enumerate(zip(got, want)) if a != b), min(len(got), len(want)))
        diff = (
            f"event {first}: ros {got[first] if first < len(got) else None}, in-process "
            f"{want[first] if first < len(want) else None}"
        )
    traj_equal = all(
        traj[k].shape == ref_traj[k].shape and np.array_equal(traj[k], ref_traj[k]) for k in TRAJECTORY_KEYS
    )
    max_dx = None
    if traj["x"].shape == ref_traj["x"].shape:
        max_dx = float(np.max(np.abs(traj["x"] - ref_traj["x"]))) if traj["x"].size else 0.0
    if not traj_equal and not diff:
        bad = [
            k
            for k in TRAJECTORY_KEYS
            if traj[k].shape != ref_traj[k].shape or not np.array_equal(traj[k], ref_traj[k])
        ]
        diff = (
            f"trajectories differ in {', '.join(bad)} (ros {traj['x'].shape[0]} rows, in-process "
            f"{ref_traj['x'].shape[0]}; max |dx| {max_dx} m)"
        )
    return events_equal, traj_equal, max_dx, diff


def _cause(code: int, stderr: str) -> str:
    """The run's failure in one line ('' when `ltl-coord run` completed, exit 0 or 1)."""
    if code in (0, 1):
        return ""
    lines = [ln.strip() for ln in stderr.splitlines() if ln.strip()]
    errors = [ln[len(ERROR_PREFIX) :] for ln in lines if ln.startswith(ERROR_PREFIX)]
    if errors:
        return errors[-1]
    return f"`ltl-coord run` exited with {code}" + (f": {lines[-1]}" if lines else "")


def _files_of(directory: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(directory)): p.read_bytes() for p in sorted(directory.rglob("*")) if p.is_file()
    }


def _child_signals() -> None:
    """In the `ltl-coord run` child: Ctrl-C handled again (a local cluster's worker ignores it, see
    `worker_setup`), and SIGTERM when the worker dies, so no run outlives its task."""
    import ctypes

    signal.signal(signal.SIGINT, signal.default_int_handler)
    ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def ros_task(
    campaign_seed: int,
    index: int,
    agents: tuple[int, int],
    duration: float,
    step_timeout: float = STEP_TIMEOUT,
) -> RosRunResult:
    """Run `index`'s scenario in-process and with the ROS backend in lockstep (on this worker)."""
    reference = run_one(campaign_seed, index, agents, duration, record=True)
    assert reference.record is not None and reference.text, "the campaign checks only runs that started"
    spec = spec_of(campaign_seed, index, agents, duration)
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    with tempfile.TemporaryDirectory(prefix=f"ltl-coord-campaign-ros-{index}-") as tmp:
        scenario = Path(tmp) / "scenario.yaml"
        scenario.write_text(reference.text, encoding="utf-8")
        out = Path(tmp) / ROS_SUBDIR
        cmd = [
            sys.executable,
            "-m",
            "ltl_coord_cli.main",
            "run",
            str(scenario),
            "--duration",
            repr(spec.duration),
            "--out",
            str(out),
            "--mode",
            "lockstep",
            "--step-timeout",
            repr(step_timeout),
            "--no-plot",
            "--no-animation",
            "--quiet",
        ]
        wall0 = wallclock.perf_counter()
        proc = subprocess.run(
            cmd,
            env=env,
            cwd=tmp,
            capture_output=True,
            text=True,
            stdin=subprocess.DEVNULL,
            preexec_fn=_child_signals,
        )
        wall = wallclock.perf_counter() - wall0
        files = _files_of(out) if out.is_dir() else {}
    return RosRunResult(
        index,
        reference.text,
        proc.returncode,
        _cause(proc.returncode, proc.stderr),
        wall,
        files,
        reference.record,
    )


def ros_check(result: RosRunResult, work_dir: Path) -> RosCheck:
    """Write `result`'s run directory under `work_dir` and compare it with its in-process run."""
    from ltl_coord_core.sim import rundir

    run_dir = Path(work_dir) / f"run-{result.index:05d}"
    out = run_dir / ROS_SUBDIR
    out.mkdir(parents=True, exist_ok=True)
    (run_dir / "scenario.yaml").write_text(result.text, encoding="utf-8")
    for name, content in result.files.items():
        target = out / name
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(content)
    ref = result.reference
    try:
        got = rundir.read_events(out)
        traj = rundir.read_trajectory(out)
    except (OSError, ValueError, KeyError) as exc:
        events_equal, traj_equal, max_dx = False, False, None
        diff = f"no run directory from the distributed run: {exc}"
    else:
        events_equal, traj_equal, max_dx, diff = compare_runs(ref.events, ref.trajectory, got, traj)
        if max_dx is not None and not math.isfinite(max_dx):  # a non-finite state in either run
            max_dx = None
    return RosCheck(
        result.index,
        result.exit_code,
        result.cause,
        len(ref.events),
        events_equal,
        traj_equal,
        max_dx,
        int(ref.summary["shrunk_steps"]),
        diff,
        result.wall_time,
        str(run_dir),
    )
