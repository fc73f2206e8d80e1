"""`ltl-coord bench messaging`: the messaging floor of a lockstep run, steps/s per executor.

A bare lockstep echo with the process layout of a real run: one "simulator" process and N agent
processes exchanging one `Observation` and one `ControlInput` per agent per step (our message
types and QoS, no computation; `ltl_coord_cli.bench.echo_node`). Measured for rclpy's
SingleThreadedExecutor and `rclpy.experimental.EventsExecutor`, optionally with the real run's
full per-step traffic (`--traffic full`: observations listing N - 1 neighbours, an AgentStatus
every 10 steps), with message objects and
with serialized bytes (`--serialization raw`: how the run's nodes send the per-step messages,
`ltl_coord_ros.cdr_wire`), and with Fast DDS limited
to UDP (`--transport udp`: the profile `fastdds/udp_only.xml`, discovery range SUBNET, see
TRANSPORTS) beside the default transports (LOCALHOST: UDP + shared memory). Each row also gives
the CPU per step of the simulator and of an agent and the discovery time (simulator node
created -> every agent's topics matched).

`--syscalls` answers "is shared memory in use?": a short extra echo (2 agents) per transport with
agent 1 under `strace -f -ttt`, counting its `sendto`/`sendmsg` calls between its first and its
last answered state, per step, to the RTPS user-data ports (odd; the even ones are discovery's,
whose announcements may overlap the window) — about one per step means the command goes over
UDP, far below one means it went through shared memory (the /dev/shm/fastrtps_* files are mapped
either way, so their presence proves nothing).

`--variant` / `--compare` measure Fast DDS configurations against the default in one invocation
(VARIANTS: shared memory only, asynchronous publication, data-sharing, history depth 1 on the
per-step topics, and "team", the profile the orchestrator sets for a team's nodes); `--repeat R`
interleaves R rounds and the summary gives each configuration's median steps/s and its ratio to
the default's.

    ltl-coord bench messaging [--agents N] [--steps K] [--executor E ...] [--traffic T ...]
                              [--transport X ...] [--variant V ... | --compare] [--repeat R]
                              [--quick] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import re
import time
from importlib import resources
from pathlib import Path

from ltl_coord_cli.bench import processes as procs
from ltl_coord_cli.bench.measure import record_header, table
from ltl_coord_cli.errors import CliError

HELP = "messaging floor: lockstep echo, simulator + N agent processes, steps/s per executor"
MODULE = "ltl_coord_cli.bench.echo_node"
EXECUTORS = ("single", "events")
TRAFFIC = ("minimal", "full")
# objects: rclpy message objects (rclpy converts and serializes them); raw: serialized bytes
# (`publish(bytes)`, `raw=True` subscriptions), what the run's nodes send per step
SERIALIZATIONS = ("objects", "raw", "tagged")
_PROFILES = Path(str(resources.files("ltl_coord_cli.bench") / "fastdds"))
UDP_PROFILE = _PROFILES / "udp_only.xml"
SHM_PROFILE = _PROFILES / "shm_only.xml"
DATA_SHARING_PROFILE = _PROFILES / "data_sharing.xml"
# Every variable by which a variant configures Fast DDS: the default variant runs without any.
DDS_VARIABLES = (
    "FASTRTPS_DEFAULT_PROFILES_FILE",
    "FASTDDS_DEFAULT_PROFILES_FILE",
    "RMW_FASTRTPS_USE_QOS_FROM_XML",
    "RMW_FASTRTPS_PUBLICATION_MODE",
)


def _profile(path: Path) -> dict[str, str]:
    return {"FASTRTPS_DEFAULT_PROFILES_FILE": str(path), "FASTDDS_DEFAULT_PROFILES_FILE": str(path)}


# Under ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST this rmw_fastrtps sets the transports itself
# (UDP + shared memory) and ignores both FASTDDS_BUILTIN_TRANSPORTS and an XML transport list
# (measured: no socket send per step either way). The UDP-only and shared-memory-only comparisons
# therefore run with discovery range SUBNET (our leased domain id keeps them apart) and the
# profile's transport; with shared memory only, discovery runs over shared memory too (Fast DDS's
# default locators of that transport), so it reaches this host only.
# Each variant: environment of every echo process, echo_node arguments.
VARIANTS: dict[str, tuple[dict[str, str], tuple[str, ...]]] = {
    "default": ({}, ()),
    "udp": ({**_profile(UDP_PROFILE), "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, ()),
    "shm": ({**_profile(SHM_PROFILE), "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, ()),
    # the rmw's default publication mode is synchronous: this is the other one
    "async": ({"RMW_FASTRTPS_PUBLICATION_MODE": "ASYNCHRONOUS"}, ()),
    "datasharing": ({**_profile(DATA_SHARING_PROFILE), "RMW_FASTRTPS_USE_QOS_FROM_XML": "1"}, ()),
    "depth1": ({}, ("--depth", "1")),
}
TRANSPORTS = ("default", "udp")
# what `--compare` measures, each against the default in the same invocation
COMPARE = ("default", "shm", "async", "datasharing", "depth1", "team")


def variant_setup(name: str) -> tuple[dict[str, str], tuple[str, ...]]:
    """(environment, echo_node arguments) of variant `name`; "team" is the profile the
    orchestrator sets for a team's nodes (`ltl_coord_cli.launch.orchestrate.dds_environment`)."""
    if name == "team":
        from ltl_coord_cli.launch.dds import dds_environment

        return dds_environment({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}), ()
    try:
        return VARIANTS[name]
    except KeyError:
        raise CliError(f"unknown variant {name!r}: one of {', '.join((*VARIANTS, 'team'))}") from None


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--agents", type=int, default=5, metavar="N", help="agent processes (default 5)")
    p.add_argument("--steps", type=int, metavar="K", help="timed steps (default 3000, --quick 300)")
    p.add_argument(
        "--executor", action="append", choices=EXECUTORS, help="rclpy executor (repeatable; default both)"
    )
    p.add_argument(
        "--traffic",
        action="append",
        choices=TRAFFIC,
        help="minimal: observation + command; full: + N - 1 neighbours per observation, "
        "status every 10 steps (default minimal)",
    )
    p.add_argument(
        "--transport",
        action="append",
        choices=tuple(TRANSPORTS),
        help="Fast DDS transports: default (UDP + SHM) or udp only (default: default)",
    )
    p.add_argument(
        "--variant",
        action="append",
        choices=(*VARIANTS, "team"),
        help="Fast DDS configuration (repeatable; replaces --transport): default, udp, shm (shared "
        "memory only), async (asynchronous publication), datasharing, depth1 (history depth 1 on "
        "the per-step topics), team (the profile the orchestrator sets)",
    )
    p.add_argument(
        "--compare",
        action="store_true",
        help=f"every configuration ({', '.join(COMPARE)}) against the default in this invocation "
        "(EventsExecutor and serialized messages unless --executor/--serialization are given)",
    )
    p.add_argument(
        "--repeat",
        type=int,
        default=1,
        metavar="R",
        help="measure the list R times, interleaved; the summary gives the medians (default 1)",
    )
    p.add_argument(
        "--serialization",
        action="append",
        choices=SERIALIZATIONS,
        help="objects: rclpy message objects; raw: serialized bytes; tagged: serialized bytes "
        "signed and checked with the team's HMAC, as the run's nodes send them (repeatable; "
        "default all three)",
    )
    p.add_argument(
        "--syscalls",
        action="store_true",
        help="also count an agent's socket send calls per step under strace, per transport",
    )
    p.add_argument("--quick", action="store_true", help="few steps (smoke test)")
    p.add_argument("--out", metavar="FILE", help="also write the figures as JSON to FILE")


