"""`ltl-coord bench process`: what one agent process costs in realtime mode at 100 Hz control.

Runs the scenario (default the paper's) distributed in realtime mode at rate 1 (its 100 Hz control
follows the wall clock) and samples every process with psutil while time runs: CPU share of one
core (CPU time used / wall time over the sampled window, 100 % = one full core), peak resident
memory (the kernel's high-water mark VmHWM, and the largest RSS sampled during the run), and the
same for the simulator for comparison. The target is <= 10 % of one core per agent.

    ltl-coord bench process [SCENARIO] [--duration S] [--interval S] [--quick] [--out FILE]
"""

from __future__ import annotations

import argparse
import tempfile
import threading
import time
from pathlib import Path

from ltl_coord_cli.bench import processes as procs
from ltl_coord_cli.bench.measure import record_header, table
from ltl_coord_cli.bench.messaging import write_json
from ltl_coord_cli.bench.team_run import distributed_run, load

HELP = "per-process cost in realtime mode at 100 Hz: CPU share of a core, peak RSS (psutil)"
TARGET_CPU_PERCENT = 10.0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?", help="scenario YAML (default: the paper scenario)")
    p.add_argument(
        "--duration", type=float, metavar="S", help="simulated = wall time [s] (default 60, --quick 8)"
    )
    p.add_argument(
        "--interval", type=float, default=0.5, metavar="S", help="sampling period [s] (default 0.5)"
    )
    p.add_argument("--quick", action="store_true", help="short run (smoke test)")
    p.add_argument("--out", metavar="FILE", help="also write the figures as JSON to FILE")


def _hwm_bytes(pid: int) -> int | None:
    """Peak resident set size of `pid` since it started (VmHWM) [B]."""
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


class Sampler:
    """Samples the CPU times and RSS of the children (and their descendants) on a thread."""

    def __init__(self, interval: float, skip: float = 1.0) -> None:
        self.interval = interval
        self.skip = skip  # [s] after the start not counted (the first steps, plan publishing)
        self.stop = threading.Event()
        self.thread: threading.Thread | None = None
        self.first: dict[str, tuple[float, float]] = {}
        self.last: dict[str, tuple[float, float]] = {}
        self.max_rss: dict[str, int] = {}
        self.hwm: dict[str, int] = {}

    def start(self, children) -> None:
        import psutil

        self.procs = {}
        for c in children:
            try:
                self.procs[c.name] = psutil.Process(c.popen.pid)
            except psutil.Error:
                pass
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()

    def _sample(self, name: str, p) -> None:
        import psutil

        try:
            family = [p] + p.children(recursive=True)
            cpu = sum(sum(q.cpu_times()[:2]) for q in family)
            rss = sum(q.memory_info().rss for q in family)
            hwm = sum(h for h in (_hwm_bytes(q.pid) for q in family) if h)
        except psutil.Error:
            return
        now = time.monotonic()
        self.first.setdefault(name, (now, cpu))
        self.last[name] = (now, cpu)
        self.max_rss[name] = max(self.max_rss.get(name, 0), rss)
        self.hwm[name] = max(self.hwm.get(name, 0), hwm)

    def _loop(self) -> None:
        if self.stop.wait(self.skip):
            return
        while not self.stop.is_set():
            for name, p in self.procs.items():
                self._sample(name, p)
            self.stop.wait(self.interval)

    def finish(self) -> dict[str, dict]:
        self.stop.set()
        if self.thread is not None:
            self.thread.join(timeout=5.0)
        out = {}
        for name, (t1, c1) in self.last.items():
            t0, c0 = self.first[name]
            if t1 - t0 <= 0:
                continue
            out[name] = {
                "cpu_percent_of_core": 100.0 * (c1 - c0) / (t1 - t0),
                "window_s": t1 - t0,
                "peak_rss_mib": self.hwm[name] / 2**20,
                "max_sampled_rss_mib": self.max_rss[name] / 2**20,
            }
        return out


def measure(scenario, duration: float, interval: float, quick: bool = False) -> dict:
    record = {
        **record_header("process", quick),
        "scenario": scenario.name,
        "rate": 1.0,
        "control_hz": 1.0 / scenario.simulation.control_period,
        "duration_s": duration,
    }
    sampler = Sampler(interval)
    with tempfile.TemporaryDirectory(prefix="bench-process-") as tmp:
        record["run"] = distributed_run(
            scenario, duration, Path(tmp) / "run", mode="realtime", rate=1.0, on_started=sampler.start
        )
        # the orchestrator stops the agents once the simulator exits: sample until then
    record["processes"] = sampler.finish()
    agents = [v for k, v in record["processes"].items() if k.startswith("agent_")]
    if agents:
        record["agent_cpu_percent_mean"] = sum(a["cpu_percent_of_core"] for a in agents) / len(agents)
        record["agent_cpu_percent_max"] = max(a["cpu_percent_of_core"] for a in agents)
        record["agent_peak_rss_mib_max"] = max(a["peak_rss_mib"] for a in agents)
        record["target_cpu_percent"] = TARGET_CPU_PERCENT
    record["load_after"] = procs.load()
    return record


def print_record(record: dict) -> None:
    print(
        f"== per-process cost: {record['scenario']}, realtime mode at {record['control_hz']:g} Hz control, "
        f"{record['duration_s']:g} s =="
    )
    r = record["run"]
    if r.get("blocked"):
        print(f"BLOCKED: {r['blocked']}")
    elif not r.get("ok"):
        print(f"run FAILED (exit {r.get('exit_code')}): {r.get('cause')}")
    rows = [
        [
            name,
            f"{v['cpu_percent_of_core']:.1f}",
            f"{v['peak_rss_mib']:.0f}",
            f"{v['max_sampled_rss_mib']:.0f}",
            f"{v['window_s']:.1f}",
        ]
        for name, v in sorted(record["processes"].items())
    ]
    print(
        table(
            ("process", "CPU [% of one core]", "peak RSS [MiB]", "max sampled RSS [MiB]", "window [s]"), rows
        )
    )
    if "agent_cpu_percent_mean" in record:
        print(
            f"agent mean {record['agent_cpu_percent_mean']:.1f} %, "
            f"max {record['agent_cpu_percent_max']:.1f} % of one core (target <= {TARGET_CPU_PERCENT:g} %)"
        )
    if r.get("ok"):
        print(
            f"run: {r['steps']} steps in {r['wall_s']:.2f} s wall, "
            f"real-time factor {r['real_time_factor']:.3f}"
        )
    print(
        f"(load average {record['load_before']['load_1min']} before, "
        f"{record['load_after']['load_1min']} after, {record['machine']['cores']} cores)"
    )


def run(args: argparse.Namespace) -> int:
    scenario = load(args.scenario)
    duration = args.duration if args.duration is not None else (8.0 if args.quick else 60.0)
    record = measure(scenario, duration, args.interval, quick=args.quick)
    print_record(record)
    write_json(args.out, record)
    return 0 if record["run"].get("ok") and record["processes"] else 1
