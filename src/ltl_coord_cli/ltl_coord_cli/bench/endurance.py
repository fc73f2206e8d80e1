"""`ltl-coord bench endurance`: the team runs its infinite task for a long time, in-process.

Runs the scenario (default: the paper's) for `--duration` simulated seconds (default 100,000)
and prints, per window of `--window` seconds (default 10,000) as each one ends: the goal events,
the mean and longest time between two consecutive goal events of the team (a gap counts in the
window its later event falls in), each agent's completed suffix cycles (goal events at the last
step of its plan's suffix), the largest a_hat_i, the smallest clearance and the largest
initial-edge ratio at the exchanges, and the holds the agents shortened (shrunk) or could not
shorten enough (saturated). At the end: the violations, the goal cadence of the last window
against the first (ratio of mean gaps), the fewest suffix cycles of an agent, the peak resident
set size of the process and the bytes the run directory takes on disk (its trajectory kept under
`--record-mb`). The run directory is `--out` (kept) or a temporary one (removed after measuring).
Exit status 1 when an invariant broke.

`--backend ros` then runs the same team distributed (one process per agent, lockstep, as
`ltl-coord run`) for the same duration into OUT/ros, prints the same table from its run
directory (holds as totals only: the files do not hold them per window), and compares its goal
events (turn, time, agent, point, services, plan index) with the in-process run's (in OUT/inprocess):
exit status 1 when they differ or an invariant broke in either.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

HELP = "the paper team for a long horizon: goal cadence, bounds and records per window"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?", help="scenario YAML (default: the paper scenario)")
    p.add_argument("--duration", type=float, default=100_000.0, help="simulated time [s] (default 100000)")
    p.add_argument("--window", type=float, default=10_000.0, help="report window [s] (default 10000)")
    p.add_argument(
        "--record-mb",
        type=float,
        default=256.0,
        help="bound on trajectory.npz [MiB] (default 256; the record is decimated past it)",
    )
    p.add_argument(
        "--backend",
        choices=("inprocess", "ros"),
        default="inprocess",
        help="inprocess (default); ros: also the distributed lockstep team, its events compared",
    )
    p.add_argument("--out", help="run directory to keep (must not exist or be empty)")
    p.add_argument("--json", help="also write the figures to this JSON file")


@dataclass
class Window:
    """Figures of one report window [start, end) [s]."""

    start: float
    end: float
    goals: int = 0
    gaps: list[float] = field(default_factory=list)  # [s] between consecutive team goal events
    cycles: dict[int, int] = field(default_factory=dict)  # agent id -> suffix cycles completed
    a_hat_max: float = -math.inf
    min_clearance: float = math.inf  # [m]
    max_edge_ratio: float = -math.inf
    shrunk: int = 0
    saturated: int = 0

    @property
    def mean_gap(self) -> float | None:
        return sum(self.gaps) / len(self.gaps) if self.gaps else None

    def line(self) -> str:
        mean = self.mean_gap
        cycles = " ".join(f"{a}:{n}" for a, n in sorted(self.cycles.items()))
        return (
            f"[{self.start:>8.0f}, {self.end:>8.0f}) s  goals {self.goals:4d}  gap mean "
            + (f"{mean:6.1f} s" if mean is not None else "     - ")
            + (f" longest {max(self.gaps):6.1f} s" if self.gaps else " longest      - ")
            + f"  cycles so far {cycles}  "
            f"a_hat max {self.a_hat_max:7.3f}  min clearance {self.min_clearance:.4f} m  "
            f"max edge ratio {self.max_edge_ratio:.4f}  shrunk {self.shrunk}  saturated {self.saturated}"
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "start": self.start,
            "end": self.end,
            "goals": self.goals,
            "mean_gap": self.mean_gap,
            "longest_gap": max(self.gaps, default=None),
            "suffix_cycles": {str(a): n for a, n in sorted(self.cycles.items())},
            "a_hat_max": self.a_hat_max,
            "min_clearance": self.min_clearance,
            "max_edge_ratio": self.max_edge_ratio,
            "shrunk_steps": self.shrunk,
            "saturated_holds": self.saturated,
        }


def _dir_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def run(args: argparse.Namespace) -> int:
    from ltl_coord_cli.errors import CliError
    from ltl_coord_core.planning import plan_team
    from ltl_coord_core.scenario import ScenarioError, default_scenario_path, load_scenario
    from ltl_coord_core.sim.inprocess import InProcessTeam, result_of
    from ltl_coord_core.sim.monitors import InvariantMonitor

    if not (math.isfinite(args.duration) and args.duration > 0):
        raise CliError(f"--duration: must be a positive number of seconds, got {args.duration!r}")
    if not (math.isfinite(args.window) and args.window > 0):
        raise CliError(f"--window: must be a positive number of seconds, got {args.window!r}")
    if not (math.isfinite(args.record_mb) and args.record_mb > 0):
        raise CliError(f"--record-mb: must be a positive number, got {args.record_mb!r}")
    try:
        scenario = load_scenario(Path(args.scenario) if args.scenario else default_scenario_path())
    except ScenarioError as exc:
        raise CliError(str(exc)) from None
    if args.out:
        out = Path(args.out)
        if out.exists() and (not out.is_dir() or any(out.iterdir())):
            raise CliError(f"--out: {out} exists and is not an empty directory")
    else:
        out = Path(tempfile.mkdtemp(prefix="ltl-endurance-"))
    plans = plan_team(scenario)
    inproc = out / "inprocess" if args.backend == "ros" else out
    team = InProcessTeam(scenario, args.duration, plans)
    sim = team.sim
    try:
        sim.stream_to(inproc, max_bytes=int(args.record_mb * 2**20))
    except ValueError as exc:
        raise CliError(f"--record-mb: {exc}") from None
    last_step = {aid: len(p.prefix) + len(p.suffix) - 1 for aid, p in plans.items()}
    monitor = InvariantMonitor(sim.ids, sim.radii, sim.d_con, sim.initial_edges)
    monitor.observe(sim.time, sim.state)  # the state at t0 counts in the first window
    print(
        f"endurance: {scenario.name}, {args.duration:g} s in-process, windows of {args.window:g} s, "
        f"record under {args.record_mb:g} MiB -> {inproc}",
        flush=True,
    )
    windows: list[Window] = []
    current: Window | None = Window(0.0, min(args.window, sim.duration))
    cycles = {aid: 0 for aid in sim.ids}
    last_goal: float | None = None
    shrunk0 = saturated0 = 0
    wall0 = time.perf_counter()
    while team.running:
        events = team.step()
        if current is None:  # past the end: the last exchange's commands
            continue
        for event in events:
            current.goals += 1
            if last_goal is not None:
                current.gaps.append(event.time - last_goal)
            last_goal = event.time
            if event.plan_index == last_step[event.agent]:
                cycles[event.agent] += 1
        monitor.observe(sim.time, sim.state)
        a_hat = max(agent.core.a_hat for agent in team.agents)
        if a_hat > current.a_hat_max:
            current.a_hat_max = a_hat
        if sim.time >= current.end or not team.running:
            clearance, ratio = monitor.take_window()
            current.min_clearance, current.max_edge_ratio = clearance, ratio
            current.cycles = dict(cycles)
            current.shrunk, shrunk0 = sim.shrunk_steps - shrunk0, sim.shrunk_steps
            current.saturated, saturated0 = sim.saturated_holds - saturated0, sim.saturated_holds
            windows.append(current)
            print(current.line(), flush=True)
            end = current.end
            current = Window(end, min(end + args.window, sim.duration)) if end < sim.duration else None
    wall = time.perf_counter() - wall0
    result = result_of(team, inproc)
    s = result.summary
    disk = _dir_bytes(inproc)
    peak_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # [bytes] (Linux: KiB)
    first, last = windows[0].mean_gap, windows[-1].mean_gap
    cadence = last / first if first and last else None
    fewest = min(cycles.values())
    violations = len(s["collisions"]) + len(s["connectivity_breaks"]) + len(s["non_finite"])
    violations += len(s["hybrid_violations"])
    print(
        f"simulated {s['sim_time']:g} s in {s['steps']} steps, wall {wall:.1f} s "
        f"({s['steps'] / wall:.0f} steps/s); goals {s['goals_reached']}; ok {s['ok']}"
        + (f" ({s['stop_reason']})" if s["stop_reason"] else "")
    )
    print(
        f"violations {violations}; cadence last/first window mean gap "
        + (f"{cadence:.3f}" if cadence is not None else "-")
        + f"; fewest suffix cycles {fewest} ({' '.join(f'{a}:{n}' for a, n in sorted(cycles.items()))}); "
        f"a_hat max {s['a_hat_max']:.4f}"
    )
    record = s["record"]
    print(
        f"peak RSS {peak_rss / 2**20:.1f} MiB; on disk {disk / 1e6:.1f} MB "
        f"(trajectory {'decimated, stride ' + str(record['stride']) if record['decimated'] else 'whole'}, "
        f"{record['rows']} rows)"
    )
    figures: dict[str, Any] = {
        "scenario": s["scenario"],
        "duration": args.duration,
        "window": args.window,
        "windows": [w.to_json() for w in windows],
        "sim_time": s["sim_time"],
        "steps": s["steps"],
        "wall_time": wall,
        "ok": s["ok"],
        "violations": violations,
        "cadence_ratio": cadence,
        "suffix_cycles": {str(a): n for a, n in sorted(cycles.items())},
        "peak_rss_bytes": peak_rss,
        "disk_bytes": disk,
        "record": record,
    }
    ok = bool(s["ok"])
    if args.backend == "ros":
        figures["ros"] = _ros_run(scenario, args, out / "ros", last_step, result.events)
        ok = ok and figures["ros"]["ok"] and figures["ros"]["events_identical"]
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2) + "\n")
    if not args.out:
        shutil.rmtree(out, ignore_errors=True)
    return 0 if ok else 1


def _event_key(e: Any) -> tuple[Any, ...]:
    return (e["turn"], e["time"], e["agent"], e["point"], sorted(e["services"]), e.get("plan_index"))


def _ros_run(
    scenario: Any, args: argparse.Namespace, out: Path, last_step: dict[int, int], events: list
) -> dict:
    """The distributed lockstep team for the same duration; its table from the run directory and
    its events against the in-process run's."""
    import numpy as np

    from ltl_coord_cli.launch.options import RunOptions
    from ltl_coord_cli.launch.orchestrate import run_distributed
    from ltl_coord_core.sim import rundir

    print(f"distributed lockstep team, {args.duration:g} s -> {out}", flush=True)
    options = RunOptions(
        scenario=Path(scenario.path).resolve(),
        agent_ids=tuple(a.id for a in scenario.agents),
        out_dir=out,
        duration=args.duration,
        mode="lockstep",
        progress=False,
        record_bytes=int(args.record_mb * 2**20),
    )
    wall0 = time.perf_counter()
    outcome = run_distributed(options)
    wall = time.perf_counter() - wall0
    if outcome.exit_code not in (0, 1) or not (out / rundir.SUMMARY_FILE).is_file():
        print(f"distributed run failed: exit {outcome.exit_code} {outcome.cause}")
        return {
            "ok": False,
            "events_identical": False,
            "exit_code": outcome.exit_code,
            "cause": outcome.cause,
        }
    s = rundir.read_summary(out)
    ros_events = rundir.read_events(out)
    traj = rundir.read_trajectory(out)
    mine = [_event_key(e.to_json()) for e in events]
    theirs = [_event_key(e) for e in ros_events]
    identical = mine == theirs
    start = 0.0
    cycles = {a.id: 0 for a in scenario.agents}
    last_goal: float | None = None
    times = np.asarray(traj["time"])
    a_hat = np.asarray(traj["a_hat"])
    while start < s["sim_time"]:
        w = Window(start, min(start + args.window, float(s["duration"])))
        for e in ros_events:
            if w.start <= e["time"] < w.end:
                w.goals += 1
                if last_goal is not None:
                    w.gaps.append(e["time"] - last_goal)
                last_goal = e["time"]
                if e.get("plan_index") == last_step[e["agent"]]:
                    cycles[e["agent"]] += 1
        w.cycles = dict(cycles)
        rows = (times >= w.start) & (times < w.end)
        if "window_start" in traj:
            sel = (traj["window_start"] >= w.start) & (traj["window_start"] < w.end)
            w.min_clearance = float(np.min(traj["window_min_clearance"][sel], initial=math.inf))
            w.max_edge_ratio = float(np.max(traj["window_max_edge_ratio"][sel], initial=-math.inf))
            w.a_hat_max = float(np.max(traj["window_max_abs_a_hat"][sel], initial=-math.inf))
        else:  # a record kept whole: the exchanges themselves
            x = np.asarray(traj["x"])[rows]
            col = {int(i): c for c, i in enumerate(traj["agent_ids"])}
            spec = {a.id: a for a in scenario.agents}

            def dist(i: int, j: int, x: np.ndarray = x, col: dict[int, int] = col) -> np.ndarray:
                return np.asarray(np.linalg.norm(x[:, col[i]] - x[:, col[j]], axis=1))

            w.a_hat_max = float(np.nanmax(a_hat[rows], initial=-math.inf))
            w.min_clearance = min(
                (
                    float(np.min(dist(i, j) - spec[i].radius - spec[j].radius, initial=math.inf))
                    for i, j in traj["pairs"]
                ),
                default=math.inf,
            )
            w.max_edge_ratio = max(
                (
                    float(np.max(dist(i, j) / min(spec[i].d_con, spec[j].d_con), initial=-math.inf))
                    for i, j in traj["initial_edges"]
                ),
                default=-math.inf,
            )
        w.shrunk = w.saturated = 0
        print(w.line().split("  shrunk")[0], flush=True)
        start = w.end
    violations = len(s["collisions"]) + len(s["connectivity_breaks"]) + len(s["non_finite"])
    violations += len(s["hybrid_violations"])
    print(
        f"distributed: simulated {s['sim_time']:g} s in {s['steps']} steps, wall {wall:.1f} s; "
        f"goals {s['goals_reached']}; violations {violations}; shrunk {s['shrunk_steps']}, "
        f"saturated {s['saturated_holds']}; on disk {_dir_bytes(out) / 1e6:.1f} MB"
    )
    print(
        "events identical to the in-process run: "
        + ("yes" if identical else f"NO ({len(theirs)} distributed, {len(mine)} in-process)")
    )
    return {
        "ok": bool(s["ok"]),
        "events_identical": identical,
        "violations": violations,
        "wall_time": wall,
        "goals": s["goals_reached"],
        "disk_bytes": _dir_bytes(out),
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="bench-endurance", description=__doc__)
    add_arguments(parser)
    sys.exit(run(parser.parse_args()))
