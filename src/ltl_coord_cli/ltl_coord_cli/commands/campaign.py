"""`ltl-coord campaign`: randomized safety campaign over generated scenarios (in-process backend).

Generates RUNS random valid scenarios (N in the --agents range, derived per run from --seed), runs
each with the in-process backend on a Dask cluster and reports per run and in total: collisions,
connectivity breaks, non-finite values, hybrid violations, goals reached, the smallest clearance
and the largest initial-edge ratio, and the adaptive sample-and-hold figures (shrunk steps, holds
shorter than T, the shortest hold). The cluster is a local one of --jobs single-threaded worker
processes, or the workers of a running scheduler (--scheduler tcp://HOST:PORT, or
DASK_SCHEDULER_ADDRESS; see docs/campaigns.md). A violating scenario is saved as a regression
scenario (default regressions/ inside the campaign directory). --ros-runs M also runs the first M
scenarios with the ROS backend (lockstep, one process per agent, on a worker) and compares each
with its in-process run, event for event and the trajectory bit for bit.

Every finished run is one line of OUT/runs.jsonl; an interrupted campaign (Ctrl-C, a lost
scheduler) continues with --resume OUT, which skips the runs held there. campaign.json is written
at the end. Exit status 0 when every run kept every invariant (and every ROS run equals its
in-process run), 1 on any violation, failed run or mismatch, 2 for bad input, 3 when the cluster
failed (no scheduler, no worker, the scheduler lost), 130 when interrupted.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from datetime import UTC, datetime
from pathlib import Path

from ltl_coord_cli.campaign.run import parse_agents
from ltl_coord_cli.errors import CliError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "campaign",
        help="randomized safety campaign over generated scenarios",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--runs", type=int, metavar="K", help="number of runs (required unless --resume)")
    p.add_argument("--seed", type=int, metavar="S", help="campaign seed (default 0)")
    p.add_argument("--duration", type=float, metavar="T", help="simulated time per run [s] (default 30)")
    p.add_argument("--agents", metavar="A-B", help="team size range, inclusive, or one number (default 2-8)")
    p.add_argument(
        "--out",
        metavar="DIR",
        help="campaign directory: runs.jsonl, campaign.json and the run directories of violating "
        "runs (default runs/campaign-<timestamp>-s<seed>/)",
    )
    p.add_argument(
        "--resume",
        metavar="DIR",
        help="continue the interrupted campaign in DIR with its options (an option given again "
        "must equal the campaign's); the runs DIR/runs.jsonl holds are not run again",
    )
    p.add_argument(
        "--jobs", type=int, metavar="J", help="worker processes of a local Dask cluster (default 2)"
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on the workers of this Dask scheduler, tcp://HOST:PORT (default: "
        "$DASK_SCHEDULER_ADDRESS if set, else a local cluster of --jobs processes)",
    )
    p.add_argument(
        "--connect-timeout",
        type=float,
        default=None,
        metavar="S",
        help="--scheduler: wall time to reach it, and again for a first worker (default 20 s, 60 s)",
    )
    p.add_argument(
        "--regressions", metavar="DIR", help="where violating scenarios are saved (default OUT/regressions/)"
    )
    p.add_argument(
        "--ros-runs",
        type=int,
        metavar="M",
        help="also run the first M scenarios with the ROS backend in lockstep and compare "
        "them with their in-process runs (default 0)",
    )
    p.add_argument("--json", action="store_true", help="print the JSON report instead of the table")
    p.set_defaults(func=run)


def _check_arguments(args: argparse.Namespace) -> None:
    if args.runs is not None and args.runs < 1:
        raise CliError(f"--runs must be at least 1, got {args.runs}")
    if args.seed is not None and args.seed < 0:
        raise CliError(f"--seed must be >= 0, got {args.seed}")
    if args.jobs is not None and args.jobs < 1:
        raise CliError(f"--jobs must be at least 1, got {args.jobs}")
    if args.jobs is not None and args.scheduler is not None:
        raise CliError(
            "--jobs sizes a local cluster; with --scheduler the cluster's workers run the campaign"
        )
    if args.ros_runs is not None and args.ros_runs < 0:
        raise CliError(f"--ros-runs must be between 0 and --runs, got {args.ros_runs}")
    if args.ros_runs is not None and args.runs is not None and args.ros_runs > args.runs:
        raise CliError(f"--ros-runs must be between 0 and --runs ({args.runs}), got {args.ros_runs}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise CliError(f"--duration must be a positive number of seconds, got {args.duration:g}")
    if args.connect_timeout is not None and not (
        math.isfinite(args.connect_timeout) and args.connect_timeout > 0
    ):
        raise CliError(
            f"--connect-timeout must be a positive number of seconds, got {args.connect_timeout:g}"
        )
    if args.resume is not None and args.out is not None and Path(args.out) != Path(args.resume):
        raise CliError(
            f"--out {args.out} and --resume {args.resume}: a resumed campaign stays in its directory"
        )


def run(args: argparse.Namespace) -> int:
    from ltl_coord_cli.campaign import cluster, directory, engine, report
    from ltl_coord_cli.campaign import journal as journal_file
    from ltl_coord_cli.campaign.progress import Progress

    _check_arguments(args)
    scheduler = None
    if args.scheduler is not None:
        scheduler = cluster.parse_scheduler(args.scheduler)
    elif args.jobs is None and os.environ.get(cluster.SCHEDULER_ENV, "").strip():
        scheduler = cluster.parse_scheduler(os.environ[cluster.SCHEDULER_ENV], cluster.SCHEDULER_ENV)
    jobs = None if scheduler else (args.jobs or 2)
    requested = directory.Requested(
        args.seed,
        args.runs,
        args.duration,
        parse_agents(args.agents) if args.agents is not None else None,
        args.ros_runs,
        args.regressions,
    )
    if args.resume is not None:
        out_dir = Path(args.resume)
        journal, contents = directory.resume_campaign(out_dir, requested)
    else:
        stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
        seed = args.seed if args.seed is not None else directory.DEFAULT_SEED
        out_dir = Path(args.out) if args.out else Path("runs") / f"campaign-{stamp}-s{seed}"
        journal, contents = directory.new_campaign(out_dir, requested)
    options = contents.header.options
    regressions = directory.regression_dir(out_dir, contents.header)
    resume = directory.resume_command(out_dir, scheduler, args.jobs)
    if contents.runs:
        print(
            f"campaign: resuming {out_dir}: {len(contents.runs)} of {options.runs} runs held",
            file=sys.stderr,
            flush=True,
        )
    progress = Progress(
        options.runs,
        len(contents.runs),
        sum(1 for o in contents.runs.values() if o.violated),
        sum(1 for o in contents.runs.values() if o.error),
    )
    try:
        if scheduler is None:
            assert jobs is not None
            connection = cluster.local_engine(jobs)
        else:
            timeout = args.connect_timeout
            connection = cluster.remote_engine(
                scheduler,
                timeout or cluster.CONNECT_TIMEOUT,
                timeout or cluster.WORKER_TIMEOUT,
            )
        with connection as eng:
            if eng.dashboard:
                print(f"campaign: Dask dashboard at {eng.dashboard}", file=sys.stderr, flush=True)
            result = engine.run_campaign(options, out_dir, regressions, eng, journal, contents, progress)
    except engine.CampaignStopped as stop:
        raise CliError(
            f"{stop.reason}; {stop.held} of {stop.total} runs kept in {journal.path}; resume with: {resume}",
            code=stop.code,
        ) from None
    except KeyboardInterrupt:
        journal.close()  # what the interrupt left in its buffer is on disk before it is counted
        kept = journal_file.held_runs(journal.path)
        raise CliError(
            f"interrupted; {kept} of {options.runs} runs kept in {journal.path}; resume with: {resume}",
            code=130,
        ) from None
    finally:
        journal.close()
    path = report.write_report(out_dir, result)
    data = result.to_json()
    if args.json:
        print(json.dumps(data, indent=1))
    else:
        print(report.format_table(result))
        print(f"report: {path}")
    if result.violating or result.errors or result.ros_mismatches:
        saved = ", ".join(o.regression for o in result.violating if o.regression)
        raise CliError(
            f"{len(result.violating)} violating run(s), {len(result.errors)} failed "
            f"run(s), {len(result.ros_mismatches)} ROS run(s) differing from in-process"
            + (f"; regression scenarios: {saved}" if saved else ""),
            code=1,
        )
    return 0
