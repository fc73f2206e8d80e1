"""Realtime runs of a team that cannot keep up (`ltl_coord_core.sim.overload`, `ltl-coord run`).

The overload is made machine-independent by the rate: 50 sim seconds per wall second is 5,000
control steps per second, far above what any host serves this stack (the bare messaging floor of
the README is under 2,000 steps/s), so the team falls behind at once on a fast or a slow machine.
The team is the fast-events one with d_con 8 m and no gravity (the passive zero-force command of
an expired held command lets an agent coast; under the paper scenario's gravity it would fall).
"""

from __future__ import annotations

import re
import time

import pytest

from cli_run import ROOT, start_run
from ltl_coord_core.sim import rundir

pytestmark = pytest.mark.integration

FAST_WIDE = ROOT / "tests" / "data" / "fast_events_wide.yaml"
IMPOSSIBLE_RATE = "50"  # [1] 5,000 steps/s
DURATION = "8"  # [s] sim


def _run(tmp_path, *args: str) -> tuple[int, str, str, float, dict | None]:
    out = tmp_path / "run"
    t0 = time.monotonic()
    cli = start_run(str(FAST_WIDE), "--no-plot", "--mode", "realtime", "--out", str(out), *args)
    stdout, stderr = cli.communicate(timeout=600)
    wall = time.monotonic() - t0
    summary = rundir.read_summary(out) if (out / rundir.SUMMARY_FILE).exists() else None
    return cli.returncode, stdout, stderr, wall, summary


def test_slow_lowers_the_rate_keeps_the_invariants_and_reports_the_real_time_factor(tmp_path):
    code, _stdout, stderr, wall, s = _run(
        tmp_path, "--rate", IMPOSSIBLE_RATE, "--force-rate", "--duration", DURATION
    )
    assert code == 0, stderr
    assert s is not None and s["ok"] and s["on_overload"] == "slow"
    assert not (s["collisions"] or s["connectivity_breaks"] or s["non_finite"] or s["hybrid_violations"])
    assert s["steps"] == round(float(DURATION) / 0.01)
    assert s["slowdowns"] >= 1 and s["rate_min"] < float(IMPOSSIBLE_RATE) and s["overloaded_agents"]
    # honest accounting: the factor is sim time over the simulator's wall time, which is part of
    # the wall time this test measured around the whole command (start-up included)
    assert s["real_time_factor"] == pytest.approx(s["sim_time"] / s["wall_time"], rel=1e-9)
    assert s["wall_time"] < wall
    assert s["sim_time"] / wall < s["real_time_factor"]
    # the rate history accounts for the sim time: over the last rate segment (if it lasted a
    # second or more) the sim time advanced at that segment's rate
    last_wall, last_step, last_rate = s["rate_changes"][-1]
    if s["wall_time"] - last_wall >= 1.0:
        achieved = (s["steps"] - last_step) * 0.01 / (s["wall_time"] - last_wall)
        assert achieved == pytest.approx(last_rate, rel=0.15)
    assert s["real_time_factor"] < max(c[2] for c in s["rate_changes"][1:]) * 1.15
    # the user saw it happen: a warning line on the progress stream, the shares, the summary line
    assert re.search(r"run: warning: \d+\.\d% of the commands missing", stderr), stderr
    assert "--force-rate" in stderr  # the rate was not checked, and the run said so
    print(
        f"slow: rate {IMPOSSIBLE_RATE} -> min {s['rate_min']:.3g}, final {s['rate_final']:.3g}, "
        f"{s['slowdowns']} slow-downs, real-time factor {s['real_time_factor']:.3f} over "
        f"{s['wall_time']:.1f} s wall, missing {s['missing_commands']}, late {s['late_commands']}, "
        f"expired {s['expired_commands']}"
    )