def measure_floor(
    n: int,
    steps: int,
    executor: str = "events",
    traffic: str = "minimal",
    variant: str = "default",
    warmup: int = 50,
    timeout: float | None = None,
    domain_id: int | None = None,
    trace_agent: Path | None = None,
    serialization: str = "objects",
) -> dict:
    """One echo run: steps/s, discovery time, CPU per step; `ok` False on failure.

    `variant`: the Fast DDS configuration (VARIANTS, or "team": the orchestrator's profile).

    `trace_agent`: run agent 1 under `strace -f -ttt` writing its socket sends to that file; the
    record then has `agent1_window` (wall times of agent 1's first and last answered state).
    """
    if n < 1 or steps < 1:
        raise CliError(f"--agents and --steps must be >= 1, got {n} and {steps}")
    timeout = timeout if timeout is not None else 60.0 + steps / 20.0
    if domain_id is None:
        with procs.leased_domain() as leased:
            return measure_floor(
                n, steps, executor, traffic, variant, warmup, timeout, leased, trace_agent, serialization
            )
    extra, echo_args = variant_setup(variant)
    env = procs.child_env(domain_id, extra, drop=DDS_VARIABLES)
    if serialization not in SERIALIZATIONS:
        raise CliError(f"serialization must be one of {', '.join(SERIALIZATIONS)}, got {serialization!r}")
    common = ["--executor", executor, "--traffic", traffic, "--timeout", f"{timeout:g}", *echo_args]
    if serialization in ("raw", "tagged"):
        common.append("--raw")
    if serialization == "tagged":  # the bytes signed and checked with the team's HMAC
        common.append("--tag")
    spawned = time.time()

    def agent_cmd(i: int) -> list[str]:
        cmd = procs.python_module(MODULE, "agent", "--id", str(i), *common)
        if trace_agent is not None and i == 1:
            cmd = ["strace", "-f", "-ttt", "-o", str(trace_agent), "-e", "trace=sendto,sendmsg"] + cmd
        return cmd

    agents = [procs.spawn(f"agent_{i}", agent_cmd(i), env) for i in range(1, n + 1)]
    sim = procs.spawn(
        "simulator",
        procs.python_module(
            MODULE, "sim", "--agents", str(n), "--steps", str(steps), "--warmup", str(warmup), *common
        ),
        env,
    )
    try:
        deadline = time.monotonic() + timeout + 10.0
        while sim.popen.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        sim_rows = procs.json_lines(sim, 5.0)
        agent_rows = [row for a in agents for row in procs.json_lines(a, 5.0)]
    finally:
        procs.stop(agents + [sim])
    result = sim_rows[0] if sim_rows else {"ok": False}
    record = {
        "agents": n,
        "executor": executor,
        "traffic": traffic,
        "variant": variant,
        "transport": variant,
        "serialization": serialization,
        "ok": bool(result.get("ok")),
        "steps": steps,
    }
    if result.get("ready_wall"):
        record["spawn_to_ready_s"] = result["ready_wall"] - spawned
        record["discovery_s"] = result["match_s"]
    if record["ok"]:
        record["wall_s"] = result["wall_s"]
        record["steps_per_second"] = result["steps_per_second"]
        record["sim_cpu_us_per_step"] = result["sim_cpu_s"] / steps * 1e6
        total = warmup + steps
        cpus = [r["cpu_s"] for r in agent_rows if r.get("states")]
        if cpus:
            record["agent_cpu_us_per_step"] = sum(cpus) / len(cpus) / total * 1e6
        record["resends"] = result.get("resends", 0)
        one = next((r for r in agent_rows if r.get("id") == 1 and r.get("first_state_wall")), None)
        if one is not None:
            record["agent1_window"] = (one["first_state_wall"], one["last_state_wall"], one["states"])
    return record


