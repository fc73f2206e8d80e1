"""What the campaign's client keeps of a violating run: the regression scenario and the run directory.

A run that breaks an invariant is kept: its YAML (with a header naming campaign seed, run index,
N, scenario seed and the first violation) goes to the regression directory (`regressions/` in the
campaign directory by default; `tests/data/regressions/` holds the kept ones, which
`tests/test_campaign.py` replays), and its events, trajectory and summary to
`<campaign dir>/run-<index>/` for diagnosis. Both are written from what the run's task returned,
so the worker that ran it needs no access to the campaign directory.
"""

from __future__ import annotations

from pathlib import Path

from ltl_coord_cli.campaign.run import RunOutcome, RunRecord, RunSpec

REGRESSION_SUBDIR = "regressions"  # inside the campaign directory, unless --regressions names one


def regression_name(spec: RunSpec) -> str:
    return f"campaign-s{spec.campaign_seed}-r{spec.index}-n{spec.n_agents}-g{spec.scenario_seed}.yaml"


def save_regression(directory: Path, spec: RunSpec, outcome: RunOutcome, text: str) -> Path:
    """Write the violating scenario with a header naming its seeds and the violation."""
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / regression_name(spec)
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


def run_dir_of(campaign_dir: Path, index: int) -> Path:
    return Path(campaign_dir) / f"run-{index:05d}"


def write_run_dir(target: Path, record: RunRecord) -> Path:
    """events.jsonl, trajectory.npz and summary.json of a run, as `ltl-coord check` reads them."""
    from ltl_coord_core.sim import rundir

    target.mkdir(parents=True, exist_ok=True)
    rundir.write_trajectory(target, record.trajectory)
    rundir.write_events(target, record.events)
    rundir.write_summary(target, record.summary)
    return target
