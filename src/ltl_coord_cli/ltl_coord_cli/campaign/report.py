"""The campaign's report: totals over the runs, the per-run table, campaign.json (written atomically).

The report is made from the journal (`runs.jsonl`), whatever executed the runs and in how many
sessions: every run once, in index order.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from ltl_coord_cli.campaign.ros import RosCheck
from ltl_coord_cli.campaign.run import VIOLATION_KINDS, CampaignOptions, RunOutcome

REPORT_FILE = "campaign.json"


@dataclass(frozen=True)
class CampaignReport:
    options: CampaignOptions
    engine: str  # "local cluster, J worker processes" or the scheduler's address
    jobs: int  # worker threads of the cluster when the campaign (or its last session) started
    wall_time: float  # [s] of this session
    outcomes: tuple[RunOutcome, ...]  # index order
    ros: tuple[RosCheck, ...] = ()  # index order
    resumed_runs: int = 0  # runs this session took from the journal
    workers_lost: int = 0  # workers that left the cluster during this session

    @property
    def campaign_seed(self) -> int:
        return self.options.seed

    @property
    def complete(self) -> bool:
        return len(self.outcomes) == self.options.runs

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
        lo, hi = self.options.agents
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
                str(n): sum(1 for o in self.outcomes if o.n_agents == n) for n in range(lo, hi + 1)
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
            "campaign_seed": self.options.seed,
            "runs": self.options.runs,
            "duration": self.options.duration,
            "agents": list(self.options.agents),
            "ros_runs_requested": self.options.ros_runs,
            "engine": self.engine,
            "jobs": self.jobs,
            "wall_time": self.wall_time,
            "resumed_runs": self.resumed_runs,
            "workers_lost": self.workers_lost,
            "ok": not self.violating and not self.errors and not self.ros_mismatches,
            "totals": self.totals(),
            "runs_detail": [asdict(o) for o in self.outcomes],
            "ros_detail": [asdict(c) for c in self.ros],
        }


def write_report(out_dir: Path, report: CampaignReport) -> Path:
    """campaign.json in `out_dir`, atomically: a reader sees the old file or the whole new one."""
    path = Path(out_dir) / REPORT_FILE
    fd, tmp = tempfile.mkstemp(prefix=".campaign-", suffix=".json.tmp", dir=out_dir)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(json.dumps(report.to_json(), indent=1, allow_nan=False) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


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
    lo, hi = report.options.agents
    resumed = f", {report.resumed_runs} of them from an earlier session" if report.resumed_runs else ""
    lost = f", {report.workers_lost} workers lost" if report.workers_lost else ""
    lines += [
        "-" * len(head),
        f"campaign seed {report.options.seed}: {t['runs']} runs (N {lo}-{hi}, "
        f"{report.options.duration:g} s simulated each{resumed}) on {report.engine} in "
        f"{report.wall_time:.1f} s wall{lost}",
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