def _rows(records: list[dict]) -> list[list[object]]:
    def f(x, fmt):
        return "-" if x is None else format(x, fmt)

    return [
        [
            r["executor"],
            r["traffic"],
            r.get("variant", r["transport"]),
            r.get("serialization", "objects"),
            r["agents"],
            f(r.get("steps_per_second"), ".0f") if r["ok"] else "FAILED",
            f(r.get("discovery_s"), ".2f"),
            f(r.get("sim_cpu_us_per_step"), ".0f"),
            f(r.get("agent_cpu_us_per_step"), ".0f"),
        ]
        for r in records
    ]


HEADERS = (
    "executor",
    "traffic",
    "fast dds",
    "messages",
    "N",
    "steps/s",
    "discovery [s]",
    "sim cpu [us/step]",
    "agent cpu [us/step]",
)


def floor_table(records: list[dict]) -> str:
    return table(HEADERS, _rows(records))


def _median(xs: list[float]) -> float | None:
    xs = sorted(xs)
    if not xs:
        return None
    mid = len(xs) // 2
    return xs[mid] if len(xs) % 2 else (xs[mid - 1] + xs[mid]) / 2


def summarize(records: list[dict]) -> list[dict]:
    """Per (variant, executor, traffic, serialization): the median steps/s, spawn -> matched and
    node -> matched times over the repeats, and the steps/s ratio to the default variant's median
    of the same executor, traffic and serialization."""
    groups: dict[tuple, list[dict]] = {}
    for r in records:
        variant = r.get("variant", r["transport"])
        key = (variant, r["executor"], r["traffic"], r.get("serialization", "objects"))
        groups.setdefault(key, []).append(r)
    rows = []
    for key, rs in groups.items():
        ok = [r for r in rs if r["ok"]]
        rows.append(
            {
                "variant": key[0],
                "executor": key[1],
                "traffic": key[2],
                "serialization": key[3],
                "runs": len(rs),
                "failed": len(rs) - len(ok),
                "steps_per_second": _median([r["steps_per_second"] for r in ok]),
                "all_steps_per_second": [r.get("steps_per_second") for r in rs],
                "spawn_to_ready_s": _median([r["spawn_to_ready_s"] for r in rs if "spawn_to_ready_s" in r]),
                "discovery_s": _median([r["discovery_s"] for r in rs if r.get("discovery_s") is not None]),
            }
        )
    base = {(r["executor"], r["traffic"], r["serialization"]): r for r in rows if r["variant"] == "default"}
    for r in rows:
        b = base.get((r["executor"], r["traffic"], r["serialization"]))
        if b and b["steps_per_second"] and r["steps_per_second"]:
            r["vs_default"] = r["steps_per_second"] / b["steps_per_second"]
    return rows


