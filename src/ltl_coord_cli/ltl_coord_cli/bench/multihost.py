"""`ltl-coord bench multihost`: the lockstep run on virtual hosts at several packet losses, beside
the same run on one host, in one invocation.

Every row is the lockstep run of the scenario (default the paper's, 100 s; the issue's figure is
`--duration 400`) through `ltl-coord run` (a process per row): first on one host (`local`:
Fast DDS over shared memory), then with `--hosts netns` (each node on its own network namespace
with a private /dev/shm, UDP over a bridge) at each `--loss` (default 0, 5, 20 %: nftables drops
that share of the UDP datagrams on every host's link, each direction). Figures: wall time
[s], steps/s, the ratio of wall time to the one-host run, and whether events.jsonl and the
trajectory equal the one-host run's (lockstep: reliable QoS retransmits what the links lose).
Needs root for the namespaces (one line and exit 2 otherwise).

`--mode realtime` (at `--rate`, default 1, not calibrated: the rows are the measurement) runs the
same rows in realtime: the per-step traffic is best-effort (nothing is resent), so the figures are
what the team did under the losses: the real-time factor, per agent the observations lost on the
link and the commands that came late (`answers_by_agent` of the summary), the share lost beside
its binomial expectation (1 - (1 - p)^4: an observation and its command each cross two lossy
links), missing and expired commands, slow-downs, collisions, connectivity breaks and hybrid
violations, the largest kappa divergence [turns] and the longest stretch without an active agent
[steps].

    ltl-coord bench multihost [SCENARIO] [--duration S] [--loss P ...] [--static-peers]
                              [--mode lockstep|realtime] [--rate X] [--out FILE]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ltl_coord_cli.bench import processes as procs
from ltl_coord_cli.bench.measure import record_header, table
from ltl_coord_cli.bench.messaging import write_json
from ltl_coord_cli.bench.team_run import load, summary_figures
from ltl_coord_cli.errors import CliError

HELP = "lockstep run on virtual hosts (netns, UDP) at 0/5/20 %% packet loss vs. one host: wall, steps/s"
DEFAULT_DURATION = 100.0  # [s] sim
DEFAULT_LOSSES = (0.0, 5.0, 20.0)  # [%]
TRAJECTORY_KEYS = ("x", "v", "u", "a_hat", "mode", "kappa", "plan_index")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?", help="scenario YAML (default: the paper scenario)")
    p.add_argument(
        "--duration",
        type=float,
        default=DEFAULT_DURATION,
        metavar="S",
        help=f"simulated time [s] of each run (default {DEFAULT_DURATION:g})",
    )
    p.add_argument(
        "--loss",
        type=float,
        action="append",
        metavar="P",
        help="packet loss [%%] of a netns row, repeatable (default 0, 5, 20)",
    )
    p.add_argument(
        "--static-peers", action="store_true", help="netns rows: unicast discovery (ROS_STATIC_PEERS)"
    )
    p.add_argument(
        "--step-timeout",
        type=float,
        default=60.0,
        metavar="S",
        help="wall time one lockstep step may wait for an agent (default 60 s: losses stall steps)",
    )
    p.add_argument(
        "--mode",
        choices=("lockstep", "realtime"),
        default="lockstep",
        help="lockstep (default: equality with the one-host run) or realtime (what the losses did)",
    )
    p.add_argument(
        "--rate",
        type=float,
        default=1.0,
        metavar="X",
        help="realtime: sim seconds per wall second (default 1)",
    )
    p.add_argument("--out", metavar="FILE", help="also write the figures as JSON to FILE")


def _same_run(out: Path, reference: Path) -> bool:
    from ltl_coord_core.sim import rundir

    if rundir.read_events(out) != rundir.read_events(reference):
        return False
    traj, ref = rundir.read_trajectory(out), rundir.read_trajectory(reference)
    return all(np.array_equal(traj[k], ref[k], equal_nan=True) for k in TRAJECTORY_KEYS)  # u: NaN at the end


def one_run(
    scenario,
    duration: float,
    out_dir: Path,
    hosts: str,
    loss: float,
    static_peers: bool,
    step_timeout: float,
    rate: float | None = None,
) -> dict:
    """One `ltl-coord run` in a process of its own: in a process that had already run a local
    team, the netns run's observer discovered no node (observed; Fast DDS keeps state per process)."""
    cmd = [
        sys.executable,
        "-m",
        "ltl_coord_cli.main",
        "run",
        str(Path(scenario.path).resolve()),
        "--duration",
        str(duration),
        "--out",
        str(out_dir),
        "--no-plot",
        "--quiet",
        "--step-timeout",
        str(step_timeout),
        "--hosts",
        hosts,
    ]
    if hosts == "netns":
        cmd += ["--loss", str(loss)] + (["--static-peers"] if static_peers else [])
    if rate is not None:
        cmd += ["--mode", "realtime", "--rate", str(rate), "--force-rate"]
    t0 = time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    errors = [ln for ln in proc.stderr.splitlines() if "error" in ln]
    record = {
        "hosts": hosts,
        "loss_percent": loss,
        "exit_code": proc.returncode,
        "cause": errors[-1] if errors else "",
        "total_wall_s": time.monotonic() - t0,
    }
    record.update(summary_figures(out_dir, proc.returncode in (0, 1)))
    if rate is not None and record["ok"]:
        record.update(realtime_figures(out_dir))
    elif proc.returncode != 0:
        record["ok"] = False
    return record


