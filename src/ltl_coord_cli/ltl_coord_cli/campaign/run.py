"""Randomized safety campaign: many random valid scenarios, each run with the in-process backend.

Run k of a campaign with seed S draws its team size N in [agents_lo, agents_hi] and its scenario
seed from `numpy.random.SeedSequence([S, k])` (so any run can be replayed alone from (S, k)),
generates the scenario with `ltl_coord_core.scenario_gen` (simulation.duration set to the
campaign's duration) and runs it with `ltl_coord_core.sim.inprocess.run_inprocess`. Per run and in
total it reports collisions, connectivity breaks, non-finite states/inputs, hybrid violations,
goals reached, the smallest clearance and the largest initial-edge ratio seen.

The first `ros_runs` scenarios are also run with the ROS backend (`ltl_coord_cli.orchestrate.
run_distributed`, lockstep, the scenario written to `<out>/ros/run-<index>/scenario.yaml`) and
compared with their in-process run: the event sequences (turn, time, agent, point, services, plan
index) must be equal and the trajectories (time, x, v, mode) bit for bit (the determinism
contract); a mismatch or a failed distributed run makes the campaign fail.

Per run it also reports the adaptive sample-and-hold figures (`ltl_coord_core.control.sample_time`):
shrunk steps, holds shorter than T, saturated holds and the shortest hold.

A run that breaks an invariant is kept: its YAML (with a header naming campaign seed, run index,
N, scenario seed and the first violation) is written to the regression directory
(`regressions/` in the campaign directory by default; `tests/data/regressions/` holds the kept
ones, which `tests/test_campaign.py` replays). A run that cannot even start (generation or
planning failure) is an error: reported, never a regression scenario.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import time as wallclock
from collections.abc import Callable, Iterable, Mapping
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

REGRESSION_SUBDIR = "regressions"  # inside the campaign directory, unless --regressions names one
VIOLATION_KINDS = ("collisions", "connectivity_breaks", "non_finite", "hybrid_violations")


@dataclass(frozen=True)
class RunSpec:
    """What run `index` of campaign `campaign_seed` simulates."""

    campaign_seed: int
    index: int
    n_agents: int
    scenario_seed: int
    duration: float  # [s]


@dataclass(frozen=True)
class RunOutcome:
    """JSON-ready figures of one run (`error` non-empty when the run could not start)."""

    index: int
    n_agents: int
    scenario_seed: int
    scenario_name: str
    ok: bool
    error: str
    collisions: int
    connectivity_breaks: int
    non_finite: int
    hybrid_violations: int
    goals_reached: int
    min_clearance: float | None  # [m]
    min_clearance_pair: list[int] | None
    min_clearance_time: float | None  # [s]
    max_edge_ratio: float | None  # [1]
    max_edge_ratio_edge: list[int] | None
    max_edge_ratio_time: float | None  # [s]
    sim_time: float  # [s]
    wall_time: float  # [s]
    first_violation: str
    regression: str | None = None  # path of the saved regression scenario
    steps: int = 0  # exchanges (samples) of the run
    shrunk_steps: int = 0  # holds the adaptive rule shortened
    short_holds: int = 0  # holds shorter than T (the regrowth included)
    saturated_holds: int = 0  # holds T / 2^J that did not satisfy the rule
    min_hold: float | None = None  # [s]

    @property
    def violated(self) -> bool:
        return not self.error and (not self.ok or any(getattr(self, k) for k in VIOLATION_KINDS))


def run_specs(campaign_seed: int, runs: int, agents: tuple[int, int], duration: float) -> list[RunSpec]:
    """The campaign's runs, each derived only from (campaign_seed, index)."""
    lo, hi = agents
    specs = []
    for k in range(runs):
        rng = np.random.default_rng(np.random.SeedSequence([campaign_seed, k]))
        n = int(rng.integers(lo, hi + 1))
        specs.append(RunSpec(campaign_seed, k, n, int(rng.integers(0, 2**31 - 1)), duration))
    return specs


