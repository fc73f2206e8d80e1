"""`ltl-coord bench distributed`: the distributed lockstep run beside its messaging floor.

Measures, in one invocation and on the same machine state: the messaging floor for the scenario's
process layout (simulator + N agents; `ltl_coord_cli.bench.messaging`, both executors — the nodes
use the EventsExecutor — and a "full" traffic variant: observations listing N - 1 neighbours, a
status every 10 steps), then the distributed lockstep run of the scenario (default the paper's,
1000 s at its 100 Hz control) through the path of `ltl-coord run`
(`ltl_coord_cli.launch.orchestrate.run_distributed` with its progress display on stderr and the simulator's
observer topics at their default rate): steps/s, wall time, real-time
factor, discovery time (processes spawned -> time started) and the run's ratio to each floor.

    ltl-coord bench distributed [SCENARIO] [--duration S] [--floor-steps K] [--quick] [--out FILE]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ltl_coord_cli.bench import cpu_parts, critical_path, tag_cost, wire_path
from ltl_coord_cli.bench import processes as procs
from ltl_coord_cli.bench.measure import record_header, table
from ltl_coord_cli.bench.messaging import floor_table, measure_floor, write_json
from ltl_coord_cli.bench.team_run import MESSAGES, load, lockstep_run_with_cpu
from ltl_coord_cli.errors import CliError

CRITICAL_PATH_STEPS = 3000  # in-process steps timed for the computation on the critical path
HELP = "distributed lockstep run (default the paper's): steps/s, wall, real-time factor, ratio to floor"
# (executor, traffic, serialization): the floor (EventsExecutor, one observation + one command,
# message objects), the same with serialized bytes (how the nodes send), and the real run's traffic
AUTH = ("both", "on", "off")
FLOORS = (
    ("single", "minimal", "objects"),
    ("events", "minimal", "objects"),
    ("events", "minimal", "raw"),
    ("events", "full", "objects"),
    ("events", "full", "raw"),
    ("events", "full", "tagged"),
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?", help="scenario YAML (default: the paper scenario)")
    p.add_argument(
        "--duration", type=float, metavar="S", help="simulated time [s] (default: the scenario's; --quick 5)"
    )
    p.add_argument(
        "--floor-steps", type=int, metavar="K", help="steps of each floor echo (default 3000, --quick 300)"
    )
    p.add_argument("--no-floor", action="store_true", help="skip the messaging floors")
    p.add_argument(
        "--messages",
        choices=MESSAGES,
        default="serialized",
        help="how the nodes send the per-step messages: serialized CDR bytes (default, "
        "ltl_coord_ros.cdr_wire) or rclpy message objects",
    )
    p.add_argument(
        "--auth",
        choices=AUTH,
        default="both",
        help="the run with message authentication (on, the default of `ltl-coord run`) or without "
        "(off); both (default): the run with it, then the tags' cost in --tag-pairs pairs of runs "
        "with and without tags at the same time",
    )
    p.add_argument(
        "--tag-pairs",
        type=int,
        metavar="K",
        help=f"pairs measuring the tags' cost with --auth both (default {tag_cost.PAIRS}, --quick 1; "
        "0: none)",
    )
    p.add_argument(
        "--tag-duration",
        type=float,
        metavar="S",
        help=f"simulated time [s] of each run of a pair (default {tag_cost.DURATION:g}, --quick 5)",
    )
    p.add_argument("--quick", action="store_true", help="short run (smoke test)")
    p.add_argument("--out", metavar="FILE", help="also write the figures as JSON to FILE")


def run(args: argparse.Namespace) -> int:
    if args.tag_pairs is not None and args.tag_pairs < 0:
        raise CliError(f"--tag-pairs must be 0 or more, got {args.tag_pairs}")
    if args.tag_duration is not None and not 0 < args.tag_duration < float("inf"):
        raise CliError(f"--tag-duration must be a positive number of seconds, got {args.tag_duration:g}")
    scenario = load(args.scenario)
    duration = args.duration if args.duration is not None else (5.0 if args.quick else None)
    floor_steps = args.floor_steps if args.floor_steps is not None else (300 if args.quick else 3000)
    record = measure(
        scenario,
        duration,
        floor_steps,
        floors=not args.no_floor,
        quick=args.quick,
        messages=args.messages,
        auth=args.auth,
        tag_pairs=args.tag_pairs if args.tag_pairs is not None else (1 if args.quick else tag_cost.PAIRS),
        tag_duration=args.tag_duration
        if args.tag_duration is not None
        else (5.0 if args.quick else tag_cost.DURATION),
    )
    print_record(record)
    write_json(args.out, record)
    return 0 if record["run"].get("ok") and not record.get("tag_pair_failures") else 1


def measure(
    scenario,
    duration: float | None,
    floor_steps: int,
    floors: bool = True,
    quick: bool = False,
    messages: str = "serialized",
    auth: str = "on",
    tag_pairs: int = 0,
    tag_duration: float = tag_cost.DURATION,
) -> dict:
    """The floors, the critical path and the run (authenticated unless `auth` is "off"); with
    `auth` "both", also `tag_pairs` pairs of `tag_duration` s runs measuring the tags' cost."""
    n = len(scenario.agents)
    record = {
        **record_header("distributed", quick),
        "scenario": scenario.name,
        "floors": [],
    }
    if floors:
        warmup = 20 if quick else 50
        for executor, traffic, serialization in FLOORS:
            with cpu_parts.reporting() as reports:
                floor = measure_floor(
                    n, floor_steps, executor, traffic, warmup=warmup, serialization=serialization
                )
                if floor.get("ok"):
                    floor["cpu_split"] = cpu_parts.summarize(reports, warmup + floor_steps)
            record["floors"].append(floor)
    path = critical_path.measure(scenario, 300 if quick else CRITICAL_PATH_STEPS)
    record["critical_path"] = path.as_dict()
    record["wire_path"] = wire_path.measure(scenario, 300 if quick else CRITICAL_PATH_STEPS).as_dict()
    with cpu_parts.reporting() as reports:
        record["run"] = lockstep_run_with_cpu(scenario, duration, messages, authenticate=auth != "off")
        if record["run"].get("steps"):
            record["run"]["cpu_split"] = cpu_parts.summarize(reports, record["run"]["steps"])
    if auth == "both" and tag_pairs > 0:
        pairs, failures = tag_cost.measure_pairs(
            Path(scenario.path).resolve(), tag_duration, tag_pairs, messages
        )
        record["tag_duration"] = tag_duration
        record["tag_pairs"] = tag_cost.as_records(pairs)
        record["tag_pair_failures"] = failures
        if pairs:
            record["tag_cost"] = tag_cost.cost(pairs)
    run_sps = record["run"].get("steps_per_second")
    target_sim = scenario.simulation.duration
    if run_sps:
        # wall time of the scenario's whole duration at the measured rate [s]
        record["run"]["projected_wall_s_full_duration"] = (
            target_sim / scenario.simulation.control_period / run_sps
        )
        for f in record["floors"]:
            if f.get("steps_per_second"):
                f["run_to_floor"] = run_sps / f["steps_per_second"]
    record["cpu_budget"] = cpu_budget(record)
    record["plumbing_bound"] = plumbing_bound(record)
    record["load_after"] = procs.load()
    return record


