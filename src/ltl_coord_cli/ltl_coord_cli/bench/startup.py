"""`ltl-coord bench startup`: where a distributed run's start-up time goes, per Fast DDS profile.

For the paper team and generated teams of N agents (`ltl_coord_core.scenario_gen`, seed 1), a
short orchestrated lockstep run (`ltl_coord_cli.launch.orchestrate.run_distributed`, 0.2 s simulated)
measures processes spawned -> the simulator's time started, split at each process's "ready" log
line (the simulator's "waiting for /simulator/start", an agent's plan line: Python imports,
planning and endpoint creation done): spawned -> last process ready is start-up CPU, last ready ->
started is discovery. Also the CPU each process used until the start (from /proc). Profiles:
"team" (what the orchestrator sets, `ltl_coord_ros/fastdds/team.xml`) and "default" (a profile
file without any setting, `bench/fastdds/no_settings.xml`: Fast DDS's defaults). Discovery
(`--discovery`, repeatable; default localhost): the simple localhost discovery or the run's own
discovery server (`ltl_coord_cli.launch.discovery`; its process is not in the CPU per process),
each combination in turn within one invocation. Each run is its own process, since Fast DDS
reads the profile once per process (the orchestrator's observer node).

    ltl-coord bench startup [--agents N ...] [--profile P ...] [--discovery D ...] [--repeat R] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from importlib import resources
from pathlib import Path

from ltl_coord_cli.bench import processes as procs
from ltl_coord_cli.bench.measure import record_header, table
from ltl_coord_cli.bench.messaging import write_json
from ltl_coord_cli.errors import CliError

HELP = "start-up of a distributed run: spawn -> ready (CPU) -> started (discovery), per Fast DDS profile"
PROFILES = ("default", "team")
NO_SETTINGS = Path(str(resources.files("ltl_coord_cli.bench") / "fastdds" / "no_settings.xml"))
_STAMP = re.compile(r"\[(\d+\.\d+)\]")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--agents",
        action="append",
        type=int,
        metavar="N",
        help="a generated team of N agents (repeatable; default: the paper team only)",
    )
    p.add_argument("--profile", action="append", choices=PROFILES, help="(repeatable; default both)")
    p.add_argument(
        "--discovery",
        action="append",
        choices=("localhost", "server"),
        help="(repeatable; default localhost)",
    )
    p.add_argument("--repeat", type=int, default=3, metavar="R", help="runs per team and profile (default 3)")
    p.add_argument("--out", metavar="FILE", help="also write the figures as JSON to FILE")


def measure_once(agents: int | None, profile: str, discovery: str = "localhost") -> dict:
    """One start-up in this process (`agents` None: the paper team); the figures of the module doc."""
    from ltl_coord_cli.launch.dds import DDS_PROFILE_VARIABLES
    from ltl_coord_cli.launch.options import RunOptions
    from ltl_coord_cli.launch.orchestrate import run_distributed
    from ltl_coord_core.scenario import default_scenario_path, load_scenario
    from ltl_coord_core.scenario_gen import GeneratorOptions, write_scenario

    if profile == "default":
        os.environ.update({k: str(NO_SETTINGS) for k in DDS_PROFILE_VARIABLES})
    with tempfile.TemporaryDirectory(prefix="bench-startup-") as tmp:
        if agents is None:
            scenario = load_scenario(default_scenario_path())
        else:
            scenario = write_scenario(
                Path(tmp) / f"n{agents}.yaml", agents, 1, GeneratorOptions(duration=1.0)
            )
        out = Path(tmp) / "run"
        assert scenario.path is not None  # loaded or written from a file
        marks: dict = {}

        def started(children) -> None:
            marks["started"] = time.time()
            tick = os.sysconf("SC_CLK_TCK")
            cpu = {}
            for c in children:
                try:
                    fields = Path(f"/proc/{c.popen.pid}/stat").read_text().rsplit(")", 1)[1].split()
                except OSError:
                    continue
                cpu[c.name] = (int(fields[11]) + int(fields[12])) / tick  # utime + stime [s]
            marks["cpu"] = cpu

        options = RunOptions(
            scenario=Path(scenario.path).resolve(),
            agent_ids=tuple(a.id for a in scenario.agents),
            out_dir=out,
            duration=0.2,
            progress=False,
            step_timeout=60.0,
            discovery=discovery,
        )
        spawned = time.time()
        outcome = run_distributed(options, on_started=started)
        ready = _ready_times(out)
    row: dict = {"team": "paper" if agents is None else f"generated {agents}", "profile": profile}
    row["discovery"] = discovery
    row.update(agents=len(scenario.agents), ok="started" in marks and outcome.exit_code in (0, 1))
    if row["ok"] and ready:
        last = max(ready.values())
        row["spawn_to_last_ready_s"] = last - spawned
        row["last_ready_to_started_s"] = marks["started"] - last
        row["spawn_to_started_s"] = marks["started"] - spawned
        cpus = list(marks.get("cpu", {}).values())
        if cpus:
            row["cpu_per_process_s"] = sum(cpus) / len(cpus)
    else:
        row["cause"] = outcome.cause or "no ready lines in the logs"
    return row


def _ready_times(run_dir: Path) -> dict[str, float]:
    """Wall time of each process's ready line in its log (RCUTILS stamps [s])."""
    ready: dict[str, float] = {}
    for log in run_dir.glob("*.log"):
        for line in log.read_text(errors="replace").splitlines():
            m = _STAMP.search(line)
            if m is None:
                continue
            sim = log.stem == "simulator" and "waiting for" in line
            agent = log.stem.startswith("agent_") and " task " in line and " plan " in line
            if sim or agent:
                ready.setdefault(log.stem, float(m.group(1)))
    return ready