def scenario_text(spec: RunSpec) -> str:
    """The generated YAML of `spec` (deterministic)."""
    from ltl_coord_core.scenario_gen import GeneratorOptions, generate_scenario

    text, _ = generate_scenario(spec.n_agents, spec.scenario_seed, GeneratorOptions(duration=spec.duration))
    return text


def _summary_outcome(
    spec: RunSpec, name: str, summary: Mapping[str, Any], ok: bool, first: str, wall: float
) -> RunOutcome:
    """The outcome row of a run's summary (`ltl_coord_core.runformat.Summary`: every key present)."""

    def num(key: str) -> float | None:
        value = summary[key]
        return float(value) if isinstance(value, (int, float)) and math.isfinite(value) else None

    return RunOutcome(
        index=spec.index,
        n_agents=spec.n_agents,
        scenario_seed=spec.scenario_seed,
        scenario_name=name,
        ok=ok,
        error="",
        collisions=len(summary["collisions"]),
        connectivity_breaks=len(summary["connectivity_breaks"]),
        non_finite=len(summary["non_finite"]),
        hybrid_violations=len(summary["hybrid_violations"]),
        goals_reached=int(summary["goals_reached"]),
        min_clearance=num("min_clearance"),
        min_clearance_pair=summary["min_clearance_pair"],
        min_clearance_time=num("min_clearance_time"),
        max_edge_ratio=num("max_edge_ratio"),
        max_edge_ratio_edge=summary["max_edge_ratio_edge"],
        max_edge_ratio_time=num("max_edge_ratio_time"),
        sim_time=float(summary["sim_time"]),
        wall_time=wall,
        first_violation=first,
        steps=int(summary["steps"]),
        shrunk_steps=int(summary["shrunk_steps"]),
        short_holds=int(summary["short_holds"]),
        saturated_holds=int(summary["saturated_holds"]),
        min_hold=num("min_hold"),
    )


def _error_outcome(spec: RunSpec, message: str, wall: float) -> RunOutcome:
    return RunOutcome(
        index=spec.index,
        n_agents=spec.n_agents,
        scenario_seed=spec.scenario_seed,
        scenario_name=f"generated-n{spec.n_agents}-s{spec.scenario_seed}",
        ok=False,
        error=message,
        collisions=0,
        connectivity_breaks=0,
        non_finite=0,
        hybrid_violations=0,
        goals_reached=0,
        min_clearance=None,
        min_clearance_pair=None,
        min_clearance_time=None,
        max_edge_ratio=None,
        max_edge_ratio_edge=None,
        max_edge_ratio_time=None,
        sim_time=0.0,
        wall_time=wall,
        first_violation="",
    )


def simulate(scenario, duration: float, out_dir: Path | None):
    """The in-process run of one campaign scenario (a seam the tests can replace)."""
    from ltl_coord_core.sim.inprocess import run_inprocess

    return run_inprocess(scenario, duration=duration, out_dir=out_dir)


def run_one(spec: RunSpec, keep_dir: str | None = None) -> tuple[RunOutcome, str]:
    """Generate and run `spec`; returns the outcome and the scenario YAML text.

    With `keep_dir`, a violating run's run directory (events, trajectory, summary) is written to
    `keep_dir/run-<index>/` for diagnosis; fine runs write nothing.
    """
    from ltl_coord_core.ltl.errors import LtlSyntaxError
    from ltl_coord_core.ltl.planner import NoPlanError, PlanInputError
    from ltl_coord_core.scenario import ScenarioError, parse_scenario
    from ltl_coord_core.scenario_gen import GenerationError
    from ltl_coord_core.sim import rundir

    wall0 = wallclock.perf_counter()
    try:
        text = scenario_text(spec)
        scenario = parse_scenario(text)
        result = simulate(scenario, spec.duration, None)
    except (GenerationError, ScenarioError, NoPlanError, PlanInputError, LtlSyntaxError) as exc:
        return _error_outcome(spec, f"{type(exc).__name__}: {exc}", wallclock.perf_counter() - wall0), ""
    outcome = _summary_outcome(
        spec,
        scenario.name,
        result.summary,
        result.ok,
        result.message or (result.summary["stop_reason"] or ""),
        wallclock.perf_counter() - wall0,
    )
    if outcome.violated and keep_dir is not None:
        target = Path(keep_dir) / f"run-{spec.index:05d}"
        rundir.write_trajectory(target, result.trajectory)
        rundir.write_events(target, [e.to_json() for e in result.events])
        rundir.write_summary(target, result.summary)
    return outcome, text


