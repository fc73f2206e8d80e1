"""`ltl-coord run`: run a scenario and write its run directory (events, trajectory, summary).

`--backend inprocess` simulates the whole team in this process with the agents' own functions
(`ltl_coord_core.sim.inprocess`); `--backend ros` (the default) is the distributed run, one ROS 2 node
per agent (`ltl_coord_cli.launch.orchestrate`), in `--mode lockstep` (default, deterministic: equals the
in-process run) or `--mode realtime`. Exit status: 0 when the run kept every invariant, 1 when one
broke (the run directory is still written), 2 for bad input (also a realtime `--rate` above the
budget a short lockstep calibration of the team measured, unless `--force-rate`:
`ltl_coord_cli.launch.rate_budget`); ros backend also 3 when a process died, an agent stopped answering or,
with `--on-overload stop`, realtime agents fell behind (named in the message), 130 on Ctrl-C.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import re
import sys
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path

from ltl_coord_cli.commands.budget_args import add_budget_arguments, budget_from_args
from ltl_coord_cli.commands.scenario_arg import load_scenario_arg
from ltl_coord_cli.errors import CliError
from ltl_coord_cli.outputs.run_output import StagedRunDir
from ltl_coord_core.sim.overload import DEFAULT_RESPONSE, HELD_AGE_MAX, OVERLOAD_RESPONSES

MAX_RATE = 1e3  # [1] the simulator's `rate` parameter range
MAX_HELD_AGE = 1e6  # [s] sim: the simulator's `held_age_max` parameter range
RATE_AUTO = "auto"  # --rate: the calibration chooses

DEFAULT_FOXGLOVE = "127.0.0.1:8765"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run a scenario (distributed or in-process) and write its run directory",
        description="Run SCENARIO (default: the paper's section IV scenario) and write "
        "events.jsonl, trajectory.npz and summary.json into the run directory, then the figures, "
        "the animation and report.html (`ltl-coord report`). Exit status 1 if "
        "an invariant broke (collision, connectivity break, non-finite state, hybrid conflict).",
    )
    p.add_argument(
        "scenario", nargs="?", metavar="SCENARIO", help="scenario YAML file (default: scenarios/paper.yaml)"
    )
    p.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help="simulated time [s] (default: the scenario's simulation.duration)",
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        help="run directory (default: runs/<timestamp>-<scenario-name>/); must not exist or be "
        "empty unless --overwrite",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a non-empty --out directory (only once the new run is complete)",
    )
    add_budget_arguments(p)
    p.add_argument(
        "--backend",
        choices=("ros", "inprocess"),
        default="ros",
        help="ros: one ROS 2 node per agent (default); inprocess: the whole team in this process",
    )
    p.add_argument(
        "--mode",
        choices=("lockstep", "realtime"),
        default="lockstep",
        help="ros backend: lockstep (default; every step waits for every agent's "
        "command, deterministic) or realtime (the simulator follows the wall clock and "
        "holds the latest command)",
    )
    p.add_argument(
        "--rate",
        type=_rate_arg,
        default=1.0,
        metavar="X",
        help="realtime mode: simulated seconds per wall second (default 1); checked first "
        "against a short lockstep calibration of the team (refused above half the rate it "
        "reached); auto: 1, or the highest rate the calibration allows when that is lower",
    )
    p.add_argument(
        "--force-rate",
        action="store_true",
        help="realtime mode: no calibration, run at --rate even above this machine's budget",
    )
    p.add_argument(
        "--on-overload",
        choices=OVERLOAD_RESPONSES,
        default=None,
        help="realtime mode, when agents miss more than 20%% of the steps over the last "
        "2 s (a warning line above 5%%): slow (default) lowers the rate to what they "
        "answer and raises it again once they keep up; stop ends the run naming them (exit 3)",
    )
    p.add_argument(
        "--held-age",
        type=float,
        default=None,
        metavar="S",
        help="realtime mode: sim time an agent's newest command is held when no newer one came; "
        "older, its robot brakes on the failsafe law the command carries (default 0.05 s). Longer rides "
        "out the pauses of a shared machine's scheduler; a stale command is applied meanwhile",
    )
    p.add_argument(
        "--step-timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="wall time an agent may be silent before the run stops naming it: in "
        "lockstep, to answer a step; in realtime, between two of its commands "
        "(default 10 s)",
    )
    p.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="SPEC",
        help="ros backend, repeatable: inject a fault. kill-agent:ID@T[,restart-after:S] "
        "sends SIGKILL to agent ID at sim time T [s] and, with restart-after, starts it "
        "again S wall seconds later (it resumes exactly: lockstep result unchanged); "
        "kill-sim@T kills the simulator at sim time T; "
        "partition:ID@T,for:S (--hosts netns) drops every datagram on agent ID's link from "
        "sim time T for S wall seconds; "
        "stall-agent:ID@T+D, stall-agents:ID,ID@T+D, stall-all@T+D, stall-sim@T+D stop those "
        "processes (SIGSTOP) at sim time T and continue them D wall seconds later; "
        "events:delay=S,drop=P,dup=P,reorder=P,seed=N (any subset) makes every agent "
        "delay (uniform in [0, S] s, S <= 1), lose (P < 1; its events are re-published), "
        "duplicate and reorder the goal events it receives",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument(
        "--record",
        action="store_true",
        help="ros backend: record every topic of the run to RUN_DIR/run.mcap (ROS 2 bag, MCAP)",
    )
    p.add_argument(
        "--record-mb",
        type=float,
        default=256.0,
        metavar="MB",
        help="bound on trajectory.npz [MiB] (default 256): a longer run keeps every step for about "
        "half of it, then every stride-th step with exact per-window extremes",
    )
    p.add_argument(
        "--no-plot",
        action="store_true",
        help="do not write the figures, the animation and the report at the end of the run",
    )
    p.add_argument(
        "--no-animation",
        action="store_true",
        help="do not make the animation (RUN_DIR/plots/team.mp4 or .gif) at the end of the run",
    )
    p.add_argument(
        "--foxglove",
        nargs="?",
        const=DEFAULT_FOXGLOVE,
        metavar="HOST:PORT",
        help="ros backend: serve the live team to Foxglove over the Foxglove WebSocket "
        f"protocol at HOST:PORT (default {DEFAULT_FOXGLOVE}), from a bridge node of its own",
    )
    p.add_argument(
        "--team-key",
        metavar="FILE",
        help="ros backend: sign and check every message with this team key file (ltl-coord keys new; "
        "default: a fresh key made for the run)",
    )
    p.add_argument(
        "--strict",
        action="store_true",
        help="ros backend: stop the run with exit 1 at the first message refused by the team key "
        "(default: refuse it, count it and run on)",
    )
    p.add_argument(
        "--sros2-keystore",
        metavar="DIR",
        help="ros backend: also run every node in its SROS2 enclave /ltl_coord/<node> of keystore DIR "
        "(needs a Fast DDS with the DDS Security plugins)",
    )
    p.add_argument(
        "--hosts",
        choices=("local", "netns"),
        default="local",
        help="ros backend: local (default) runs every node on this machine; netns runs each node "
        "on its own virtual host (network namespace, private /dev/shm, UDP over a bridge on "
        "198.18.0.0/24; needs root)",
    )
    p.add_argument(
        "--discovery",
        choices=("auto", "localhost", "server", "subnet", "static"),
        default="auto",
        help="ros backend: how the nodes find each other: localhost (Fast DDS simple discovery on "
        "127.0.0.1, at most 32 participants), server (a Fast DDS discovery server started with the "
        "run), subnet or static (--hosts netns: multicast, or unicast to every host); auto "
        "(default): localhost while the team fits it, else server; subnet on virtual hosts",
    )
    p.add_argument(
        "--discovery-port",
        type=int,
        metavar="PORT",
        help="--discovery server: the server's UDP port (default: a free one of 7300..7399, leased)",
    )
    p.add_argument(
        "--static-peers",
        action="store_true",
        help="--hosts netns: discovery by unicast to every host (ROS_STATIC_PEERS), multicast off",
    )
    p.add_argument(
        "--loss",
        type=float,
        default=0.0,
        metavar="P",
        help="--hosts netns: drop P %% of the UDP datagrams on every host's link, both directions "
        "(nftables; default 0)",
    )
    p.set_defaults(func=run)


def default_run_dir(scenario_name: str, now: datetime | None = None) -> Path:
    """`runs/<UTC timestamp>-<scenario name>/`, with a numeric suffix if it already exists."""
    stamp = (now or datetime.now(UTC)).strftime("%Y%m%d-%H%M%S")
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", scenario_name) or "scenario"
    base = Path("runs") / f"{stamp}-{safe}"
    candidate, k = base, 2
    while candidate.exists():
        candidate = base.with_name(f"{base.name}-{k}")
        k += 1
    return candidate


def _progress_line(p) -> str:
    last = "none"
    if p.last_event is not None:
        e = p.last_event
        services = ",".join(sorted(e.services)) or "-"
        last = f"agent {e.agent} at {e.point} [{services}] t={e.time:.2f}s"
    return (
        f"run: t = {p.sim_time:8.2f} / {p.duration:g} s  goals {p.goals_reached}  "
        f"last goal: {last}  ({p.wall_time:.1f} s wall)"
    )


def _print_summary(summary: dict, out_dir: Path) -> None:
    print(f"run directory: {out_dir}")
    print(f"backend {summary['backend']}, scenario {summary['scenario_name']}, seed {summary['seed']}")
    sps = summary.get("steps_per_second")
    print(
        f"simulated {summary['sim_time']:.2f} s in {summary['steps']} control steps, "
        f"wall {summary['wall_time']:.2f} s" + (f" ({sps:.0f} steps/s)" if sps else "")
    )
    print(f"goals reached: {summary['goals_reached']}")
    for g in summary["goal_times"]:
        print(f"  turn {g['turn']}: agent {g['agent']} at {g['point']}, t = {g['time']:.2f} s")
    for agent, word in summary["behaviours"].items():
        shown = " ".join("{" + ",".join(letter) + "}" for letter in word) or "(nothing yet)"
        print(f"  behaviour of agent {agent}: {shown}")
    clearance = summary["min_clearance"]
    ratio = summary["max_edge_ratio"]
    print(
        "min clearance: "
        + (f"{clearance:.4f} m" if isinstance(clearance, float) else "n/a")
        + ", max initial-edge length / d_con: "
        + (f"{ratio:.4f}" if isinstance(ratio, float) else "n/a")
    )
    print(
        f"collisions: {len(summary['collisions'])}, connectivity breaks: "
        f"{len(summary['connectivity_breaks'])}, non-finite: {len(summary['non_finite'])}, "
        f"hybrid violations: {len(summary['hybrid_violations'])}"
    )
    for agent, spans in sorted((summary.get("failsafe_intervals") or {}).items(), key=lambda kv: int(kv[0])):
        shown = ", ".join(
            f"t = {s['start']:.2f} s for {s['duration']:.2f} s, {1000 * s['distance']:.1f} mm travelled"
            for s in spans[:3]
        )
        more = f" and {len(spans) - 3} more" if len(spans) > 3 else ""
        print(f"  agent {agent} braked on its failsafe law {len(spans)} time(s): {shown}{more}")


def _plot(args: argparse.Namespace, out_dir: Path) -> None:
    if not args.no_plot:
        from ltl_coord_cli.commands.report import outputs_after_run

        outputs_after_run(out_dir, animation=not args.no_animation)


def foxglove_address(text: str) -> tuple[str, int]:
    """(host, port) of `--foxglove HOST:PORT` (or `:PORT`, host 127.0.0.1); CliError when the text
    is malformed or the port cannot be bound now (in use, not allowed)."""
    import socket

    host, sep, port_text = text.rpartition(":")
    if not sep or not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise CliError(
            f"--foxglove {text!r}: expected HOST:PORT with a port in 1..65535, e.g. {DEFAULT_FOXGLOVE}"
        )
    host = host.strip("[]") or "127.0.0.1"
    port = int(port_text)
    try:
        with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            probe.bind((host, port))
    except OSError as exc:
        reason = exc.strerror or exc
        raise CliError(f"--foxglove {text!r}: cannot listen on {host}:{port} ({reason})") from None
    return host, port


def run(args: argparse.Namespace) -> int:
    from ltl_coord_cli.outputs.run_output import stage_run_dir
    from ltl_coord_core.scenario import DURATION

    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise CliError(f"--duration must be a positive number of seconds, got {args.duration:g}")
    for flag, given in (
        ("--force-rate", args.force_rate),
        ("--on-overload", args.on_overload is not None),
        ("--held-age", args.held_age is not None),
    ):
        if given and (args.backend != "ros" or args.mode != "realtime"):
            raise CliError(f"{flag} needs --mode realtime (ros backend)")
    if args.duration is not None and args.duration > DURATION[1]:
        raise CliError(
            f"--duration must be at most {DURATION[1]:g} s (the scenario limit), got {args.duration:g}"
        )
    if args.out is not None and not args.out:
        raise CliError("--out: an empty path is not a run directory")
    if not (math.isfinite(args.record_mb) and args.record_mb >= 1):
        raise CliError(f"--record-mb: must be a number of MiB >= 1, got {args.record_mb:g}")
    scenario = load_scenario_arg(args.scenario)
    if args.foxglove is not None and args.backend != "ros":
        raise CliError(f"--foxglove: the live view needs --backend ros (got --backend {args.backend})")
    _check_hosts(args)
    if args.backend == "ros":
        _check_team(args, len(scenario.agents))
    elif args.discovery != "auto" or args.discovery_port is not None:
        flag = "--discovery" if args.discovery != "auto" else "--discovery-port"
        raise CliError(f"{flag} needs --backend ros (got --backend {args.backend})")
    _process_faults(args, scenario)  # a bad --fault spec fails here, before planning and starting
    _event_faults(args)
    _slow_steps(args, scenario)
    if args.duration is not None and args.duration < scenario.simulation.control_period:
        raise CliError(
            f"--duration {args.duration:g} s is shorter than one control period "
            f"({scenario.simulation.control_period:g} s)"
        )
    from ltl_coord_core.ltl.errors import LtlSyntaxError
    from ltl_coord_core.ltl.planner import NoPlanError, PlanInputError
    from ltl_coord_core.planning import plan_team
    from ltl_coord_core.sim.inprocess import run_inprocess

    try:
        plans = plan_team(scenario, budget=budget_from_args(args))
    except (NoPlanError, PlanInputError, LtlSyntaxError) as exc:
        raise CliError(f"planning failed: {exc}") from None
    out_dir = Path(args.out) if args.out else default_run_dir(scenario.name)
    if args.backend == "ros":
        return _run_ros(args, scenario, out_dir)
    staged = stage_run_dir(out_dir, args.overwrite)
    progress = None if args.quiet else (lambda p: print(_progress_line(p), file=sys.stderr, flush=True))
    with _write_errors(staged):
        result = run_inprocess(
            scenario,
            duration=args.duration,
            out_dir=staged.staging,
            plans=plans,
            progress=progress,
            record_bytes=_record_bytes(args),
        )
        staged.commit()
    _print_summary(result.summary, out_dir)
    _plot(args, out_dir)
    if not result.ok:
        reason = result.message or result.summary.get("stop_reason") or "invariant violated"
        raise CliError(
            f"invariant violated: {reason}; run directory {out_dir} written", code=result.exit_code
        )
    return 0


def _record_bytes(args: argparse.Namespace) -> int:
    """--record-mb as bytes."""
    return int(args.record_mb * 2**20)


def _check_hosts(args: argparse.Namespace) -> None:
    """--hosts/--static-peers/--loss consistent, and virtual hosts possible here (before planning)."""
    if args.hosts == "netns" and args.backend != "ros":
        raise CliError(f"--hosts netns needs --backend ros (got --backend {args.backend})")
    for flag, given in (("--static-peers", args.static_peers), ("--loss", args.loss != 0)):
        if given and args.hosts != "netns":
            raise CliError(f"{flag} needs --hosts netns")
    if not (math.isfinite(args.loss) and 0 <= args.loss < 100):
        raise CliError(f"--loss must be a percentage in [0, 100), got {args.loss:g}")
    if args.hosts == "netns":
        from ltl_coord_cli.launch.fault_spec import Partition, parse_fault
        from ltl_coord_cli.launch.hosts import check_support

        cuts = any(isinstance(parse_fault(text), Partition) for text in args.fault)
        check_support(need_nft=args.loss > 0 or cuts)


def _check_team(args: argparse.Namespace, agents: int) -> None:
    """--discovery resolved (`auto` by the team's size) into args.discovery, its port checked
    free, and the team's size against what that discovery and this host's memory allow
    (`ltl_coord_cli.launch.team_size`); CliError before anything starts."""
    from ltl_coord_cli.launch.discovery import check_mode, check_port, resolve_mode
    from ltl_coord_cli.launch.team_size import check_ros_team, ros_participants

    foxglove = args.foxglove is not None
    check_mode(args.discovery, args.hosts, args.static_peers)
    participants = ros_participants(agents, args.record, foxglove)
    args.discovery = resolve_mode(args.discovery, args.hosts, args.static_peers, participants)
    if args.discovery_port is not None:
        if args.discovery != "server":
            raise CliError(f"--discovery-port needs --discovery server (this run: {args.discovery})")
        if args.hosts != "netns":  # a virtual host's ports are its own
            check_port(args.discovery_port)
    check_ros_team(agents, args.record, foxglove=foxglove, discovery=args.discovery)


def _event_faults(args: argparse.Namespace) -> str:
    """The agents' `event_faults` parameter from the `--fault events:...` spec ('' = none)."""
    from ltl_coord_cli.launch.fault_spec import EventFaultSpec, parse_fault

    specs = [f for f in (parse_fault(text) for text in args.fault) if isinstance(f, EventFaultSpec)]
    if len(specs) > 1:
        raise CliError(f"--fault {specs[1].spec!r}: event faults are already given by {specs[0].spec!r}")
    if specs and args.backend != "ros":
        raise CliError(f"--fault {specs[0].spec!r}: event faults need --backend ros")
    return specs[0].parameter if specs and specs[0].faults.active else ""


def _slow_steps(args: argparse.Namespace, scenario) -> tuple[tuple[int, float], ...]:
    """(agent id, step [s]) of the `--fault slow-agent:...` specs, checked against the scenario."""
    from ltl_coord_cli.launch.fault_spec import SlowAgent, check_faults, parse_fault

    specs = [f for f in (parse_fault(text) for text in args.fault) if isinstance(f, SlowAgent)]
    if specs and args.backend != "ros":
        raise CliError(f"--fault {specs[0].spec!r}: a slow agent needs --backend ros")
    check_faults(specs, (a.id for a in scenario.agents), args.step_timeout)
    seen: dict[int, str] = {}
    for f in specs:
        if f.agent_id in seen:
            raise CliError(
                f"--fault {f.spec!r}: agent {f.agent_id} is already slowed by {seen[f.agent_id]!r}"
            )
        seen[f.agent_id] = f.spec
    return tuple((f.agent_id, f.step) for f in specs)


def _process_faults(args: argparse.Namespace, scenario) -> tuple:
    """The kill-agent/kill-sim/partition faults of `--fault`, checked against the scenario and
    options (`ltl_coord_cli.launch.fault_spec`); CliError naming the spec before anything starts."""
    from ltl_coord_cli.launch.fault_spec import (
        KillAgent,
        KillSimulator,
        Partition,
        Stall,
        check_faults,
        parse_fault,
    )

    faults = [parse_fault(text) for text in args.fault]
    process = tuple(f for f in faults if isinstance(f, KillAgent | KillSimulator | Partition | Stall))
    if process and args.backend != "ros":
        raise CliError(f"--fault {process[0].spec!r}: process and link faults need --backend ros")
    cut = next((f for f in process if isinstance(f, Partition)), None)
    if cut is not None and args.hosts != "netns":
        raise CliError(f"--fault {cut.spec!r}: a partition needs --hosts netns (a link of its own)")
    if math.isfinite(args.step_timeout) and args.step_timeout > 0:
        check_faults(process, (a.id for a in scenario.agents), args.step_timeout)
    return process


def _rate_arg(text: str) -> float | str:
    """--rate: a number, or `auto` (chosen by the calibration)."""
    if text == RATE_AUTO:
        return RATE_AUTO
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a number or {RATE_AUTO}, got {text!r}") from None


def _check_rate(args: argparse.Namespace, options, period: float) -> float:
    """Realtime: the rate to run at. A number is refused above the budget of a short lockstep
    calibration of the same team (`ltl_coord_cli.launch.rate_budget`), unless --force-rate; `auto` is 1
    or the budget's highest rate when that is lower."""
    if args.force_rate:
        if not args.quiet:
            print(f"run: --rate {args.rate:g} not checked (--force-rate)", file=sys.stderr, flush=True)
        return float(args.rate)
    from ltl_coord_cli.launch.rate_budget import CalibrationError, calibrate, refusal

    if not args.quiet:
        print(
            "run: calibrating the realtime budget (a short lockstep run of the team)",
            file=sys.stderr,
            flush=True,
        )
    try:
        budget = calibrate(options, period)
    except CalibrationError as exc:
        raise CliError(f"the realtime calibration failed: {exc} (--force-rate skips it)", code=3) from None
    auto = args.rate == RATE_AUTO
    rate = min(1.0, budget.max_rate) if auto else float(args.rate)
    message = None if auto else refusal(rate, budget)
    if message is not None:
        raise CliError(message)
    if not args.quiet:
        print(
            f"run: calibration {budget.steps_per_second:.0f} steps/s in lockstep ({budget.wall:.1f} s): "
            f"--rate up to {budget.max_rate:.2f}, "
            + (f"auto: running at {rate:.2f}" if auto else f"asked {rate:g}"),
            file=sys.stderr,
            flush=True,
        )
    return rate


@contextlib.contextmanager
def _write_errors(staged: StagedRunDir) -> Iterator[None]:
    """An OSError the choice of --out causes (no space, read-only) as one line naming --out."""
    from ltl_coord_cli.outputs.run_output import write_error

    try:
        yield
    except OSError as exc:
        error = write_error(staged, exc)
        if error is None:
            raise
        raise error from None


def _team_key_arg(path: str | None) -> Path | None:
    """--team-key FILE checked now (owner-only mode, format), so a bad file starts nothing."""
    if path is None:
        return None
    from ltl_coord_core.auth.keyfile import KeyFileError, read_key_file

    try:
        read_key_file(path)
    except KeyFileError as exc:
        raise CliError(f"--team-key {exc}") from None
    return Path(path).resolve()


def _keystore_arg(path: str | None) -> Path | None:
    """--sros2-keystore DIR: a directory, and a Fast DDS that can use it (one line otherwise)."""
    if path is None:
        return None
    from ltl_coord_cli.launch.sros2 import fastdds_library, missing_plugins

    if not Path(path).is_dir():
        raise CliError(f"--sros2-keystore {path}: not a directory")
    lib = fastdds_library()
    missing = missing_plugins(lib)
    if missing:
        raise CliError(
            f"--sros2-keystore {path}: the Fast DDS here ({lib.name if lib else 'not found'}) was built "
            f"without the DDS Security plugins ({', '.join(missing)}), so SROS2 enclaves cannot be "
            "used; every message is still signed with the run's team key (HMAC)"
        )
    return Path(path).resolve()


def _run_ros(args: argparse.Namespace, scenario, out_dir: Path) -> int:
    """The distributed run (`ltl_coord_cli.launch.orchestrate`): simulator + one process per agent; in
    realtime the rate is checked first, before the run directory is created (a refused rate
    leaves none)."""
    from dataclasses import replace

    from ltl_coord_cli.launch.options import RunOptions
    from ltl_coord_cli.launch.orchestrate import run_distributed
    from ltl_coord_cli.launch.team_size import startup_timeout
    from ltl_coord_cli.outputs.run_output import stage_run_dir
    from ltl_coord_core.exit_codes import ExitCode
    from ltl_coord_core.sim import rundir

    if args.rate == RATE_AUTO:
        if args.mode != "realtime":
            raise CliError(f"--rate {RATE_AUTO} needs --mode realtime")
        if args.force_rate:
            raise CliError(f"--rate {RATE_AUTO} is chosen by the calibration that --force-rate skips")
    elif not (math.isfinite(args.rate) and 0 < args.rate <= MAX_RATE):
        raise CliError(f"--rate must be a positive number up to {MAX_RATE:g}, got {args.rate:g}")
    if args.held_age is not None and not (
        math.isfinite(args.held_age) and 0 <= args.held_age <= MAX_HELD_AGE
    ):
        raise CliError(f"--held-age must be between 0 and {MAX_HELD_AGE:g} s, got {args.held_age:g}")
    if not (math.isfinite(args.step_timeout) and args.step_timeout > 0):
        raise CliError(f"--step-timeout must be a positive number of seconds, got {args.step_timeout:g}")
    foxglove = foxglove_address(args.foxglove) if args.foxglove is not None else None
    team_key_file = _team_key_arg(args.team_key)
    keystore = _keystore_arg(args.sros2_keystore)
    options = RunOptions(
        scenario=Path(scenario.path).resolve(),
        agent_ids=tuple(a.id for a in scenario.agents),
        out_dir=out_dir.resolve(),
        duration=args.duration if args.duration is not None else scenario.simulation.duration,
        mode=args.mode,
        rate=1.0 if args.rate == RATE_AUTO else args.rate,
        on_overload=args.on_overload or DEFAULT_RESPONSE,
        held_age_max=HELD_AGE_MAX if args.held_age is None else args.held_age,
        step_timeout=args.step_timeout,
        progress=not args.quiet,
        record=args.record,
        record_bytes=_record_bytes(args),
        faults=_process_faults(args, scenario),
        event_faults=_event_faults(args),
        slow_steps=_slow_steps(args, scenario),
        budget=budget_from_args(args),
        foxglove=foxglove,
        hosts=args.hosts,
        startup_timeout=startup_timeout(len(scenario.agents)),
        static_peers=args.discovery == "static",
        discovery=args.discovery,
        discovery_port=args.discovery_port,
        loss=args.loss,
        team_key_file=team_key_file,
        strict=args.strict,
        sros2_keystore=keystore,
    )
    if args.mode == "realtime":
        options = replace(options, rate=_check_rate(args, options, scenario.simulation.control_period))
    staged = stage_run_dir(out_dir, args.overwrite)
    with _write_errors(staged):
        outcome = run_distributed(replace(options, out_dir=staged.staging.resolve()))
        staged.commit()
    for line in outcome.faults:
        print(line)
    summary_path = out_dir / rundir.SUMMARY_FILE
    summary = rundir.read_summary(out_dir) if summary_path.exists() else None
    if summary is not None:
        _print_summary(summary, out_dir)
        print(
            f"mode {summary.get('mode')}, real-time factor "
            + (f"{summary['real_time_factor']:.2f}" if summary.get("real_time_factor") else "n/a")
            + f", late commands {summary.get('late_commands')}, missing commands "
            f"{summary.get('missing_commands')}; logs: {out_dir}/*.log"
        )
        if summary.get("rate_requested") is not None:
            print(
                f"rate asked {summary['rate_requested']:g}, lowest {summary['rate_min']:.3g}, final "
                f"{summary['rate_final']:.3g} ({summary['slowdowns']} slow-downs, on overload "
                f"{summary['on_overload']}); {summary['expired_commands']} held commands expired "
                f"(older than {summary['held_age_max']:g} s: the failsafe law)"
                + (
                    f"; behind: {', '.join(f'agent_{a}' for a in summary['overloaded_agents'])}"
                    if summary["overloaded_agents"]
                    else ""
                )
            )
        _plot(args, out_dir)
    if outcome.cause and summary is not None and summary.get("overloaded_agents") and outcome.sim_code == 3:
        raise CliError(
            f"realtime run stopped: {summary.get('stop_reason')}; run directory {out_dir} written",
            code=outcome.exit_code,
        )
    if outcome.cause:
        raise CliError(
            f"distributed run failed: {outcome.cause}"
            + (f"; partial run directory {out_dir}" if summary is not None else ""),
            code=outcome.exit_code,
        )
    if outcome.exit_code == ExitCode.VIOLATION or (summary is not None and not summary.get("ok")):
        reason = (summary or {}).get("stop_reason") or "invariant violated"
        raise CliError(
            f"invariant violated: {reason}; run directory {out_dir} written", code=ExitCode.VIOLATION
        )
    return outcome.exit_code
