"""`ltl-coord bench campaign`: one safety campaign on three Dask clusters, in one invocation.

The same campaign (default 200 generated runs, seed 2026, 10 s simulated each, N 2-8) through
`ltl-coord campaign` (a process per row) on: a local cluster of 1 worker process (`--jobs 1`), a
local cluster of 2 (`--jobs 2`), and a cluster on virtual hosts (`ltl_coord_cli.campaign.
virtual_cluster`: `dask scheduler` and two single-threaded `dask worker`s each on its own network
namespace, the campaign's client on a fourth; needs root, else the row says why it was left out).
Figures per row: runs per minute over the campaign's own loop (campaign.json's wall time, from the
first submission to the last journal line), the whole command's wall time (cluster start and stop
included), the ratio of runs per minute to the `--jobs 1` row's, the CPU time [s] per run of every
process of the row (client, scheduler, workers: the children's rusage, which a machine shared with
other jobs changes much less than wall time), and whether every per-run figure equals the
`--jobs 1` row's (everything but the run's wall time and the regression file's path).
Exit status 1 when a row failed or differs.

    ltl-coord bench campaign [--runs K] [--seed S] [--duration T] [--agents A-B] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ltl_coord_cli.bench import processes as procs
from ltl_coord_cli.bench.measure import record_header, table
from ltl_coord_cli.bench.messaging import write_json
from ltl_coord_cli.errors import CliError

HELP = "one campaign on --jobs 1, --jobs 2 and a 2-worker cluster on virtual hosts: runs/min, equal figures"
DEFAULT_RUNS = 200
DEFAULT_SEED = 2026
DEFAULT_DURATION = 10.0  # [s] sim per run
DEFAULT_AGENTS = "2-8"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--runs", type=int, default=DEFAULT_RUNS, metavar="K", help=f"runs (default {DEFAULT_RUNS})"
    )
    p.add_argument(
        "--seed", type=int, default=DEFAULT_SEED, metavar="S", help=f"campaign seed (default {DEFAULT_SEED})"
    )
    p.add_argument(
        "--duration",
        type=float,
        default=DEFAULT_DURATION,
        metavar="T",
        help=f"simulated time per run [s] (default {DEFAULT_DURATION:g})",
    )
    p.add_argument(
        "--agents", default=DEFAULT_AGENTS, metavar="A-B", help=f"team sizes (default {DEFAULT_AGENTS})"
    )
    p.add_argument("--out", metavar="FILE", help="also write the figures as JSON to FILE")


def _figures(campaign_dir: Path) -> list[dict]:
    from ltl_coord_cli.campaign.run import EXECUTION_FIELDS

    data = json.loads((campaign_dir / "campaign.json").read_text())
    return [{k: v for k, v in r.items() if k not in EXECUTION_FIELDS} for r in data["runs_detail"]]


def one_row(name: str, cmd: list[str], out: Path) -> dict:
    t0 = time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True, stdin=subprocess.DEVNULL)
    total = time.monotonic() - t0
    errors = [ln for ln in proc.stderr.splitlines() if "error" in ln]
    row: dict = {
        "row": name,
        "exit_code": proc.returncode,
        "total_wall_s": total,
        "cause": errors[-1] if errors else "",
    }
    report = out / "campaign.json"
    row["ok"] = proc.returncode in (0, 1) and report.exists()
    if row["ok"]:
        data = json.loads(report.read_text())
        row.update(
            campaign_wall_s=data["wall_time"],
            runs=data["totals"]["runs"],
            runs_per_minute=data["totals"]["runs"] / data["wall_time"] * 60.0,
            workers=data["jobs"],
            violating_runs=data["totals"]["violating_runs"],
            errors=data["totals"]["errors"],
        )
    return row


def _children_cpu() -> float:
    """[s] user + system time of the waited-for children so far."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _with_cpu(row: dict, cpu: float) -> dict:
    row["cpu_s"] = cpu
    if row.get("ok"):
        row["cpu_s_per_run"] = cpu / row["runs"]
    return row


