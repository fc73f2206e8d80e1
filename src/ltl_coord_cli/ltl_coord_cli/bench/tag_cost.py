"""What the message tags cost a distributed run: the team with authentication and the team without,
at the same time, in pairs.

Run one after the other, the two runs of a pair meet different machine states: on a 2-core machine
shared with other work, eight alternating pairs of 100 s runs gave steps/s ratios from 0.79 to 1.05,
a spread wider than the 5 % to be measured. Run at the same time, on their own domains, both teams
meet the same load, and the scheduler gives each about half the cores; a lockstep run is CPU-bound
there, so the ratio of their steps/s is the ratio of their CPU per step, which is what the tags add.
Each team leases a domain of its own (a ROS_DOMAIN_ID set for the benchmark is not passed on: two
teams on one domain would hear each other). The launch order alternates from pair to pair (the team
launched first is matched first). Each run is a child process (`python -m
ltl_coord_cli.bench.tag_cost`) doing `lockstep_run_with_cpu` (`distributed_run`), the path of
`ltl-coord run` with its progress display (to the child's log).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

from ltl_coord_cli.bench.team_run import load, lockstep_run_with_cpu
from ltl_coord_cli.launch.processes import die_with_parent

PAIRS = 6  # pairs in `bench distributed` (--tag-pairs)
DURATION = 100.0  # [s] simulated time of each run of a pair (--tag-duration)
LOG_TAIL = 300  # [characters] of a failed child's log kept in the record


@dataclass(frozen=True)
class TagPair:
    """One pair: steps/s and CPU of all the run's processes per step [us], with tags and without."""

    first: str  # "on" or "off": the run launched first
    on_steps_per_second: float
    off_steps_per_second: float
    on_cpu_us_per_step: float
    off_cpu_us_per_step: float

    @property
    def ratio(self) -> float:
        """Steps/s with tags over steps/s without."""
        return self.on_steps_per_second / self.off_steps_per_second


def cost(pairs: list[TagPair]) -> float:
    """The share of the untagged team's steps/s the tagged one loses: 1 - median pair ratio."""
    return 1.0 - statistics.median(p.ratio for p in pairs)


def _child_cmd(scenario: Path, duration: float, auth: str, messages: str, out: Path) -> list[str]:
    return [
        sys.executable,
        "-m",
        "ltl_coord_cli.bench.tag_cost",
        str(scenario),
        str(duration),
        auth,
        messages,
        str(out),
    ]


def measure_pairs(
    scenario: Path, duration: float, pairs: int, messages: str = "serialized"
) -> tuple[list[TagPair], list[str]]:
    """`pairs` pairs of simultaneous runs; the measured pairs and, for each failed one, why."""
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    done: list[TagPair] = []
    failures: list[str] = []
    with tempfile.TemporaryDirectory(prefix="bench-tag-cost-") as tmp:
        for i in range(pairs):
            order = ("on", "off") if i % 2 == 0 else ("off", "on")
            children = {}
            for auth in order:
                out = Path(tmp) / f"{i}-{auth}.json"
                with open(Path(tmp) / f"{i}-{auth}.log", "wb") as log:
                    children[auth] = (
                        subprocess.Popen(
                            _child_cmd(scenario, duration, auth, messages, out),
                            env=env,
                            stdin=subprocess.DEVNULL,
                            preexec_fn=die_with_parent,  # the run and its team end with the benchmark
                            stdout=log,
                            stderr=subprocess.STDOUT,
                        ),
                        out,
                    )
            figures = {}
            for auth, (popen, out) in children.items():
                popen.wait()
                run = json.loads(out.read_text()) if out.exists() else {}
                if run.get("steps_per_second") and run.get("cpu_us_per_step"):
                    figures[auth] = run
                    continue
                tail = (Path(tmp) / f"{i}-{auth}.log").read_text(errors="replace")[-LOG_TAIL:]
                failures.append(
                    f"pair {i + 1}, tags {auth}: exit {popen.returncode}, "
                    f"{run.get('cause') or 'no figures'}: ...{tail.strip()}"
                )
            if len(figures) == 2:
                on, off = figures["on"], figures["off"]
                done.append(
                    TagPair(
                        first=order[0],
                        on_steps_per_second=on["steps_per_second"],
                        off_steps_per_second=off["steps_per_second"],
                        on_cpu_us_per_step=on["cpu_us_per_step"],
                        off_cpu_us_per_step=off["cpu_us_per_step"],
                    )
                )
    return done, failures


def as_records(pairs: list[TagPair]) -> list[dict]:
    return [{**asdict(p), "ratio": p.ratio} for p in pairs]


def _one_run(argv: list[str]) -> int:
    """Child: one distributed run with (on) or without (off) tags; its figures as JSON to OUT."""
    p = argparse.ArgumentParser(prog="python -m ltl_coord_cli.bench.tag_cost")
    p.add_argument("scenario", type=Path)
    p.add_argument("duration", type=float)
    p.add_argument("auth", choices=("on", "off"))
    p.add_argument("messages")
    p.add_argument("out", type=Path)
    a = p.parse_args(argv)

    run = lockstep_run_with_cpu(load(str(a.scenario)), a.duration, a.messages, authenticate=a.auth == "on")
    a.out.write_text(json.dumps(run))
    return 0 if run.get("ok") else 1


if __name__ == "__main__":
    sys.exit(_one_run(sys.argv[1:]))
