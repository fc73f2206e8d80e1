"""`ltl-coord campaign`: randomized safety campaign over generated scenarios (in-process backend).

Generates RUNS random valid scenarios (N in the --agents range, derived per run from --seed), runs
each with the in-process backend on --jobs worker processes and reports per run and in total:
collisions, connectivity breaks, non-finite values, hybrid violations, goals reached, the smallest
clearance and the largest initial-edge ratio, and the adaptive sample-and-hold figures (shrunk
steps, holds shorter than T, the shortest hold). A violating scenario is saved as a regression
scenario (default regressions/ inside the campaign directory). --ros-runs M also runs the first M
scenarios with the ROS backend (lockstep, one process per agent) and compares each with its
in-process run, event for event and the trajectory bit for bit. Writes campaign.json into --out.
Exit status 0 when every run kept every invariant (and every ROS run equals its in-process run),
1 on any violation, failed run or mismatch, 2 for bad input.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from datetime import UTC, datetime
from pathlib import Path

from ltl_coord_cli.errors import CliError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "campaign",
        help="randomized safety campaign over generated scenarios",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--runs", type=int, required=True, metavar="K", help="number of runs")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="campaign seed (default 0)")
    p.add_argument(
        "--duration", type=float, default=30.0, metavar="T", help="simulated time per run [s] (default 30)"
    )
    p.add_argument(
        "--agents",
        default="2-8",
        metavar="A-B",
        help="team size range, inclusive, or one number (default 2-8)",
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        help="campaign directory: campaign.json and the run directories of violating "
        "runs (default runs/campaign-<timestamp>-s<seed>/)",
    )
    p.add_argument("--jobs", type=int, default=2, metavar="J", help="worker processes (default 2)")
    p.add_argument(
        "--regressions", metavar="DIR", help="where violating scenarios are saved (default OUT/regressions/)"
    )
    p.add_argument(
        "--ros-runs",
        type=int,
        default=0,
        metavar="M",
        help="also run the first M scenarios with the ROS backend in lockstep and compare "
        "them with their in-process runs (default 0)",
    )
    p.add_argument("--json", action="store_true", help="print the JSON report instead of the table")
    p.set_defaults(func=run)


def parse_agents(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", text)
    if not m:
        raise CliError(f"--agents must be a number or a range A-B (e.g. 2-8), got {text!r}")
    lo = int(m.group(1))
    hi = int(m.group(2)) if m.group(2) is not None else lo
    if lo < 2 or hi < lo:
        raise CliError(f"--agents range must satisfy 2 <= A <= B, got {text!r}")
    return lo, hi


def run(args: argparse.Namespace) -> int:
    from ltl_coord_cli import campaign

    if args.runs < 1:
        raise CliError(f"--runs must be at least 1, got {args.runs}")
    if args.seed < 0:
        raise CliError(f"--seed must be >= 0, got {args.seed}")
    if args.jobs < 1:
        raise CliError(f"--jobs must be at least 1, got {args.jobs}")
    if not 0 <= args.ros_runs <= args.runs:
        raise CliError(f"--ros-runs must be between 0 and --runs ({args.runs}), got {args.ros_runs}")
    if not (math.isfinite(args.duration) and args.duration > 0):
        raise CliError(f"--duration must be a positive number of seconds, got {args.duration:g}")
    agents = parse_agents(args.agents)
    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    out_dir = Path(args.out) if args.out else Path("runs") / f"campaign-{stamp}-s{args.seed}"
    regressions = Path(args.regressions) if args.regressions else out_dir / campaign.REGRESSION_SUBDIR

    done = [0]

    def progress(o) -> None:
        done[0] += 1
        if o.violated or o.error:
            print(
                f"campaign: run {o.index} (N={o.n_agents}, seed {o.scenario_seed}): "
                f"{o.error or o.first_violation}",
                file=sys.stderr,
                flush=True,
            )
        if done[0] % 25 == 0 or done[0] == args.runs:
            print(f"campaign: {done[0]} / {args.runs} runs done", file=sys.stderr, flush=True)

    def ros_progress(c) -> None:
        print(
            f"campaign: ros run {c.index}: exit {c.exit_code}, "
            f"{'equal to' if c.ok else 'DIFFERS from'} the in-process run"
            + (f" ({c.cause or c.first_difference})" if not c.ok else ""),
            file=sys.stderr,
            flush=True,
        )

    report = campaign.run_campaign(
        args.seed,
        args.runs,
        args.duration,
        agents,
        args.jobs,
        regressions,
        out_dir,
        progress,
        ros_runs=args.ros_runs,
        on_ros=ros_progress,
    )
    data = report.to_json()
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "campaign.json").write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    if args.json:
        print(json.dumps(data, indent=1))
    else:
        print(campaign.format_table(report))
        print(f"report: {out_dir / 'campaign.json'}")
    if report.violating or report.errors or report.ros_mismatches:
        saved = ", ".join(o.regression for o in report.violating if o.regression)
        raise CliError(
            f"{len(report.violating)} violating run(s), {len(report.errors)} failed "
            f"run(s), {len(report.ros_mismatches)} ROS run(s) differing from in-process"
            + (f"; regression scenarios: {saved}" if saved else ""),
            code=1,
        )
    return 0