def _run_one_packed(packed: tuple[RunSpec, str | None]) -> tuple[RunOutcome, str]:
    return run_one(*packed)


def save_regression(directory: Path, spec: RunSpec, outcome: RunOutcome, text: str) -> Path:
    """Write the violating scenario with a header naming its seeds and the violation."""
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / (
        f"campaign-s{spec.campaign_seed}-r{spec.index}-n{spec.n_agents}-g{spec.scenario_seed}.yaml"
    )
    header = (
        f"# Regression scenario kept by `ltl-coord campaign` (campaign seed "
        f"{spec.campaign_seed}, run {spec.index}, n_agents {spec.n_agents}, scenario seed "
        f"{spec.scenario_seed}, duration {spec.duration:g} s).\n"
        f"# First violation: {outcome.first_violation or 'see counts'}; collisions "
        f"{outcome.collisions}, connectivity breaks {outcome.connectivity_breaks}, non-finite "
        f"{outcome.non_finite}, hybrid {outcome.hybrid_violations}.\n"
    )
    path.write_text(header + text, encoding="utf-8")
    return path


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


TRAJECTORY_KEYS = ("time", "x", "v", "mode")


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


def ros_check(spec: RunSpec, text: str, work_dir: Path, step_timeout: float = 30.0) -> RosCheck:
    """Run `spec`'s scenario in-process and with the ROS backend in lockstep; compare them."""
    from ltl_coord_cli.orchestrate import RunOptions, run_distributed
    from ltl_coord_core.scenario import load_scenario
    from ltl_coord_core.sim import rundir
    from ltl_coord_core.sim.inprocess import run_inprocess

    run_dir = Path(work_dir) / f"run-{spec.index:05d}"
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / "scenario.yaml"
    path.write_text(text, encoding="utf-8")
    scenario = load_scenario(path)
    reference = run_inprocess(scenario, duration=spec.duration)
    options = RunOptions(
        scenario=path.resolve(),
        agent_ids=tuple(a.id for a in scenario.agents),
        out_dir=(run_dir / "ros").resolve(),
        duration=spec.duration,
        mode="lockstep",
        step_timeout=step_timeout,
        progress=False,
    )
    wall0 = wallclock.perf_counter()
    with open(os.devnull, "w", encoding="utf-8") as quiet:
        outcome = run_distributed(options, stream=quiet)
    wall = wallclock.perf_counter() - wall0
    try:
        got = rundir.read_events(options.out_dir)
        traj = rundir.read_trajectory(options.out_dir)
    except (OSError, ValueError, KeyError) as exc:
        events_equal, traj_equal, max_dx = False, False, None
        diff = f"no run directory from the distributed run: {exc}"
    else:
        events_equal, traj_equal, max_dx, diff = compare_runs(
            reference.events, reference.trajectory, got, traj
        )
    return RosCheck(
        spec.index,
        outcome.exit_code,
        outcome.cause,
        len(reference.events),
        events_equal,
        traj_equal,
        max_dx,
        int(reference.summary["shrunk_steps"]),
        diff,
        wall,
        str(run_dir),
    )