def realtime_figures(out_dir: Path) -> dict:
    """A realtime row's figures from its summary.json: what the team did under the losses."""
    import json

    s = json.loads((out_dir / "summary.json").read_text())
    answers = s.get("answers_by_agent") or {}
    served = sum(a["on_time"] + a["late"] + a["lost"] + a["skipped"] + a["open"] for a in answers.values())
    return {
        "lost_by_agent": {a: c["lost"] for a, c in answers.items()},
        "late_by_agent": {a: c["late"] for a, c in answers.items()},
        "lost_samples": s["lost_samples"],
        "lost_observations": s["lost_observations"],
        "lost_commands": s["lost_commands"],
        "observations_served": served,
        "slowdowns": s["slowdowns"],
        "late_commands": s["late_commands"],
        "missing_commands": s["missing_commands"],
        "expired_commands": s["expired_commands"],
        "collisions": len(s["collisions"]),
        "connectivity_breaks": len(s["connectivity_breaks"]),
        "hybrid_violations": len(s["hybrid_violations"]),
        "kappa_divergence": s["kappa_divergence"],
        "longest_no_active_steps": s["longest_no_active_steps"],
        "min_clearance_m": s["min_clearance"],
        "rate_final": s["rate_final"],
    }


def run(args: argparse.Namespace) -> int:
    from ltl_coord_cli.launch.hosts import check_support

    losses = tuple(args.loss) if args.loss else DEFAULT_LOSSES
    if not (np.isfinite(args.duration) and args.duration > 0):
        raise CliError(f"--duration must be a positive number of seconds, got {args.duration:g}")
    for p in losses:
        if not (np.isfinite(p) and 0 <= p < 100):
            raise CliError(f"--loss must be a percentage in [0, 100), got {p:g}")
    check_support(need_nft=any(p > 0 for p in losses))
    if not (np.isfinite(args.rate) and args.rate > 0):
        raise CliError(f"--rate must be a positive number, got {args.rate:g}")
    rate = args.rate if args.mode == "realtime" else None
    scenario = load(args.scenario)
    record = {
        **record_header("multihost", False),
        "scenario": scenario.name,
        "duration_s": args.duration,
        "static_peers": args.static_peers,
        "mode": args.mode,
        "rate": rate,
        "rows": [],
    }
    with tempfile.TemporaryDirectory(prefix="bench-multihost-") as tmp:
        reference = Path(tmp) / "local"
        record["rows"].append(
            one_run(scenario, args.duration, reference, "local", 0.0, False, args.step_timeout, rate)
        )
        for i, loss in enumerate(losses):
            out = Path(tmp) / f"netns{i}"
            row = one_run(
                scenario, args.duration, out, "netns", loss, args.static_peers, args.step_timeout, rate
            )
            if rate is None and row.get("ok") and record["rows"][0].get("ok"):
                row["same_as_local"] = _same_run(out, reference)
            record["rows"].append(row)
    record["load_after"] = procs.load()
    if rate is None:
        print_record(record)
    else:
        print_realtime_record(record)
    write_json(args.out, record)
    if rate is not None:
        return 0 if all(r.get("ok") and r.get("invariants_ok") for r in record["rows"]) else 1
    return 0 if all(r.get("ok") and r.get("same_as_local", True) for r in record["rows"]) else 1


