"""`ltl-coord bench stalls`: random process stalls of a realtime team under gravity, with the
failsafe law and with the former zero-force rule.

One realtime run of the scenario (default the paper's, with its gravity) at rate 1 per rule, each
with the same `--stalls` stalls (`--fault stall-agent` / `stall-all`, SIGSTOP then SIGCONT) of
0.1-5 s wall at random times: random single agents, every `ALL_EVERY`-th stall all of them, one
after the other with a random gap. `--step-timeout` is above the longest stall, so every stall is
ridden out. Per rule: the exit code, the invariant violations, the smallest clearance and the
largest edge ratio over the run, the braked steps and expired commands, and the lowest rate the
overload response went to.

    ltl-coord bench stalls [SCENARIO] [--stalls N] [--seed N] [--rule both|law|zero] [--quick] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import random
import tempfile
import time
from pathlib import Path
from typing import Any

from ltl_coord_cli.bench.measure import record_header, table
from ltl_coord_cli.bench.messaging import write_json
from ltl_coord_cli.bench.team_run import load
from ltl_coord_cli.errors import CliError

HELP = "random SIGSTOP stalls of a realtime team under gravity: failsafe law against zero force"
ALL_EVERY = 10  # every this many stalls, all agents together
STALL_MIN, STALL_MAX = 0.1, 5.0  # [s] wall
GAP_MIN, GAP_MAX = 1.0, 4.0  # [s] sim between the end of a stall and the next
START = 5.0  # [s] sim: the first stall not before
RULES = ("law", "zero")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?", help="scenario YAML (default: the paper scenario)")
    p.add_argument("--stalls", type=int, metavar="N", help="number of stalls (default 50, --quick 3)")
    p.add_argument("--seed", type=int, default=1, help="seed of the stall times, lengths and agents")
    p.add_argument(
        "--rule", choices=("both", *RULES), default="both", help="failsafe rule(s) to run (default both)"
    )
    p.add_argument("--quick", action="store_true", help="three short stalls (smoke test)")
    p.add_argument("--out", metavar="FILE", help="also write the figures as JSON to FILE")


def schedule(ids: list[int], count: int, seed: int, longest: float = STALL_MAX) -> tuple[list[str], float]:
    """The stall specs and the run's duration [s] sim (10 s after the last stall's end)."""
    rng = random.Random(seed)
    specs = []
    t = START
    for n in range(count):
        d = rng.uniform(STALL_MIN, longest)
        if (n + 1) % ALL_EVERY == 0:
            specs.append(f"stall-all@{t:.2f}+{d:.2f}")
        else:
            specs.append(f"stall-agent:{rng.choice(ids)}@{t:.2f}+{d:.2f}")
        t += d + rng.uniform(GAP_MIN, GAP_MAX)  # at rate 1 a wall second is a sim second
    return specs, t + 10.0


def one_run(scenario, specs: list[str], duration: float, rule: str, step_timeout: float) -> dict[str, Any]:
    from ltl_coord_cli.launch.fault_spec import parse_fault
    from ltl_coord_cli.launch.options import RunOptions
    from ltl_coord_cli.launch.orchestrate import run_distributed

    with tempfile.TemporaryDirectory(prefix="bench-stalls-") as tmp:
        out = Path(tmp) / "run"
        options = RunOptions(
            scenario=Path(scenario.path).resolve(),
            agent_ids=tuple(a.id for a in scenario.agents),
            out_dir=out,
            duration=duration,
            mode="realtime",
            rate=1.0,
            step_timeout=step_timeout,
            progress=True,
            faults=tuple(parse_fault(s) for s in specs),
            failsafe=rule,
        )
        t0 = time.monotonic()
        outcome = run_distributed(options)
        wall = time.monotonic() - t0
        try:
            summary = json.loads((out / "summary.json").read_text())
        except (OSError, json.JSONDecodeError):
            return {"rule": rule, "ok": False, "exit_code": int(outcome.exit_code), "cause": outcome.cause}
    violations = (
        len(summary.get("collisions", []))
        + len(summary.get("connectivity_breaks", []))
        + len(summary.get("non_finite", []))
        + len(summary.get("hybrid_violations", []))
    )
    return {
        "rule": rule,
        "ok": outcome.exit_code == 0,
        "exit_code": int(outcome.exit_code),
        "cause": outcome.cause,
        "stop_reason": summary.get("stop_reason"),
        "sim_time": summary.get("sim_time"),
        "wall_s": wall,
        "violations": violations,
        "min_clearance": summary.get("min_clearance"),
        "max_edge_ratio": summary.get("max_edge_ratio"),
        "failsafe_steps": sum((summary.get("failsafe_steps") or {}).values()),
        "expired_commands": summary.get("expired_commands"),
        "missing_commands": summary.get("missing_commands"),
        "rate_min": summary.get("rate_min"),
        "goals_reached": summary.get("goals_reached"),
        "stalls_injected": sum(1 for line in outcome.faults if "SIGSTOP" in line),
    }


def run(args: argparse.Namespace) -> int:
    from ltl_coord_cli.bench.processes import load as machine_load

    count = args.stalls if args.stalls is not None else (3 if args.quick else 50)
    if count < 1:
        raise CliError(f"--stalls must be 1 or more, got {count}")
    scenario = load(args.scenario)
    longest = 1.0 if args.quick else STALL_MAX
    specs, duration = schedule([a.id for a in scenario.agents], count, args.seed, longest)
    step_timeout = 2.0 * longest  # above the longest stall: every stall is ridden out
    rules = RULES if args.rule == "both" else (args.rule,)
    record: dict[str, Any] = record_header("stalls", args.quick)
    record.update({"stalls": specs, "duration": duration, "step_timeout": step_timeout, "seed": args.seed})
    record["runs"] = [one_run(scenario, specs, duration, rule, step_timeout) for rule in rules]
    record["load_after"] = machine_load()
    print(
        f"{count} stalls of {STALL_MIN:g}-{longest:g} s (every {ALL_EVERY}th of all agents), realtime "
        f"rate 1, {duration:.0f} s sim, --step-timeout {step_timeout:g}; load before "
        f"{record['load_before']}, after {record['load_after']}"
    )
    rows = [
        (
            r["rule"],
            r.get("exit_code"),
            r.get("violations"),
            None if r.get("min_clearance") is None else f"{r['min_clearance']:.4f}",
            None if r.get("max_edge_ratio") is None else f"{r['max_edge_ratio']:.4f}",
            r.get("failsafe_steps"),
            r.get("expired_commands"),
            None if r.get("rate_min") is None else f"{r['rate_min']:.3g}",
            r.get("stalls_injected"),
            r.get("stop_reason") or "",
        )
        for r in record["runs"]
    ]
    print(
        table(
            (
                "rule",
                "exit",
                "violations",
                "min clearance [m]",
                "max edge ratio",
                "braked steps",
                "expired",
                "lowest rate",
                "stalls",
                "stop reason",
            ),
            rows,
        )
    )
    write_json(args.out, record)
    return 0 if all(r.get("ok") for r in record["runs"] if r["rule"] == "law") else 1
