"""`ltl-coord bench all`: every benchmark in one invocation, one table each, one JSON.

In order: the messaging floor (simulator + 5 agents, both executors, default transports and
UDP only, socket sends per step), the in-process reference run of the paper scenario, the
distributed lockstep paper run with its floors, the per-process cost in realtime mode at 100 Hz,
scaling N = 5, 10, 20, 30, 50, and the LTL benchmark (`bench ltl --no-install`). `--skip KIND` leaves
one out. `--quick` runs every part in its smoke-test size, except the LTL benchmark, which it
skips (it takes minutes even with its own --quick; run `ltl-coord bench ltl --quick` for it).
`--duration S` shortens the distributed paper run (default: the scenario's 1000 s); the table
then also gives the wall time projected for the full duration at the measured rate.

    ltl-coord bench all [--quick] [--skip KIND ...] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
import traceback
from pathlib import Path

from ltl_coord_cli.bench import processes as procs
from ltl_coord_cli.bench.measure import record_header, table
from ltl_coord_cli.bench.messaging import write_json

HELP = "every benchmark (messaging, inprocess, distributed, process, scaling, ltl) in one run"
PARTS = ("messaging", "inprocess", "distributed", "process", "scaling", "ltl")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--skip",
        action="append",
        choices=PARTS,
        default=[],
        metavar="KIND",
        help=f"leave a part out (repeatable; parts: {', '.join(PARTS)})",
    )
    p.add_argument("--quick", action="store_true", help="every part in its smoke-test size (LTL skipped)")
    p.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help="simulated time of the distributed paper run [s] (default: the scenario's)",
    )
    p.add_argument("--out", metavar="FILE", help="also write all figures as JSON to FILE")


def _messaging(quick: bool) -> dict:
    from ltl_coord_cli.bench import messaging

    steps = 300 if quick else 3000
    rec = {
        "floors": [
            messaging.measure_floor(5, steps, e, "minimal", t, warmup=20 if quick else 50, serialization=ser)
            for t in messaging.TRANSPORTS
            for e in messaging.EXECUTORS
            for ser in messaging.SERIALIZATIONS
        ]
    }
    rec["socket_sends"] = [
        messaging.socket_sends_per_step(t, 200 if quick else 500) for t in messaging.TRANSPORTS
    ]
    print("== messaging floor: simulator + 5 agent processes ==")
    print(messaging.floor_table(rec["floors"]))
    print(
        table(
            ("transport", "agent socket sends per step"),
            [
                [
                    r["transport"],
                    format(r["send_calls_per_step"], ".2f") if "send_calls_per_step" in r else r.get("error"),
                ]
                for r in rec["socket_sends"]
            ],
        )
    )
    return rec


def _inprocess(quick: bool) -> dict:
    from ltl_coord_core.planning import plan_team
    from ltl_coord_core.scenario import default_scenario_path, load_scenario
    from ltl_coord_core.sim.inprocess import run_inprocess

    scenario = load_scenario(default_scenario_path())
    duration = 20.0 if quick else None
    plans = plan_team(scenario)
    cpu0 = time.process_time()
    result = run_inprocess(scenario, duration=duration, plans=plans)
    s = result.summary
    rec = {
        "scenario": scenario.name,
        "sim_time": s["sim_time"],
        "steps": s["steps"],
        "wall_s": s["wall_time"],
        "cpu_s": time.process_time() - cpu0,
        "steps_per_second": s["steps"] / s["wall_time"],
        "real_time_factor": s["sim_time"] / s["wall_time"],
        "ok": s["ok"],
    }
    print("== in-process reference run ==")
    print(
        table(
            ("simulated [s]", "steps", "wall [s]", "steps/s", "real-time factor"),
            [
                [
                    f"{rec['sim_time']:g}",
                    rec["steps"],
                    f"{rec['wall_s']:.2f}",
                    f"{rec['steps_per_second']:.0f}",
                    f"{rec['real_time_factor']:.1f}",
                ]
            ],
        )
    )
    return rec


def _distributed(quick: bool, duration: float | None = None) -> dict:
    from ltl_coord_cli.bench import distributed
    from ltl_coord_cli.bench.team_run import load

    scenario = load(None)
    duration = duration if duration is not None else (5.0 if quick else None)
    rec = distributed.measure(scenario, duration, 300 if quick else 3000, quick=quick)
    distributed.print_record(rec)
    return rec


def _process(quick: bool) -> dict:
    from ltl_coord_cli.bench import process
    from ltl_coord_cli.bench.team_run import load

    rec = process.measure(load(None), 8.0 if quick else 60.0, 0.5, quick=quick)
    process.print_record(rec)
    return rec


def _scaling(quick: bool) -> dict:
    from ltl_coord_cli.bench import scaling

    rec = scaling.measure(
        [2, 5] if quick else list(scaling.SIZES),
        2.0 if quick else 10.0,
        200 if quick else 1000,
        seed=1,
        floors=True,
        quick=quick,
    )
    scaling.print_record(rec)
    return rec


def _ltl(quick: bool) -> dict:
    from ltl_coord_cli.bench import ltl

    parser = argparse.ArgumentParser()
    ltl.add_arguments(parser)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "ltl.json"
        ltl.run(parser.parse_args(["--no-install", "--out", str(out)] + (["--quick"] if quick else [])))
        return json.loads(out.read_text())


RUNNERS = {
    "messaging": _messaging,
    "inprocess": _inprocess,
    "distributed": _distributed,
    "process": _process,
    "scaling": _scaling,
    "ltl": _ltl,
}


def run(args: argparse.Namespace) -> int:
    record = {
        **record_header("all", args.quick),
        "parts": {},
    }
    failed = []
    for name in PARTS:
        if name in args.skip or (name == "ltl" and args.quick):
            continue
        t0 = time.monotonic()
        try:
            if name == "distributed":
                part = _distributed(args.quick, args.duration)
            else:
                part = RUNNERS[name](args.quick)
        except Exception as exc:  # one broken part must not lose the others' figures
            part = {"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}
            print(f"== {name}: FAILED: {part['error']} ==")
            failed.append(name)
        part["bench_wall_s"] = time.monotonic() - t0
        part["load_after"] = procs.load()
        record["parts"][name] = part
        print(flush=True)
    record["load_after"] = procs.load()
    write_json(args.out, record)
    if failed:
        print(f"failed parts: {', '.join(failed)}")
    return 1 if failed else 0