def test_stop_ends_the_run_with_exit_3_naming_the_agents_before_any_violation(tmp_path):
    code, _stdout, stderr, _wall, s = _run(
        tmp_path,
        *("--rate", IMPOSSIBLE_RATE, "--force-rate", "--duration", DURATION, "--on-overload", "stop"),
        *("--held-age", "0.08"),
    )
    assert code == 3, stderr
    assert s is not None and s["on_overload"] == "stop" and s["overloaded_agents"]
    assert s["held_age_max"] == pytest.approx(0.08)  # 8 periods of 0.01 s: the simulator got it
    assert not (s["collisions"] or s["connectivity_breaks"] or s["non_finite"] or s["hybrid_violations"])
    line = stderr.strip().splitlines()[-1]
    assert line.startswith("ltl-coord run: error: realtime run stopped: "), stderr
    named = [int(a) for a in re.findall(r"agent_(\d+)", line)]
    assert named and set(named) <= {1, 2, 3} and set(s["overloaded_agents"]) >= set(named)
    assert "fell behind" in s["stop_reason"]
    assert s["sim_time"] < float(DURATION)
    print(f"stop: {line}")


def test_a_rate_above_the_budget_is_refused_with_the_highest_rate_measured(tmp_path):
    code, _stdout, stderr, wall, s = _run(tmp_path, "--rate", "1000", "--duration", "5")
    assert code == 2 and s is None
    errors = [ln for ln in stderr.splitlines() if ln.startswith("ltl-coord run: error:")]
    assert len(errors) == 1, stderr
    m = re.search(
        r"--rate 1000 needs 100000 steps/s, but this machine served (\d+) steps/s of this "
        r"team in lockstep \(rate ([\d.]+), 300 calibration steps\): the highest --rate it "
        r"can hold is ([\d.]+) \(50% of that\); --force-rate runs anyway",
        errors[0],
    )
    assert m, errors[0]
    served, measured, highest = int(m[1]), float(m[2]), float(m[3])
    assert measured == pytest.approx(served * 0.01, abs=0.01)
    assert highest == pytest.approx(measured / 2, abs=0.01)
    assert not (tmp_path / "run" / "simulator.log").exists()  # the realtime run never started
    print(f"refused: {errors[0]} ({wall:.1f} s with the calibration)")


def test_a_rate_within_the_budget_runs_after_the_calibration(tmp_path):
    """0.05 sim seconds per wall second is 5 steps/s: within the budget of any host that runs the team."""
    code, _stdout, stderr, wall, s = _run(tmp_path, "--rate", "0.05", "--duration", "0.5")
    assert code == 0, stderr
    m = re.search(
        r"run: calibration (\d+) steps/s in lockstep \(([\d.]+) s\): --rate up to ([\d.]+), "
        r"asked 0.05",
        stderr,
    )
    assert m, stderr
    assert float(m[3]) >= 0.05 and s is not None and s["ok"] and s["rate_requested"] == 0.05
    assert float(m[2]) < wall
    print(f"calibration: {m[1]} steps/s, took {m[2]} s of the run's {wall:.1f} s")


def test_rate_auto_runs_at_one_or_at_the_highest_rate_the_calibration_allows(tmp_path):
    code, _stdout, stderr, _wall, s = _run(tmp_path, "--rate", "auto", "--duration", "0.5")
    assert code == 0, stderr
    m = re.search(
        r"run: calibration (\d+) steps/s in lockstep \(([\d.]+) s\): --rate up to ([\d.]+), "
        r"auto: running at ([\d.]+)",
        stderr,
    )
    assert m, stderr
    highest, chosen = float(m[3]), float(m[4])
    # the rule from the calibration's own figure: the wall clock's pace when it fits, else the budget
    assert chosen == pytest.approx(min(1.0, highest), abs=0.005)
    assert s is not None and s["ok"] and s["rate_requested"] == pytest.approx(chosen, abs=0.005)
    print(f"auto: calibration {m[1]} steps/s, up to {highest}, ran at {s['rate_requested']:.3f}")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--rate", "fast"), "argument --rate: a number or auto, got 'fast'"),
        (
            ("--rate", "auto", "--force-rate"),
            "--rate auto is chosen by the calibration that --force-rate skips",
        ),
    ],
)
def test_a_bad_rate_is_one_line_exit_2(tmp_path, args, message):
    code, _stdout, stderr, _wall, s = _run(tmp_path, *args, "--duration", "0.5")
    assert code == 2 and s is None
    assert message in stderr.strip().splitlines()[-1], stderr