def print_record(record: dict) -> None:
    print(
        f"== lockstep run across virtual hosts: {record['scenario']}, {record['duration_s']:g} s sim"
        + (", static peers" if record["static_peers"] else "")
        + " =="
    )
    local = record["rows"][0]
    rows = []
    for r in record["rows"]:
        where = "one host (shm)" if r["hosts"] == "local" else f"netns, loss {r['loss_percent']:g} %"
        if not r.get("ok"):
            rows.append(
                [where, "-", "-", "-", f"FAILED (exit {r['exit_code']}): {r.get('cause') or 'no summary'}"]
            )
            continue
        ratio = f"{r['wall_s'] / local['wall_s']:.2f}" if local.get("ok") else "-"
        same = {True: "yes", False: "NO", None: "(reference)"}[r.get("same_as_local")]
        rows.append([where, f"{r['wall_s']:.1f}", f"{r['steps_per_second']:.0f}", ratio, same])
    print(table(("hosts", "wall [s]", "steps/s", "wall / one host", "events + trajectory = one host"), rows))
    print(
        f"(load average {record['load_before']['load_1min']} before, "
        f"{record['load_after']['load_1min']} after, "
        f"{record['machine']['cores']} cores)"
    )


def expected_lost_share(loss_percent: float) -> float:
    """[1] the share of observations lost (it or its command) when each host link drops
    `loss_percent` % of the datagrams in each direction, independently: an observation crosses the
    simulator's output and its agent's input, the command the agent's output and the simulator's
    input, so it is answered with probability (1 - p)^4."""
    p = loss_percent / 100.0
    return 1.0 - (1.0 - p) ** 4


def expected_lost_split(loss_percent: float) -> tuple[float, float]:
    """[1] of `expected_lost_share`: the observation lost, q = 1 - (1 - p)^2, and its command lost
    after the observation arrived, (1 - q) q."""
    p = loss_percent / 100.0
    q = 1.0 - (1.0 - p) ** 2
    return q, (1.0 - q) * q


def print_realtime_record(record: dict) -> None:
    print(
        f"== realtime run across virtual hosts: {record['scenario']}, {record['duration_s']:g} s sim "
        f"at rate {record['rate']:g}" + (", static peers" if record["static_peers"] else "") + " =="
    )
    rows = []
    for r in record["rows"]:
        where = "one host (shm)" if r["hosts"] == "local" else f"netns, loss {r['loss_percent']:g} %"
        if not r.get("ok"):
            rows.append(
                [where] + ["-"] * 11 + [f"FAILED (exit {r['exit_code']}): {r.get('cause') or 'no summary'}"]
            )
            continue
        violations = f"{r['collisions']}/{r['connectivity_breaks']}/{r['hybrid_violations']}"
        per_agent = " ".join(f"{a}:{n}/{r['late_by_agent'][a]}" for a, n in r["lost_by_agent"].items())
        served = r["observations_served"]
        share = (
            f"{r['lost_samples'] / served:.1%} ({r['lost_observations'] / served:.1%} + "
            f"{r['lost_commands'] / served:.1%})"
            if served
            else "-"
        )
        q_obs, q_cmd = expected_lost_split(r["loss_percent"])
        rows.append(
            [
                where,
                f"{r['real_time_factor']:.2f}",
                per_agent,
                share,
                f"{expected_lost_share(r['loss_percent']):.1%} ({q_obs:.1%} + {q_cmd:.1%})",
                str(r["late_commands"]),
                str(r["missing_commands"]),
                str(r["expired_commands"]),
                str(r["slowdowns"]),
                violations,
                f"{r['kappa_divergence']}",
                str(r["longest_no_active_steps"]),
                "ok" if r["invariants_ok"] else "INVARIANT BROKEN",
            ]
        )
    print(
        table(
            (
                "hosts",
                "real-time factor",
                "lost/late per agent",
                "lost (obs + cmd)",
                "binomial (obs + cmd)",
                "late",
                "missing",
                "expired",
                "slow-downs",
                "collisions/breaks/hybrid",
                "max kappa divergence",
                "longest no active [steps]",
                "run",
            ),
            rows,
        )
    )
    print(
        f"(load average {record['load_before']['load_1min']} before, "
        f"{record['load_after']['load_1min']} after, "
        f"{record['machine']['cores']} cores)"
    )
