"""`ltl-coord bench scaling`: lockstep steps/s and discovery time against the number of agents.

For each N (default 5, 10, 20, 30, 50) a generated scenario of the paper's kind
(`ltl_coord_core.scenario_gen`, seed `--seed`) runs distributed in lockstep, one process per
agent, for `--duration` simulated seconds, with the discovery `--discovery` (default `auto`:
`ltl_coord_cli.launch.discovery.resolve_mode` for the team's size, as `ltl-coord run` chooses);
each row also gives the mean resident memory of the team's processes once time started and the
CPU of every process of the run (start-up included) per step; beside it the messaging floor of the same layout
(EventsExecutor and SingleThreadedExecutor echo). "vs linear" is steps/s x N relative to the
smallest N: 1.0 = steps/s falling exactly as 1/N (the target bound), above 1 = better than
linear, below 1 = worse. The table marks where each column bends: the first N at which steps/s
fell faster than linearly from the previous N. Last, the Fast DDS check for the largest N: do
N + 2 processes (simulator, agents, the orchestrator's observer) all discover each other
(`ltl_coord_cli.bench.mesh`), for the largest N run under the localhost discovery?

    ltl-coord bench scaling [--agents N ...] [--duration S] [--seed S] [--discovery MODE] [--no-floor]
                            [--quick] [--out FILE]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path
from typing import Any

from ltl_coord_cli.bench import processes as procs
from ltl_coord_cli.bench.measure import record_header, table
from ltl_coord_cli.bench.messaging import measure_floor, write_json
from ltl_coord_cli.bench.team_run import distributed_run
from ltl_coord_cli.errors import CliError

HELP = "scaling N = 5, 10, 20, 30, 50 (generated scenarios, lockstep): steps/s, discovery time, bend"
SIZES = (5, 10, 20, 30, 50)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--agents",
        type=int,
        action="extend",
        nargs="+",
        metavar="N",
        help=f"team size (repeatable; default {', '.join(map(str, SIZES))}; --quick 2, 5)",
    )
    p.add_argument(
        "--duration", type=float, metavar="S", help="simulated time per run [s] (default 10, --quick 2)"
    )
    p.add_argument(
        "--floor-steps", type=int, metavar="K", help="steps of each floor echo (default 1000, --quick 200)"
    )
    p.add_argument("--seed", type=int, default=1, help="seed of the generated scenarios (default 1)")
    p.add_argument(
        "--discovery",
        choices=("auto", "localhost", "server"),
        default="auto",
        help="discovery of every run (default auto: as `ltl-coord run` picks it for the team's size)",
    )
    p.add_argument("--no-floor", action="store_true", help="skip the messaging floors")
    p.add_argument("--quick", action="store_true", help="small sizes, short runs (smoke test)")
    p.add_argument("--out", metavar="FILE", help="also write the figures as JSON to FILE")


def bends(sizes: list[int], rates: list[float | None]) -> int | None:
    """First size at which the rate fell faster than 1/N from the previous size (None: never)."""
    for k in range(1, len(sizes)):
        a, b = rates[k - 1], rates[k]
        if a and b and b * sizes[k] < a * sizes[k - 1]:
            return sizes[k]
    return None


def _team_rss(children) -> float | None:
    """[B] mean resident memory of the team's processes (`children` of the run) now."""
    import psutil

    sizes = []
    for c in children:
        try:
            sizes.append(psutil.Process(c.popen.pid).memory_info().rss)
        except psutil.Error:
            pass
    return sum(sizes) / len(sizes) if sizes else None