def summary_table(rows: list[dict]) -> str:
    def f(x, fmt):
        return "-" if x is None else format(x, fmt)

    return table(
        (
            "fast dds",
            "executor",
            "messages",
            "runs",
            "steps/s (median)",
            "vs default",
            "each run [steps/s]",
            "spawn -> matched [s]",
            "node -> matched [s]",
        ),
        [
            [
                r["variant"],
                r["executor"],
                r["serialization"],
                r["runs"] if not r["failed"] else f"{r['runs']} ({r['failed']} FAILED)",
                f(r["steps_per_second"], ".0f"),
                f(r.get("vs_default"), ".2f"),
                " ".join("-" if x is None else f"{x:.0f}" for x in r["all_steps_per_second"]),
                f(r["spawn_to_ready_s"], ".2f"),
                f(r["discovery_s"], ".2f"),
            ]
            for r in rows
        ],
    )


_SEND = re.compile(r"(\d+\.\d+) (?:sendto|sendmsg)\(([^\n]*)")
_PORT = re.compile(r"htons\((\d+)\)")


def _is_discovery_port(port: int) -> bool:
    """RTPS well-known ports (spec 9.6.1.1: PB 7400, DG 250, PG 2; d0 0, d1 10, d2 1, d3 11):
    discovery (metatraffic) ports are 7400 + 250 d (+ 10 + 2 p), even; user-data ports
    7401 + 250 d and 7411 + 250 d + 2 p, odd."""
    return port % 2 == 0