def _floor(record: dict, traffic: str, serialization: str) -> dict | None:
    return next(
        (
            f
            for f in record["floors"]
            if f["executor"] == "events"
            and f["traffic"] == traffic
            and f.get("serialization") == serialization
            and f.get("steps_per_second")
        ),
        None,
    )


def cpu_budget(record: dict) -> dict | None:
    """Where a step's CPU goes, from the figures of this invocation: the echo of the protocol's
    own traffic (full, tagged: what no run of it can send with less) plus the computation
    (in-process, caches hot) is the least CPU per step of any run; on the machine's cores that
    bounds the steps/s any run can reach, given also as a ratio to the minimal serialized floor.
    What the run spends beyond that is its nodes' own per-message work. None without the floors."""
    full, minimal = _floor(record, "full", "tagged"), _floor(record, "minimal", "raw")
    path = record.get("critical_path")
    if full is None or minimal is None or path is None or "agent_cpu_us_per_step" not in full:
        return None
    n = record["run"].get("agents") or len(path["agent_us"])
    cores = record["machine"]["cores"]
    messaging = full["sim_cpu_us_per_step"] + n * full["agent_cpu_us_per_step"]  # [us/step]
    computation = path["simulator_us"] + path["agents_total_us"]  # [us/step]
    least = messaging + computation
    out = {
        "messaging_us": messaging,
        "computation_us": computation,
        "least_us": least,
        "best_steps_per_second": cores * 1e6 / least,
        "best_to_minimal_floor": cores * 1e6 / least / minimal["steps_per_second"],
    }
    run_cpu = record["run"].get("cpu_us_per_step")
    if run_cpu:
        out["run_us"] = run_cpu
        out["nodes_own_us"] = run_cpu - least
    return out