def measure(
    sizes: list[int],
    duration: float,
    floor_steps: int,
    seed: int,
    floors: bool,
    quick: bool = False,
    discovery: str = "auto",
) -> dict:
    from ltl_coord_cli.bench.critical_path import children_cpu
    from ltl_coord_cli.launch.discovery import resolve_mode
    from ltl_coord_cli.launch.team_size import ros_participants
    from ltl_coord_core.scenario_gen import GeneratorOptions, write_scenario

    record: dict[str, Any] = {
        **record_header("scaling", quick),
        "seed": seed,
        "duration_s": duration,
        "rows": [],
    }
    with tempfile.TemporaryDirectory(prefix="bench-scaling-") as tmp:
        for n in sizes:
            path = Path(tmp) / f"generated-n{n}.yaml"
            scenario = write_scenario(path, n, seed, GeneratorOptions(duration=max(duration, 1.0)))
            row: dict[str, Any] = {"agents": n, "scenario": str(path.name)}
            mode = resolve_mode(discovery, "local", False, ros_participants(n, record=False))
            rss: dict[str, float | None] = {}
            cpu0 = children_cpu()
            row["run"] = distributed_run(
                scenario,
                duration,
                Path(tmp) / f"run-n{n}",
                step_timeout=60.0,
                discovery=mode,
                on_started=lambda children, rss=rss: rss.setdefault("rss", _team_rss(children)),
            )
            mean_rss = rss.get("rss")
            row["run"]["rss_per_process_mib"] = mean_rss / 2**20 if mean_rss else None
            if row["run"].get("steps"):
                row["run"]["cpu_us_per_step"] = (children_cpu() - cpu0) / row["run"]["steps"] * 1e6
            if floors:
                row["floor_events"] = measure_floor(n, floor_steps, "events", warmup=20)
                row["floor_single"] = measure_floor(n, floor_steps, "single", warmup=20)
            record["rows"].append(row)
    ns = [r["agents"] for r in record["rows"]]
    for key, get in (
        ("run", lambda r: r["run"].get("steps_per_second")),
        ("floor_events", lambda r: r.get("floor_events", {}).get("steps_per_second")),
        ("floor_single", lambda r: r.get("floor_single", {}).get("steps_per_second")),
    ):
        rates = [get(r) for r in record["rows"]]
        base = next(((n, x) for n, x in zip(ns, rates) if x), None)
        for r, x in zip(record["rows"], rates):
            if x and base:
                r.setdefault("vs_linear", {})[key] = x * r["agents"] / (base[1] * base[0])
        record.setdefault("bends_at", {})[key] = bends(ns, rates)
    simple = [
        n for n in sizes if resolve_mode(discovery, "local", False, ros_participants(n, False)) == "localhost"
    ]
    if floors and simple:  # the check of the simple discovery, for the largest team that uses it
        from ltl_coord_cli.bench.mesh import mesh_discovery

        mesh = mesh_discovery(max(simple) + 2, timeout=60.0)
        mesh.pop("rows")
        record["mesh"] = mesh
    record["load_after"] = procs.load()
    return record


def print_record(record: dict) -> None:
    print(
        f"== scaling: generated scenarios (seed {record['seed']}), lockstep, {record['duration_s']:g} s "
        "simulated per run =="
    )

    def f(x, fmt):
        return "-" if x is None else format(x, fmt)

    rows = []
    for r in record["rows"]:
        run, fe, fs = r["run"], r.get("floor_events", {}), r.get("floor_single", {})
        lin = r.get("vs_linear", {})
        status = "" if run.get("ok") else ("BLOCKED" if run.get("blocked") else "FAILED")
        rows.append(
            [
                r["agents"],
                f(run.get("steps_per_second"), ".0f") + (f" {status}" if status else ""),
                f(lin.get("run"), ".2f"),
                f(run.get("discovery_s"), ".2f"),
                run.get("discovery", "-"),
                f(run.get("rss_per_process_mib"), ".0f"),
                f(run.get("cpu_us_per_step"), ".0f"),
                f(fe.get("steps_per_second"), ".0f"),
                f(lin.get("floor_events"), ".2f"),
                f(fs.get("steps_per_second"), ".0f"),
                f(lin.get("floor_single"), ".2f"),
                f(fe.get("discovery_s"), ".2f"),
            ]
        )
    print(
        table(
            (
                "N",
                "run steps/s",
                "vs linear",
                "discovery [s]",
                "discovery",
                "RSS/process [MiB]",
                "CPU/step [us]",
                "floor events",
                "vs linear",
                "floor single",
                "vs linear",
                "floor discovery [s]",
            ),
            rows,
        )
    )
    b = record["bends_at"]
    print(
        "bends (first N where steps/s fell faster than 1/N): "
        + ", ".join(f"{k} at N = {v}" if v else f"{k}: none" for k, v in b.items())
    )
    mesh = record.get("mesh")
    if mesh:
        print(
            f"Fast DDS all-pairs discovery of {mesh['peers']} processes: "
            + ("complete" if mesh["complete"] else "INCOMPLETE")
            + f" (each matched >= {mesh['min_publishers_matched']} of {mesh['peers'] - 1}; slowest "
            + (f"{mesh['slowest_match_s']:.1f} s after spawn)" if mesh["slowest_match_s"] else "-)")
        )
    for r in record["rows"]:
        if not r["run"].get("ok"):
            print(f"N = {r['agents']}: {r['run'].get('blocked') or r['run'].get('cause') or 'no summary'}")
    print(
        f"(load average {record['load_before']['load_1min']} before, "
        f"{record['load_after']['load_1min']} after, {record['machine']['cores']} cores)"
    )


def run(args: argparse.Namespace) -> int:
    sizes = args.agents or ([2, 5] if args.quick else list(SIZES))
    if any(n < 1 for n in sizes):
        raise CliError(f"--agents must be >= 1, got {sizes}")
    duration = args.duration if args.duration is not None else (2.0 if args.quick else 10.0)
    floor_steps = args.floor_steps if args.floor_steps is not None else (200 if args.quick else 1000)
    record = measure(
        sizes,
        duration,
        floor_steps,
        args.seed,
        floors=not args.no_floor,
        quick=args.quick,
        discovery=args.discovery,
    )
    print_record(record)
    write_json(args.out, record)
    return 0 if all(r["run"].get("ok") for r in record["rows"]) else 1
