"""Randomized safety campaign: many random valid scenarios, each run with the in-process backend.

Run k of a campaign with seed S draws its team size N in [agents_lo, agents_hi] and its scenario
seed from `numpy.random.SeedSequence([S, k])` (so any run can be replayed alone from (S, k)),
generates the scenario with `ltl_coord_agent.scenario_gen` (simulation.duration set to the
campaign's duration) and runs it with `ltl_coord_sim.inprocess.run_inprocess`. Per run and in
total it reports collisions, connectivity breaks, non-finite states/inputs, hybrid violations,
goals reached, the smallest clearance and the largest initial-edge ratio seen.

A run that breaks an invariant is kept: its YAML (with a header naming campaign seed, run index,
N, scenario seed and the first violation) is written to the regression directory
(`tests/data/regressions/` by default), which `tests/test_campaign.py` replays. A run that cannot
even start (generation or planning failure) is an error: reported, never a regression scenario.
"""

from __future__ import annotations

import math
import multiprocessing
import time as wallclock
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_REGRESSION_DIR = REPO_ROOT / "tests" / "data" / "regressions"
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
    from ltl_coord_agent.scenario_gen import GeneratorOptions, generate_scenario

    text, _ = generate_scenario(spec.n_agents, spec.scenario_seed,
                                GeneratorOptions(duration=spec.duration))
    return text


def _summary_outcome(spec: RunSpec, name: str, summary: dict[str, Any], ok: bool,
                     first: str, wall: float) -> RunOutcome:
    def num(key: str) -> float | None:
        value = summary.get(key)
        return float(value) if isinstance(value, (int, float)) and math.isfinite(value) else None

    return RunOutcome(
        index=spec.index, n_agents=spec.n_agents, scenario_seed=spec.scenario_seed,
        scenario_name=name, ok=ok, error="",
        collisions=len(summary.get("collisions") or ()),
        connectivity_breaks=len(summary.get("connectivity_breaks") or ()),
        non_finite=len(summary.get("non_finite") or ()),
        hybrid_violations=len(summary.get("hybrid_violations") or ()),
        goals_reached=int(summary.get("goals_reached") or 0),
        min_clearance=num("min_clearance"), min_clearance_pair=summary.get("min_clearance_pair"),
        min_clearance_time=num("min_clearance_time"),
        max_edge_ratio=num("max_edge_ratio"), max_edge_ratio_edge=summary.get("max_edge_ratio_edge"),
        max_edge_ratio_time=num("max_edge_ratio_time"),
        sim_time=float(summary.get("sim_time") or 0.0), wall_time=wall, first_violation=first)


def _error_outcome(spec: RunSpec, message: str, wall: float) -> RunOutcome:
    return RunOutcome(
        index=spec.index, n_agents=spec.n_agents, scenario_seed=spec.scenario_seed,
        scenario_name=f"generated-n{spec.n_agents}-s{spec.scenario_seed}", ok=False, error=message,
        collisions=0, connectivity_breaks=0, non_finite=0, hybrid_violations=0, goals_reached=0,
        min_clearance=None, min_clearance_pair=None, min_clearance_time=None,
        max_edge_ratio=None, max_edge_ratio_edge=None, max_edge_ratio_time=None,
        sim_time=0.0, wall_time=wall, first_violation="")


def simulate(scenario, duration: float, out_dir: Path | None):
    """The in-process run of one campaign scenario (a seam the tests can replace)."""
    from ltl_coord_sim.inprocess import run_inprocess

    return run_inprocess(scenario, duration=duration, out_dir=out_dir)