def print_record(record: dict) -> None:
    r = record["run"]
    print(
        f"== distributed lockstep run: {record['scenario']}, {r.get('agents', '?')} agents, "
        f"{r.get('messages', 'serialized')} messages =="
    )
    if r.get("blocked"):
        print(f"BLOCKED: {r['blocked']}")
    elif not r.get("ok"):
        print(f"FAILED (exit {r.get('exit_code')}): {r.get('cause') or 'no summary written'}")
    else:
        rows = [
            ["simulated [s]", f"{r['sim_time']:.2f}"],
            ["steps", r["steps"]],
            ["wall [s]", f"{r['wall_s']:.2f}"],
            ["steps/s", f"{r['steps_per_second']:.0f}"],
            ["real-time factor", f"{r['real_time_factor']:.2f}"],
            ["discovery (spawn -> start) [s]", f"{r.get('discovery_s', float('nan')):.2f}"],
            ["wall for the full scenario at this rate [s]", f"{r['projected_wall_s_full_duration']:.0f}"],
            ["invariants kept", r["invariants_ok"]],
            ["goals reached", r["goals_reached"]],
        ]
        print(table(("figure", "value"), rows))
    if "tag_pairs" in record:
        pairs = record["tag_pairs"]
        print(
            "message authentication (HMAC-SHA256 tags on every protected message): the team with "
            f"tags and without, at the same time, {record['tag_duration']:g} s simulated each:"
        )
        print(
            table(
                ("pair", "launched first", "steps/s on", "steps/s off", "on / off", "CPU on / off [us/step]"),
                [
                    [
                        i + 1,
                        p["first"],
                        f"{p['on_steps_per_second']:.0f}",
                        f"{p['off_steps_per_second']:.0f}",
                        f"{p['ratio']:.3f}",
                        f"{p['on_cpu_us_per_step']:.0f} / {p['off_cpu_us_per_step']:.0f}",
                    ]
                    for i, p in enumerate(pairs)
                ],
            )
        )
        for failure in record["tag_pair_failures"]:
            print(f"FAILED: {failure}")
        if "tag_cost" in record:
            ratios = [p["ratio"] for p in pairs]
            print(
                f"cost of the tags: {100 * record['tag_cost']:.1f} % of the steps/s without them "
                f"(1 - median on/off of {len(pairs)} pairs; pairs {min(ratios):.3f}-{max(ratios):.3f})"
            )
    if record["floors"]:
        print("messaging floor, same layout, same invocation (run/floor = run steps/s over floor steps/s):")
        print(floor_table(record["floors"]))
        print(
            table(
                ("floor", "run / floor"),
                [
                    [
                        f"{f['executor']} {f['traffic']} {f.get('serialization', 'objects')}",
                        f"{f['run_to_floor']:.2f}" if "run_to_floor" in f else "-",
                    ]
                    for f in record["floors"]
                ],
            )
        )
    path = record.get("critical_path")
    if path:
        cores = record["machine"]["cores"]
        rows = [
            ["simulator: admission, integration, monitors [us/step]", f"{path['simulator_us']:.0f}"],
            ["slowest agent: control step [us/step]", f"{path['slowest_agent_us']:.0f}"],
            ["all agents [us/step]", f"{path['agents_total_us']:.0f}"],
        ]
        if r.get("cpu_us_per_step"):
            rows.append(["run: CPU of all processes [us/step]", f"{r['cpu_us_per_step']:.0f}"])
            rows.append(
                [
                    f"run: CPU-bound limit on {cores} cores [steps/s]",
                    f"{cores * 1e6 / r['cpu_us_per_step']:.0f}",
                ]
            )
        print(f"computation on the critical path (in-process, same sessions, {path['steps']} steps):")
        print(table(("figure", "value"), rows))
    _print_split(record)
    budget = record.get("cpu_budget")
    if budget:
        cores = record["machine"]["cores"]
        rows = [
            [
                "messaging: the run's traffic, tagged (floor: simulator + agents)",
                f"{budget['messaging_us']:.0f}",
            ],
            ["computation (in-process, above)", f"{budget['computation_us']:.0f}"],
            ["least CPU of any run of this protocol", f"{budget['least_us']:.0f}"],
        ]
        if "run_us" in budget:
            rows.append(["the run (start-up included)", f"{budget['run_us']:.0f}"])
            rows.append(["the nodes' own per-message work (run - least)", f"{budget['nodes_own_us']:.0f}"])
        print("CPU per step [us/step]:")
        print(table(("figure", "value"), rows))
        print(
            f"best any run can reach on {cores} cores: {budget['best_steps_per_second']:.0f} steps/s, "
            f"{budget['best_to_minimal_floor']:.2f} of the minimal serialized floor"
        )
    print(
        f"(load average {record['load_before']['load_1min']} before, "
        f"{record['load_after']['load_1min']} after, {record['machine']['cores']} cores)"
    )


