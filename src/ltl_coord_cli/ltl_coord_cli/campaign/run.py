"""One run of a campaign: a pure function of (campaign seed, run index) and the campaign's options.

Run k of a campaign with seed S draws its team size N in [agents_lo, agents_hi] and its scenario
seed from `numpy.random.SeedSequence([S, k])` (so any run can be replayed alone from (S, k)),
generates the scenario with `ltl_coord_core.scenario_gen` (simulation.duration set to the
campaign's duration) and runs it with `ltl_coord_core.sim.inprocess.run_inprocess`. The outcome
holds, per run, collisions, connectivity breaks, non-finite states/inputs, hybrid violations, goals
reached, the smallest clearance, the largest initial-edge ratio and the adaptive sample-and-hold
figures (`ltl_coord_core.control.sample_time`: shrunk steps, holds shorter than T, saturated holds,
the shortest hold).

`run_one` writes nothing: it returns the outcome, the scenario's YAML and, when asked (a violating
run to keep, or the reference of a ROS comparison), the run's events, trajectory and summary, so a
worker on another machine needs no file system shared with the campaign's client. A run that
cannot even start (generation or planning failure) is an error outcome, never a violation.
"""

from __future__ import annotations

import math
import re
import time as wallclock
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ltl_coord_cli.errors import CliError

VIOLATION_KINDS = ("collisions", "connectivity_breaks", "non_finite", "hybrid_violations")


def parse_agents(text: str) -> tuple[int, int]:
    """The team-size range of `--agents`: a number N or a range A-B, 2 <= A <= B."""
    m = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", text)
    if not m:
        raise CliError(f"--agents must be a number or a range A-B (e.g. 2-8), got {text!r}")
    lo = int(m.group(1))
    hi = int(m.group(2)) if m.group(2) is not None else lo
    if lo < 2 or hi < lo:
        raise CliError(f"--agents range must satisfy 2 <= A <= B, got {text!r}")
    return lo, hi


@dataclass(frozen=True)
class CampaignOptions:
    """What a campaign's runs depend on: the same options give the same runs, figure for figure."""

    seed: int
    runs: int
    duration: float  # [s] simulated per run
    agents: tuple[int, int]  # team size range, inclusive
    ros_runs: int = 0  # the first ros_runs scenarios also run with the ROS backend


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


# Figures that depend on where and when a run executed, not on (seed, index): left out when two
# executions of a campaign are compared.
EXECUTION_FIELDS = ("wall_time", "regression")


@dataclass(frozen=True)
class RunRecord:
    """A run's events (events.jsonl rows), trajectory (trajectory.npz arrays) and summary."""

    events: list[dict[str, Any]]
    trajectory: dict[str, np.ndarray]
    summary: dict[str, Any]


@dataclass(frozen=True)
class RunResult:
    """What a worker returns for one run: the outcome, the scenario YAML ('' when generation
    failed) and, when asked for, the run's record."""

    outcome: RunOutcome
    text: str
    record: RunRecord | None = field(default=None, repr=False)


def spec_of(campaign_seed: int, index: int, agents: tuple[int, int], duration: float) -> RunSpec:
    """Run `index` of the campaign, derived only from (campaign_seed, index)."""
    lo, hi = agents
    rng = np.random.default_rng(np.random.SeedSequence([campaign_seed, index]))
    n = int(rng.integers(lo, hi + 1))
    return RunSpec(campaign_seed, index, n, int(rng.integers(0, 2**31 - 1)), duration)


def run_specs(campaign_seed: int, runs: int, agents: tuple[int, int], duration: float) -> list[RunSpec]:
    """The campaign's runs, each derived only from (campaign_seed, index)."""
    return [spec_of(campaign_seed, k, agents, duration) for k in range(runs)]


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


def error_outcome(spec: RunSpec, message: str, wall: float = 0.0) -> RunOutcome:
    """The outcome of a run that produced no figures (it could not start, or its task failed)."""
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


def simulate(scenario, duration: float):
    """The in-process run of one campaign scenario (a seam the tests can replace)."""
    from ltl_coord_core.sim.inprocess import run_inprocess

    return run_inprocess(scenario, duration=duration)


def run_one(
    campaign_seed: int,
    index: int,
    agents: tuple[int, int],
    duration: float,
    keep_violating: bool = False,
    record: bool = False,
) -> RunResult:
    """Generate and run run `index` of campaign `campaign_seed`.

    The result carries the run's record when `record` is set, or when `keep_violating` is set and
    the run broke an invariant (its run directory is then written by the client for diagnosis)."""
    from ltl_coord_core.ltl.errors import LtlSyntaxError
    from ltl_coord_core.ltl.planner import NoPlanError, PlanInputError
    from ltl_coord_core.scenario import ScenarioError, parse_scenario
    from ltl_coord_core.scenario_gen import GenerationError

    spec = spec_of(campaign_seed, index, agents, duration)
    wall0 = wallclock.perf_counter()
    try:
        text = scenario_text(spec)
        scenario = parse_scenario(text)
        result = simulate(scenario, spec.duration)
    except (GenerationError, ScenarioError, NoPlanError, PlanInputError, LtlSyntaxError) as exc:
        return RunResult(
            error_outcome(spec, f"{type(exc).__name__}: {exc}", wallclock.perf_counter() - wall0), ""
        )
    outcome = _summary_outcome(
        spec,
        scenario.name,
        result.summary,
        result.ok,
        result.message or (result.summary["stop_reason"] or ""),
        wallclock.perf_counter() - wall0,
    )
    kept = None
    if record or (keep_violating and outcome.violated):
        kept = RunRecord(
            [e.to_json() for e in result.events],
            {k: np.asarray(v) for k, v in result.trajectory.items()},
            dict(result.summary),
        )
    return RunResult(outcome, text, kept)