def run_one(spec: RunSpec, keep_dir: str | None = None) -> tuple[RunOutcome, str]:
    """Generate and run `spec`; returns the outcome and the scenario YAML text.

    With `keep_dir`, a violating run's run directory (events, trajectory, summary) is written to
    `keep_dir/run-<index>/` for diagnosis; fine runs write nothing.
    """
    from ltl_coord_agent.ltl.errors import LtlSyntaxError
    from ltl_coord_agent.ltl.planner import NoPlanError, PlanInputError
    from ltl_coord_agent.scenario import ScenarioError, parse_scenario
    from ltl_coord_agent.scenario_gen import GenerationError
    from ltl_coord_sim import rundir

    wall0 = wallclock.perf_counter()
    try:
        text = scenario_text(spec)
        scenario = parse_scenario(text)
        result = simulate(scenario, spec.duration, None)
    except (GenerationError, ScenarioError, NoPlanError, PlanInputError, LtlSyntaxError) as exc:
        return _error_outcome(spec, f"{type(exc).__name__}: {exc}",
                              wallclock.perf_counter() - wall0), ""
    outcome = _summary_outcome(spec, scenario.name, result.summary, result.ok,
                               result.message or (result.summary.get("stop_reason") or ""),
                               wallclock.perf_counter() - wall0)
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
    path = directory / (f"campaign-s{spec.campaign_seed}-r{spec.index}-n{spec.n_agents}"
                        f"-g{spec.scenario_seed}.yaml")
    header = (f"# Regression scenario kept by `ltl-coord campaign` (campaign seed "
              f"{spec.campaign_seed}, run {spec.index}, n_agents {spec.n_agents}, scenario seed "
              f"{spec.scenario_seed}, duration {spec.duration:g} s).\n"
              f"# First violation: {outcome.first_violation or 'see counts'}; collisions "
              f"{outcome.collisions}, connectivity breaks {outcome.connectivity_breaks}, non-finite "
              f"{outcome.non_finite}, hybrid {outcome.hybrid_violations}.\n")
    path.write_text(header + text, encoding="utf-8")
    return path


@dataclass(frozen=True)
class CampaignReport:
    campaign_seed: int
    runs: int
    duration: float  # [s] simulated per run
    agents: tuple[int, int]
    jobs: int
    wall_time: float  # [s]
    outcomes: tuple[RunOutcome, ...]

    @property
    def violating(self) -> list[RunOutcome]:
        return [o for o in self.outcomes if o.violated]

    @property
    def errors(self) -> list[RunOutcome]:
        return [o for o in self.outcomes if o.error]

    def totals(self) -> dict[str, Any]:
        fine = [o for o in self.outcomes if not o.error]
        clear = [o for o in fine if o.min_clearance is not None]
        ratio = [o for o in fine if o.max_edge_ratio is not None]
        worst_c = min(clear, key=lambda o: o.min_clearance) if clear else None
        worst_r = max(ratio, key=lambda o: o.max_edge_ratio) if ratio else None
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
            "agents_histogram": {str(n): sum(1 for o in self.outcomes if o.n_agents == n)
                                 for n in range(self.agents[0], self.agents[1] + 1)},
        }

    def to_json(self) -> dict[str, Any]:
        return {
            "campaign_seed": self.campaign_seed,
            "runs": self.runs,
            "duration": self.duration,
            "agents": list(self.agents),
            "jobs": self.jobs,
            "wall_time": self.wall_time,
            "ok": not self.violating and not self.errors,
            "totals": self.totals(),
            "runs_detail": [asdict(o) for o in self.outcomes],
        }


def run_campaign(campaign_seed: int, runs: int, duration: float, agents: tuple[int, int] = (2, 8),
                 jobs: int = 2, regression_dir: Path | None = DEFAULT_REGRESSION_DIR,
                 keep_dir: Path | None = None,
                 on_outcome: Callable[[RunOutcome], None] | None = None) -> CampaignReport:
    """Run the campaign; violating scenarios go to `regression_dir` (None: not saved)."""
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
    return CampaignReport(campaign_seed, runs, duration, agents, max(1, jobs),
                          wallclock.perf_counter() - wall0, tuple(outcomes))


def _fmt(value: float | None, digits: int) -> str:
    return f"{value:.{digits}f}" if value is not None else "n/a"


def format_table(report: CampaignReport) -> str:
    """Per-run rows, then the totals."""
    head = (f"{'run':>5} {'N':>2} {'scen.seed':>10} {'coll':>4} {'conn':>4} {'nan':>3} {'hyb':>3} "
            f"{'goals':>5} {'min clr [m]':>11} {'max ratio':>9} {'wall [s]':>8}  note")
    lines = [head, "-" * len(head)]
    for o in report.outcomes:
        note = o.error or o.first_violation or ""
        if o.regression:
            note += f" -> {o.regression}"
        lines.append(f"{o.index:>5} {o.n_agents:>2} {o.scenario_seed:>10} {o.collisions:>4} "
                     f"{o.connectivity_breaks:>4} {o.non_finite:>3} {o.hybrid_violations:>3} "
                     f"{o.goals_reached:>5} {_fmt(o.min_clearance, 4):>11} "
                     f"{_fmt(o.max_edge_ratio, 4):>9} {o.wall_time:>8.2f}  {note}")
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
    ]
    return "\n".join(lines)