@dataclass(frozen=True)
class CampaignReport:
    campaign_seed: int
    runs: int
    duration: float  # [s] simulated per run
    agents: tuple[int, int]
    jobs: int
    wall_time: float  # [s]
    outcomes: tuple[RunOutcome, ...]
    ros: tuple[RosCheck, ...] = ()

    @property
    def violating(self) -> list[RunOutcome]:
        return [o for o in self.outcomes if o.violated]

    @property
    def ros_mismatches(self) -> list[RosCheck]:
        return [c for c in self.ros if not c.ok]

    @property
    def errors(self) -> list[RunOutcome]:
        return [o for o in self.outcomes if o.error]

    def totals(self) -> dict[str, Any]:
        fine = [o for o in self.outcomes if not o.error]
        clear = [o for o in fine if o.min_clearance is not None]
        ratio = [o for o in fine if o.max_edge_ratio is not None]
        worst_c = min(clear, key=lambda o: o.min_clearance or 0.0) if clear else None
        worst_r = max(ratio, key=lambda o: o.max_edge_ratio or 0.0) if ratio else None
        return {
            "runs": len(self.outcomes),
            "violating_runs": len(self.violating),
            "errors": len(self.errors),
            **{k: sum(getattr(o, k) for o in fine) for k in VIOLATION_KINDS},
            "goals_reached": sum(o.goals_reached for o in fine),
            "sim_time": sum(o.sim_time for o in fine),
            "min_clearance": worst_c.min_clearance if worst_c else None,
            "min_clearance_run": worst_c.index if worst_c else None,
            "max_edge_ratio": worst_r.max_edge_ratio if worst_r else None,
            "max_edge_ratio_run": worst_r.index if worst_r else None,
            "agents_histogram": {
                str(n): sum(1 for o in self.outcomes if o.n_agents == n)
                for n in range(self.agents[0], self.agents[1] + 1)
            },
            "steps": sum(o.steps for o in fine),
            "shrunk_steps": sum(o.shrunk_steps for o in fine),
            "short_holds": sum(o.short_holds for o in fine),
            "saturated_holds": sum(o.saturated_holds for o in fine),
            "runs_with_shrunk_steps": sum(1 for o in fine if o.shrunk_steps),
            "max_shrunk_steps": max((o.shrunk_steps for o in fine), default=0),
            "min_hold": min((o.min_hold for o in fine if o.min_hold is not None), default=None),
            "ros_runs": len(self.ros),
            "ros_mismatches": len(self.ros_mismatches),
        }

    def to_json(self) -> dict[str, Any]:
        return {
            "campaign_seed": self.campaign_seed,
            "runs": self.runs,
            "duration": self.duration,
            "agents": list(self.agents),
            "jobs": self.jobs,
            "wall_time": self.wall_time,
            "ok": not self.violating and not self.errors and not self.ros_mismatches,
            "totals": self.totals(),
            "runs_detail": [asdict(o) for o in self.outcomes],
            "ros_detail": [asdict(c) for c in self.ros],
        }


def run_campaign(
    campaign_seed: int,
    runs: int,
    duration: float,
    agents: tuple[int, int] = (2, 8),
    jobs: int = 2,
    regression_dir: Path | None = None,
    keep_dir: Path | None = None,
    on_outcome: Callable[[RunOutcome], None] | None = None,
    ros_runs: int = 0,
    on_ros: Callable[[RosCheck], None] | None = None,
) -> CampaignReport:
    """Run the campaign; violating scenarios go to `regression_dir` (None: not saved). The first
    `ros_runs` scenarios are then also run with the ROS backend (`ros_check`, in `keep_dir/ros`)."""
    specs = run_specs(campaign_seed, runs, agents, duration)
    by_index = {s.index: s for s in specs}
    keep = str(keep_dir) if keep_dir is not None else None
    wall0 = wallclock.perf_counter()
    outcomes: list[RunOutcome] = []

    def collect(results: Iterable[tuple[RunOutcome, str]]) -> None:
        for outcome, text in results:
            if outcome.violated and regression_dir is not None:
                path = save_regression(Path(regression_dir), by_index[outcome.index], outcome, text)
                outcome = RunOutcome(**{**asdict(outcome), "regression": str(path)})
            outcomes.append(outcome)
            if on_outcome is not None:
                on_outcome(outcome)

    packed = [(s, keep) for s in specs]
    if jobs <= 1:
        collect(_run_one_packed(p) for p in packed)
    else:
        ctx = multiprocessing.get_context("fork")
        with ctx.Pool(processes=jobs, maxtasksperchild=50) as pool:
            collect(pool.imap_unordered(_run_one_packed, packed, chunksize=1))
    outcomes.sort(key=lambda o: o.index)
    checks: list[RosCheck] = []
    if ros_runs > 0:
        work = Path(keep_dir if keep_dir is not None else "runs") / "ros"
        for o in outcomes[:ros_runs]:
            if o.error:
                continue
            check = ros_check(by_index[o.index], scenario_text(by_index[o.index]), work)
            checks.append(check)
            if on_ros is not None:
                on_ros(check)
    return CampaignReport(
        campaign_seed,
        runs,
        duration,
        agents,
        max(1, jobs),
        wallclock.perf_counter() - wall0,
        tuple(outcomes),
        tuple(checks),
    )