def run(args: argparse.Namespace) -> int:
    from ltl_coord_cli.campaign.run import parse_agents
    from ltl_coord_cli.launch.hosts import unsupported

    if args.runs < 1:
        raise CliError(f"--runs must be at least 1, got {args.runs}")
    if args.seed < 0:
        raise CliError(f"--seed must be >= 0, got {args.seed}")
    if not (args.duration > 0 and args.duration < float("inf")):
        raise CliError(f"--duration must be a positive number of seconds, got {args.duration:g}")
    parse_agents(args.agents)
    campaign = [
        sys.executable, "-m", "ltl_coord_cli.main", "campaign", "--runs", str(args.runs), "--seed",
        str(args.seed), "--duration", repr(args.duration), "--agents", args.agents,
    ]  # fmt: skip
    record = {
        **record_header("campaign", False),
        "runs": args.runs,
        "seed": args.seed,
        "duration_s": args.duration,
        "agents": args.agents,
        "rows": [],
    }
    netns_reason = unsupported()
    with tempfile.TemporaryDirectory(prefix="bench-campaign-") as tmp:
        dirs = {}
        for jobs in (1, 2):
            name = f"local cluster, --jobs {jobs}"
            dirs[name] = Path(tmp) / f"jobs{jobs}"
            cpu0 = _children_cpu()
            row = one_row(name, [*campaign, "--jobs", str(jobs), "--out", str(dirs[name])], dirs[name])
            record["rows"].append(_with_cpu(row, _children_cpu() - cpu0))
            print(f"bench campaign: {name} done", file=sys.stderr, flush=True)
        name = "virtual hosts, scheduler + 2 workers"
        if netns_reason is None:
            from ltl_coord_cli.campaign.virtual_cluster import VirtualCluster

            dirs[name] = Path(tmp) / "netns"
            cpu0 = _children_cpu()
            with VirtualCluster(workers=2, log_dir=Path(tmp) / "cluster-logs") as vc:
                cmd = vc.client_command([*campaign, "--scheduler", vc.address, "--out", str(dirs[name])])
                row = one_row(name, cmd, dirs[name])
            record["rows"].append(_with_cpu(row, _children_cpu() - cpu0))  # the cluster's processes too
        else:
            record["rows"].append({"row": name, "ok": False, "skipped": netns_reason})
        reference = record["rows"][0]
        ref_figures = _figures(dirs[reference["row"]]) if reference["ok"] else None
        for row in record["rows"]:
            if row["ok"] and ref_figures is not None:
                row["figures_equal_jobs1"] = _figures(dirs[row["row"]]) == ref_figures
    record["load_after"] = procs.load()
    print_record(record)
    write_json(args.out, record)
    done = [r for r in record["rows"] if "skipped" not in r]
    return 0 if all(r["ok"] and r.get("figures_equal_jobs1") for r in done) else 1


def print_record(record: dict) -> None:
    print(
        f"== safety campaign on three clusters: {record['runs']} runs, seed {record['seed']}, "
        f"{record['duration_s']:g} s sim each, N {record['agents']} =="
    )
    ref = record["rows"][0]
    rows = []
    for r in record["rows"]:
        if "skipped" in r:
            rows.append([r["row"], "-", "-", "-", "-", "-", f"left out: {r['skipped']}"])
            continue
        if not r["ok"]:
            rows.append([r["row"], "-", "-", "-", "-", "-", f"FAILED (exit {r['exit_code']}): {r['cause']}"])
            continue
        ratio = f"{r['runs_per_minute'] / ref['runs_per_minute']:.2f}" if ref.get("ok") else "-"
        same = "yes" if r.get("figures_equal_jobs1") else "NO"
        if r is ref:
            same = "(reference)"
        rows.append(
            [
                r["row"],
                f"{r['runs_per_minute']:.1f}",
                f"{r['campaign_wall_s']:.1f}",
                f"{r['total_wall_s']:.1f}",
                ratio,
                f"{r['cpu_s_per_run']:.2f}",
                same,
            ]
        )
    print(
        table(
            (
                "cluster",
                "runs/min",
                "campaign wall [s]",
                "command wall [s]",
                "runs/min / jobs 1",
                "CPU [s] / run",
                "per-run figures = jobs 1",
            ),
            rows,
        )
    )
    print(
        f"(load average {record['load_before']['load_1min']} before, "
        f"{record['load_after']['load_1min']} after, {record['machine']['cores']} cores; "
        f"{record['machine']['cpu']})"
    )