def _one_in_child(agents: int | None, profile: str, timeout: float, discovery: str = "localhost") -> dict:
    cmd = [sys.executable, "-m", "ltl_coord_cli.bench.startup", "--one", profile, discovery]
    if agents is not None:
        cmd.append(str(agents))
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"profile": profile, "agents": agents, "ok": False, "cause": f"over {timeout:g} s"}
    rows = [json.loads(ln) for ln in proc.stdout.splitlines() if ln.startswith("{")]
    return (
        rows[-1] if rows else {"profile": profile, "agents": agents, "ok": False, "cause": proc.stderr[-200:]}
    )


def run(args: argparse.Namespace) -> int:
    if args.repeat < 1 or any(n < 1 for n in args.agents or ()):
        raise CliError("--repeat and --agents must be >= 1")
    teams: list[int | None] = [None, *(args.agents or ())]
    record = {**record_header("startup", False), "runs": []}
    for _ in range(args.repeat):
        for team in teams:
            for profile in args.profile or PROFILES:
                for discovery in args.discovery or ["localhost"]:
                    timeout = 120.0 + 5.0 * (team or 5)
                    record["runs"].append(_one_in_child(team, profile, timeout, discovery))
    record["load_after"] = procs.load()

    def f(x):
        return "-" if x is None else f"{x:.2f}"

    print("== start-up of a distributed run (spawned -> last process ready -> time started) ==")
    print(
        table(
            (
                "team",
                "profile",
                "discovery",
                "spawned -> last ready [s]",
                "last ready -> started [s]",
                "total [s]",
                "cpu/process [s]",
            ),
            [
                [
                    r.get("team", "?"),
                    r["profile"],
                    r.get("discovery", "localhost"),
                    f(r.get("spawn_to_last_ready_s")),
                    f(r.get("last_ready_to_started_s")),
                    f(r.get("spawn_to_started_s")) if r.get("ok") else "FAILED: " + r.get("cause", "")[:60],
                    f(r.get("cpu_per_process_s")),
                ]
                for r in record["runs"]
            ],
        )
    )
    print(
        f"(load average {record['load_before']['load_1min']} before, "
        f"{record['load_after']['load_1min']} after, {record['machine']['cores']} cores)"
    )
    write_json(args.out, record)
    return 0 if all(r.get("ok") for r in record["runs"]) else 1


if __name__ == "__main__":
    # `python -m ltl_coord_cli.bench.startup --one PROFILE DISCOVERY [N]`: one measurement, one JSON line
    if len(sys.argv) >= 4 and sys.argv[1] == "--one":
        n = int(sys.argv[4]) if len(sys.argv) > 4 else None
        print(json.dumps(measure_once(n, sys.argv[2], sys.argv[3])), flush=True)
        sys.exit(0)
    sys.exit(2)