def _fmt(value: float | None, digits: int) -> str:
    return f"{value:.{digits}f}" if value is not None else "n/a"


def format_table(report: CampaignReport) -> str:
    """Per-run rows, then the totals."""
    head = (
        f"{'run':>5} {'N':>2} {'scen.seed':>10} {'coll':>4} {'conn':>4} {'nan':>3} {'hyb':>3} "
        f"{'goals':>5} {'min clr [m]':>11} {'max ratio':>9} {'wall [s]':>8}  note"
    )
    lines = [head, "-" * len(head)]
    for o in report.outcomes:
        note = o.error or o.first_violation or ""
        if o.regression:
            note += f" -> {o.regression}"
        lines.append(
            f"{o.index:>5} {o.n_agents:>2} {o.scenario_seed:>10} {o.collisions:>4} "
            f"{o.connectivity_breaks:>4} {o.non_finite:>3} {o.hybrid_violations:>3} "
            f"{o.goals_reached:>5} {_fmt(o.min_clearance, 4):>11} "
            f"{_fmt(o.max_edge_ratio, 4):>9} {o.wall_time:>8.2f}  {note}"
        )
    t = report.totals()
    lines += [
        "-" * len(head),
        f"campaign seed {report.campaign_seed}: {t['runs']} runs (N {report.agents[0]}-"
        f"{report.agents[1]}, {report.duration:g} s simulated each, {report.jobs} jobs) in "
        f"{report.wall_time:.1f} s wall",
        f"violating runs {t['violating_runs']}, errors {t['errors']}; collisions {t['collisions']}, "
        f"connectivity breaks {t['connectivity_breaks']}, non-finite {t['non_finite']}, hybrid "
        f"{t['hybrid_violations']}; goals reached {t['goals_reached']}",
        f"smallest clearance {_fmt(t['min_clearance'], 5)} m (run {t['min_clearance_run']}), "
        f"largest edge ratio {_fmt(t['max_edge_ratio'], 5)} (run {t['max_edge_ratio_run']})",
        f"adaptive hold: {t['shrunk_steps']} shrunk of {t['steps']} steps in "
        f"{t['runs_with_shrunk_steps']} runs (at most {t['max_shrunk_steps']} in one), "
        f"{t['short_holds']} holds < T, {t['saturated_holds']} saturated, shortest "
        f"{_fmt(t['min_hold'] * 1e3 if t['min_hold'] is not None else None, 4)} ms",
    ]
    for c in report.ros:
        lines.append(
            f"ros run {c.index}: exit {c.exit_code}, {c.events} events "
            f"{'equal' if c.events_equal else 'DIFFER'}, trajectory "
            f"{'bit-identical' if c.trajectory_equal else 'DIFFERS'}, {c.shrunk_steps} shrunk "
            f"steps, {c.wall_time:.1f} s wall"
            + (f"; {c.cause}" if c.cause else "")
            + (f"; {c.first_difference}" if c.first_difference else "")
        )
    return "\n".join(lines)
