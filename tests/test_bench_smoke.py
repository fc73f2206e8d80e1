"""Smoke tests of the ROS benchmarks: the messaging floor runs end to end through the CLI and
writes JSON of the documented shape; Fast DDS lets 20 processes on this host discover each other.
No timing assertions: figures are only checked to be present and positive."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.integration


def _cli(*args: str, timeout: float) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    return subprocess.run(
        [sys.executable, "-m", "ltl_coord_cli.main", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        cwd=ROOT,
    )


def test_messaging_floor_writes_positive_figures(tmp_path):
    out = tmp_path / "floor.json"
    proc = _cli(
        "bench",
        "messaging",
        "--quick",
        "--agents",
        "3",
        "--steps",
        "300",
        "--executor",
        "single",
        "--executor",
        "events",
        "--serialization",
        "objects",
        "--serialization",
        "raw",
        "--serialization",
        "tagged",
        "--out",
        str(out),
        timeout=120,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    record = json.loads(out.read_text())
    assert record["kind"] == "messaging"
    assert record["machine"]["cores"] >= 1
    floors = record["floors"]
    assert [(f["executor"], f["serialization"]) for f in floors] == [
        (executor, serialization)
        for executor in ("single", "events")
        for serialization in ("objects", "raw", "tagged")
    ]
    for f in floors:
        assert f["ok"] is True
        assert f["agents"] == 3 and f["steps"] == 300
        # every agent ends at the (signed, with tags) stop observation and reports its CPU
        for key in (
            "steps_per_second",
            "wall_s",
            "discovery_s",
            "sim_cpu_us_per_step",
            "agent_cpu_us_per_step",
        ):
            assert f[key] > 0, key
        assert f["steps_per_second"] == pytest.approx(300 / f["wall_s"])
    assert "steps/s" in proc.stdout and "events" in proc.stdout and "raw" in proc.stdout


def test_distributed_bench_measures_the_tags_in_pairs_launched_in_turn(tmp_path):
    """The run, then pairs of runs with and without tags at the same time: each pair's ratio and the
    cost are recomputed here from the pair's steps/s."""
    out = tmp_path / "distributed.json"
    proc = _cli(
        "bench", "distributed", "--quick", "--no-floor", "--duration", "0.2",
        "--tag-pairs", "2", "--tag-duration", "0.5", "--out", str(out),
        timeout=240,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    record = json.loads(out.read_text())
    assert record["run"]["ok"] and record["run"]["authenticated"] is True
    assert record["tag_pair_failures"] == []
    pairs = record["tag_pairs"]
    assert [p["first"] for p in pairs] == ["on", "off"]
    for p in pairs:
        for key in (
            "on_steps_per_second",
            "off_steps_per_second",
            "on_cpu_us_per_step",
            "off_cpu_us_per_step",
        ):
            assert p[key] > 0, key
        assert p["ratio"] == pytest.approx(p["on_steps_per_second"] / p["off_steps_per_second"])
    ratios = sorted(p["on_steps_per_second"] / p["off_steps_per_second"] for p in pairs)
    assert record["tag_cost"] == pytest.approx(1 - (ratios[0] + ratios[1]) / 2)
    assert "cost of the tags" in proc.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--tag-pairs", "-1"], "--tag-pairs must be 0 or more, got -1"),
        (["--tag-duration", "0"], "--tag-duration must be a positive number of seconds, got 0"),
        (["--tag-duration", "nan"], "--tag-duration must be a positive number of seconds, got nan"),
    ],
)
def test_distributed_bench_refuses_a_bad_tag_pair_argument(args, message):
    proc = _cli("bench", "distributed", *args, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [f"ltl-coord bench: error: {message}"]
    assert proc.stdout == ""


def _cmdline(p: psutil.Process) -> str:
    try:
        return " ".join(p.cmdline())
    except psutil.Error:  # gone or a zombie by now
        return ""


def test_the_pairs_teams_stop_when_the_benchmark_is_killed():
    """SIGKILL leaves the benchmark no chance to clean up: each pair's run stops its own team."""
    bench = subprocess.Popen(
        [sys.executable, "-m", "ltl_coord_cli.main", "bench", "distributed", "--quick", "--no-floor",
         "--duration", "0.2", "--tag-pairs", "1", "--tag-duration", "1000"],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while True:
            assert bench.poll() is None, "the benchmark ended before its pair ran"
            assert time.monotonic() < deadline, "no pair of 2 runs with 6 nodes each started"
            procs = psutil.Process(bench.pid).children(recursive=True)
            runs = [p for p in procs if "ltl_coord_cli.bench.tag_cost" in _cmdline(p)]
            if len(runs) == 2 and len(procs) >= 14:
                break
            time.sleep(0.1)
    finally:
        bench.kill()
        bench.wait()
    _, alive = psutil.wait_procs(procs, timeout=30)  # a pair runs for minutes
    assert alive == [], [_cmdline(p)[:120] for p in alive]


def test_twenty_processes_discover_each_other():
    from ltl_coord_cli.bench.mesh import mesh_discovery

    result = mesh_discovery(20, timeout=45.0)
    assert result["reported"] == 20, result
    assert result["complete"], result
    assert result["min_publishers_matched"] == 19
    assert result["min_subscribers_matched"] == 19


def test_bends_marks_first_worse_than_linear_drop():
    from ltl_coord_cli.bench.scaling import bends

    # 2 -> 5: 100 -> 40 is exactly 1/N (not a bend); 5 -> 10: 40 -> 15 falls faster than 1/N
    assert bends([2, 5, 10], [100.0, 40.0, 15.0]) == 10
    assert bends([2, 5, 10], [100.0, 50.0, 30.0]) is None
    assert bends([2, 5], [100.0, None]) is None