def _print_split(record: dict) -> None:
    """The run's CPU per step split by where it goes, beside the floor with the run's traffic
    (and the minimal serialized floor), from the processes' own instrumentation."""
    split = record["run"].get("cpu_split")
    if not split:
        return
    columns = [("run: simulator", split["simulator_us"]), ("run: agent (mean)", split["agent_us"])]
    hot = record.get("wire_path")
    if hot:
        for name, value in (("simulator", hot["simulator_us"]), ("agent", hot["agent_us"])):
            column = {p: None for p in cpu_parts.PER_STEP}
            column["python"] = value
            column["total"] = None
            columns.append((f"hot, one process: {name}", column))
    for traffic, serialization in (("full", "tagged"), ("minimal", "raw")):
        floor = _floor(record, traffic, serialization)
        if floor is not None and floor.get("cpu_split"):
            name = f"floor {traffic} {serialization}"
            columns.append((f"{name}: simulator", floor["cpu_split"]["simulator_us"]))
            columns.append((f"{name}: agent", floor["cpu_split"]["agent_us"]))
    print("where a step's CPU goes, per process (its own timers: thread CPU of callbacks and publishes):")
    print(cpu_parts.split_table(columns))
    counted = record["run"].get("cpu_us_per_step")
    line = (
        f"the run: {split['publishes_per_step']:.1f} publishes and {split['callbacks_per_step']:.1f} "
        f"callbacks per step over all processes; start-up {split['startup_ms']:.0f} ms and shut-down "
        f"{split['shutdown_ms']:.0f} ms of CPU in all; the timers themselves about "
        f"{split['timers_us']:.0f} us/step (inside the parts); "
        f"the parts of every process sum to {split['parts_total_us']:.0f} us/step"
    )
    if counted:
        line += f", the OS counted {counted:.0f} us/step for them ({split['parts_total_us'] / counted:.3f})"
    print(line)
    bound = plumbing_bound(record)
    if bound:
        print(
            f"the floor's messaging (its publish, take, executor and Fast DDS parts: "
            f"{bound['messaging_us']:.0f} us/step) plus the nodes' Python done hot "
            f"({bound['python_us']:.0f} us/step): {bound['least_us']:.0f} us/step, at most "
            f"{bound['steps_per_second']:.0f} steps/s on {record['machine']['cores']} cores, "
            f"{bound['to_minimal_floor']:.2f} of the minimal serialized floor"
        )


def plumbing_bound(record: dict) -> dict | None:
    """The least CPU per step of a run whose processes spend, per message, the floor's messaging
    (with the run's traffic and tags) and the nodes' Python at its hot cost (`wire_path`): no
    cold caches, no observers, no statuses. None without the figures."""
    full, minimal = _floor(record, "full", "tagged"), _floor(record, "minimal", "raw")
    hot = record.get("wire_path")
    if full is None or minimal is None or hot is None or not full.get("cpu_split"):
        return None
    n = record["run"].get("agents") or 0
    sim, agent = full["cpu_split"]["simulator_us"], full["cpu_split"]["agent_us"]
    parts = [p for p in cpu_parts.PER_STEP if p != "python"]
    if n < 1 or any(sim[p] is None or agent[p] is None for p in parts):
        return None
    messaging = sum(sim[p] for p in parts) + n * sum(agent[p] for p in parts)
    python = hot["simulator_us"] + n * hot["agent_us"]
    least = messaging + python
    cores = record["machine"]["cores"]
    return {
        "messaging_us": messaging,
        "python_us": python,
        "least_us": least,
        "steps_per_second": cores * 1e6 / least,
        "to_minimal_floor": cores * 1e6 / least / minimal["steps_per_second"],
    }
