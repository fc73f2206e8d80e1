"""One orchestrated team run for the benchmarks: through the path of `ltl-coord run`
(`ltl_coord_cli.launch.orchestrate.run_distributed`, its progress display on stderr), with the
figures of its summary.json, the discovery time and, for lockstep, the CPU of every process per step.

Used by `bench distributed`, its tag-cost pairs (`bench.tag_cost`, one run per child process),
and the Foxglove, process, multi-host and scaling benchmarks.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

from ltl_coord_cli.bench import critical_path
from ltl_coord_cli.errors import CliError

# how the nodes send the per-step messages
MESSAGES = ("serialized", "objects")


def load(path_text: str | None):
    from ltl_coord_core.scenario import ScenarioError, default_scenario_path, load_scenario

    try:
        return load_scenario(Path(path_text) if path_text else default_scenario_path())
    except ScenarioError as exc:
        raise CliError(str(exc)) from None


def orchestration():
    """`(RunOptions, run_distributed)` of the orchestration module, or None with the reason."""
    try:
        from ltl_coord_cli.launch.options import RunOptions
        from ltl_coord_cli.launch.orchestrate import run_distributed
    except ImportError as exc:
        return None, f"orchestration API not importable: {exc}"
    return (RunOptions, run_distributed), ""


def distributed_run(
    scenario,
    duration: float | None,
    out_dir: Path,
    mode: str = "lockstep",
    rate: float = 1.0,
    on_started=None,
    step_timeout: float = 30.0,
    messages: str = "serialized",
    foxglove: tuple[str, int] | None = None,
    authenticate: bool = True,
    discovery: str = "localhost",
) -> dict:
    """One orchestrated run; figures from its summary.json plus the discovery time.

    `discovery`: how the participants find each other (`ltl_coord_cli.launch.discovery`, resolved).

    `messages`: "serialized" (the nodes' default: per-step messages as CDR bytes, `cdr_wire`) or
    "objects" (rclpy message objects; environment LTL_COORD_MESSAGES=objects in the nodes);
    `foxglove`: (host, port) of a Foxglove bridge node to start with the run (None: none);
    `authenticate`: every message signed and checked with a fresh team key (the default of `run`)."""
    if messages not in MESSAGES:
        raise CliError(f"messages must be one of {', '.join(MESSAGES)}, got {messages!r}")
    previous = os.environ.get("LTL_COORD_MESSAGES")
    os.environ["LTL_COORD_MESSAGES"] = messages
    try:
        record = _distributed_run(
            scenario,
            duration,
            out_dir,
            mode,
            rate,
            on_started,
            step_timeout,
            foxglove,
            authenticate,
            discovery,
        )
    finally:
        if previous is None:
            os.environ.pop("LTL_COORD_MESSAGES", None)
        else:
            os.environ["LTL_COORD_MESSAGES"] = previous
    record["messages"] = messages
    record["authenticated"] = authenticate
    return record


def lockstep_run_with_cpu(scenario, duration: float | None, messages: str, authenticate: bool) -> dict:
    """`distributed_run` in a temporary directory, plus `cpu_us_per_step`: the CPU of every
    process of the run (start-up included) per step [us]."""
    cpu0 = critical_path.children_cpu()
    with tempfile.TemporaryDirectory(prefix="bench-distributed-") as tmp:
        run = distributed_run(
            scenario, duration, Path(tmp) / "run", messages=messages, authenticate=authenticate
        )
    if run.get("steps"):
        run["cpu_us_per_step"] = (critical_path.children_cpu() - cpu0) / run["steps"] * 1e6
    return run


def _distributed_run(
    scenario,
    duration,
    out_dir,
    mode,
    rate,
    on_started,
    step_timeout,
    foxglove=None,
    authenticate=True,
    discovery="localhost",
) -> dict:
    api, why = orchestration()
    if api is None:
        return {"ok": False, "blocked": why}
    RunOptions, run_distributed = api
    from ltl_coord_cli.launch.team_size import startup_timeout

    marks: dict[str, float] = {}

    def started(children) -> None:
        marks["started"] = time.monotonic()
        if on_started is not None:
            on_started(children)

    options = RunOptions(
        scenario=Path(scenario.path).resolve(),
        agent_ids=tuple(a.id for a in scenario.agents),
        out_dir=out_dir,
        duration=duration,
        mode=mode,
        rate=rate,
        step_timeout=step_timeout,
        progress=True,  # as `ltl-coord run` without --quiet: the observer node and its display
        foxglove=foxglove,
        authenticate=authenticate,
        discovery=discovery,
        startup_timeout=startup_timeout(len(scenario.agents)),
    )
    t0 = time.monotonic()
    outcome = run_distributed(options, on_started=started)
    total = time.monotonic() - t0
    record = {
        "mode": mode,
        "agents": len(scenario.agents),
        "exit_code": outcome.exit_code,
        "cause": outcome.cause,
        "total_wall_s": total,
        "discovery": discovery,
    }
    if "started" in marks:
        record["discovery_s"] = marks["started"] - t0
    record.update(summary_figures(out_dir, outcome.exit_code in (0, 1)))
    return record


def summary_figures(out_dir: Path, exited_ok: bool) -> dict:
    """The figures of a finished run from its summary.json (`ok` False without one); `exited_ok`:
    the run's process ended with a run's exit code (0 or an invariant broken)."""
    try:
        summary = json.loads((out_dir / "summary.json").read_text())
    except (OSError, json.JSONDecodeError):
        return {"ok": False}
    steps, wall = summary.get("steps"), summary.get("wall_time")
    figures = {
        "ok": exited_ok and bool(steps) and bool(wall),
        "steps": steps,
        "sim_time": summary.get("sim_time"),
        "wall_s": wall,
        "invariants_ok": summary.get("ok"),
        "goals_reached": summary.get("goals_reached"),
    }
    if steps and wall:
        figures["steps_per_second"] = steps / wall
        figures["real_time_factor"] = summary["sim_time"] / wall
    return figures