def socket_sends_per_step(transport: str, steps: int = 500) -> dict:
    """Agent 1's sendto/sendmsg calls per answered step in a 2-agent echo under strace, counted
    between its first and last answered state (discovery traffic before is left out)."""
    import shutil
    import tempfile

    if shutil.which("strace") is None:
        return {"transport": transport, "ok": False, "error": "strace not installed"}
    with tempfile.TemporaryDirectory() as tmp:
        trace = Path(tmp) / "strace.txt"
        rec = measure_floor(2, steps, "events", "minimal", transport, warmup=0, trace_agent=trace)
        window = rec.get("agent1_window")
        if not rec["ok"] or window is None:
            return {"transport": transport, "ok": False, "error": "echo failed"}
        first, last, states = window
        try:
            sends = [(float(m.group(1)), _PORT.search(m.group(2))) for m in _SEND.finditer(trace.read_text())]
        except OSError:
            return {"transport": transport, "ok": False, "error": "no strace output"}
    window = [port for t, port in sends if first <= t <= last]
    # a send without a port (connected socket) counts as data
    data = sum(1 for port in window if port is None or not _is_discovery_port(int(port.group(1))))
    answered = max(states - 1, 1)
    return {
        "transport": transport,
        "ok": True,
        "steps": answered,
        "send_calls": len(window),
        "send_calls_per_step": len(window) / answered,
        "data_send_calls": data,
        "data_send_calls_per_step": data / answered,
    }


def run(args: argparse.Namespace) -> int:
    steps = args.steps if args.steps is not None else (300 if args.quick else 3000)
    record = {
        **record_header("messaging", args.quick),
        "floors": [],
    }
    if args.repeat < 1:
        raise CliError(f"--repeat must be >= 1, got {args.repeat}")
    variants = args.variant or (list(COMPARE) if args.compare else args.transport or ["default"])
    if args.compare and "default" not in variants:
        variants = ["default", *variants]
    executors = args.executor or (["events"] if args.compare else EXECUTORS)
    serializations = args.serialization or (["raw"] if args.compare else SERIALIZATIONS)
    for _ in range(args.repeat):
        for variant in variants:
            for traffic in args.traffic or ("minimal",):
                for executor in executors:
                    for ser in serializations:
                        record["floors"].append(
                            measure_floor(
                                args.agents,
                                steps,
                                executor,
                                traffic,
                                variant,
                                warmup=20 if args.quick else 50,
                                serialization=ser,
                            )
                        )
    record["summary"] = summarize(record["floors"])
    if args.syscalls:
        record["socket_sends"] = [
            socket_sends_per_step(t, 200 if args.quick else 500)
            for t in (args.variant or args.transport or TRANSPORTS)
        ]
    record["load_after"] = procs.load()
    print(f"== messaging floor: simulator + {args.agents} agent processes, {steps} lockstep steps ==")
    print(floor_table(record["floors"]))
    if len(variants) > 1 or args.repeat > 1:
        print(
            "medians per configuration (vs default: over the default's steps/s, same executor and messages):"
        )
        print(summary_table(record["summary"]))
    print(
        f"(load average {record['load_before']['load_1min']} before, "
        f"{record['load_after']['load_1min']} after, {record['machine']['cores']} cores)"
    )
    if args.syscalls:
        print(
            "agent socket sends per step (strace; to user-data ports: ~1 = UDP carries the command, "
            "~0 = shared memory; all sends include discovery announcements):"
        )
        print(
            table(
                ("fast dds", "steps", "all sends", "data sends", "data sends per step"),
                [
                    [
                        r["transport"],
                        r.get("steps", "-"),
                        r.get("send_calls", r.get("error")),
                        r.get("data_send_calls", "-"),
                        format(r["data_send_calls_per_step"], ".2f")
                        if "data_send_calls_per_step" in r
                        else "-",
                    ]
                    for r in record["socket_sends"]
                ],
            )
        )
    write_json(args.out, record)
    return 0 if all(r["ok"] for r in record["floors"]) else 1


def write_json(path: str | None, record: dict) -> None:
    if not path:
        return
    try:
        Path(path).write_text(json.dumps(record, indent=2) + "\n")
    except OSError as exc:
        raise CliError(f"cannot write {path}: {exc.strerror}") from None
