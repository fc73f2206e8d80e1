"""Records that stay bounded for any duration (`ltl_coord_core.sim.record_plan`): a run over its
size bound keeps a decimated trajectory and the exact per-window extremes. The oracle is the same
run recorded whole: its rows at the kept times, and its per-window minima and maxima reduced here
with numpy, must be what the decimated record holds. The checker passes the decimated run and
rejects copies whose extremes were doctored."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from ltl_coord_cli.main import main
from ltl_coord_core.sim import rundir
from ltl_coord_core.sim.inprocess import run_inprocess
from ltl_coord_core.sim.record_plan import plan_record

DURATION = 80.0  # [s] of the paper run: agent 1's goal at 44.48 s, in the decimated part
BOUND = 1_500_000  # [bytes]: the full record is about 4.9 MB


@pytest.fixture(scope="module")
def runs(scenario, plans, tmp_path_factory):
    whole = tmp_path_factory.mktemp("whole")
    small = tmp_path_factory.mktemp("decimated")
    full = run_inprocess(scenario, duration=DURATION, out_dir=whole, plans=plans, record_bytes=None)
    part = run_inprocess(scenario, duration=DURATION, out_dir=small, plans=plans, record_bytes=BOUND)
    return full, whole, part, small


def test_the_decimated_record_is_under_its_bound_and_says_how(runs):
    full, whole, part, small = runs
    record = part.summary["record"]
    assert record["decimated"] and record["stride"] > 1 and record["max_bytes"] == BOUND
    assert (small / rundir.TRAJECTORY_FILE).stat().st_size <= BOUND
    assert (whole / rundir.TRAJECTORY_FILE).stat().st_size > 3 * BOUND
    assert full.summary["record"]["decimated"] is False
    traj = rundir.read_trajectory(small)
    assert len(traj["time"]) == record["rows"] and len(traj["window_start"]) == record["windows"]
    assert record["full_rate_until"] < part.events[0].time  # the first goal is in the decimated part


def test_kept_rows_are_the_whole_records_rows(runs):
    _, whole, part, small = runs
    w = rundir.read_trajectory(whole)
    d = rundir.read_trajectory(small)
    record = part.summary["record"]
    t_ns = np.round(w["time"] * 1e9).astype(np.int64)
    window_ns = round(record["window"] * 1e9)
    event_ns = {round(e.time * 1e9) for e in part.events}
    keep = (t_ns < round(record["full_rate_until"] * 1e9)) | (t_ns % window_ns == 0)
    keep |= np.isin(t_ns, list(event_ns))
    keep[-1] = True
    for key in ("time", "x", "v", "u", "a_hat", "mode", "kappa", "plan_index", "goal_distance", "beta_col"):
        np.testing.assert_array_equal(d[key], w[key][keep], err_msg=key)


def test_window_extremes_are_the_whole_records_per_window_extremes(runs, scenario):
    _, whole, part, small = runs
    w = rundir.read_trajectory(whole)
    d = rundir.read_trajectory(small)
    width = part.summary["record"]["window"]
    index = np.floor(w["time"] / width + 1e-9).astype(int)
    windows = len(d["window_start"])
    assert index.max() == windows - 1
    np.testing.assert_allclose(d["window_start"], np.arange(windows) * width, rtol=0, atol=1e-12)
    radii = {a.id: a.radius for a in scenario.agents}
    d_con = {a.id: a.d_con for a in scenario.agents}
    cols = {int(i): c for c, i in enumerate(w["agent_ids"])}
    x = w["x"]
    clearance = np.stack(
        [np.linalg.norm(x[:, cols[i]] - x[:, cols[j]], axis=1) - radii[i] - radii[j] for i, j in w["pairs"]],
        1,
    ).min(axis=1)
    ratio = np.stack(
        [
            np.linalg.norm(x[:, cols[i]] - x[:, cols[j]], axis=1) / min(d_con[i], d_con[j])
            for i, j in w["initial_edges"]
        ],
        1,
    ).max(axis=1)
    a_abs = np.abs(w["a_hat"]).max(axis=1)
    for key, per_row, reduce in (
        ("window_min_clearance", clearance, np.minimum),
        ("window_max_edge_ratio", ratio, np.maximum),
        ("window_max_abs_a_hat", a_abs, np.maximum),
    ):
        expected = np.full(windows, np.inf if reduce is np.minimum else -np.inf)
        reduce.at(expected, index, per_row)
        # the paper run integrates one sub-step per period: the monitor saw exactly these samples
        np.testing.assert_allclose(d[key], expected, rtol=1e-12, atol=1e-12, err_msg=key)
    s = part.summary
    assert s["min_clearance"] == pytest.approx(clearance.min(), abs=1e-12)
    assert s["max_edge_ratio"] == pytest.approx(ratio.max(), abs=1e-12)
    assert s["a_hat_max"] == pytest.approx(a_abs.max(), abs=0)


def test_the_decimated_run_has_the_whole_runs_figures(runs):
    full, _, part, _ = runs
    for key in (
        "goal_times",
        "min_clearance",
        "max_edge_ratio",
        "a_hat_max",
        "a_hat_final",
        "steps",
        "sim_time",
    ):
        assert part.summary[key] == full.summary[key], key


def _check(capsys, run_dir: Path) -> tuple[int, str]:
    code = main(["check", str(run_dir)])
    out, _ = capsys.readouterr()
    return code, out


def _edit(run_dir: Path, edit) -> None:
    path = run_dir / rundir.TRAJECTORY_FILE
    with np.load(path) as data:
        arrays = {k: data[k].copy() for k in data.files}
    edit(arrays)
    np.savez(path, **arrays)


def _summary(run_dir: Path, **changes) -> None:
    path = run_dir / rundir.SUMMARY_FILE
    s = json.loads(path.read_text())
    s.update(changes)
    path.write_text(json.dumps(s))


def test_checker_passes_the_decimated_run(runs, capsys):
    code, out = _check(capsys, runs[3])
    assert code == 0, out
    assert "summary matches the record        PASS" in out


def test_checker_rejects_a_doctored_smallest_clearance(runs, capsys, tmp_path):
    """The closest approach made to look safer, in its window and in the summary alike."""
    target = tmp_path / "run"
    shutil.copytree(runs[3], target)
    s = runs[2].summary
    lifted = s["min_clearance"] + 0.5

    def lift(a):
        w = int(np.argmin(a["window_min_clearance"]))
        a["window_min_clearance"][w] = lifted

    _edit(target, lift)
    _summary(target, min_clearance=lifted)
    code, out = _check(capsys, target)
    assert code == 1
    assert "summary matches the record        FAIL" in out


def test_checker_rejects_a_doctored_window_in_the_decimated_part(runs, capsys, tmp_path):
    """A window past full rate whose extreme contradicts the one sample kept of it."""
    target = tmp_path / "run"
    shutil.copytree(runs[3], target)
    full_until = runs[2].summary["record"]["full_rate_until"]

    def lower(a):
        w = int(np.flatnonzero(a["window_start"] > full_until + 1.0)[0])
        a["window_max_abs_a_hat"][w] = 0.5 * a["window_max_abs_a_hat"][w]

    _edit(target, lower)
    code, out = _check(capsys, target)
    assert code == 1
    assert "window_max_abs_a_hat" in out


def test_checker_rejects_a_summary_that_claims_more_than_the_windows(runs, capsys, tmp_path):
    target = tmp_path / "run"
    shutil.copytree(runs[3], target)
    _summary(target, a_hat_max=runs[2].summary["a_hat_max"] * 0.9)
    code, out = _check(capsys, target)
    assert code == 1 and "a_hat_max" in out


def test_plan_keeps_any_length_under_the_bound():
    row = 613  # [bytes] one exchange of the paper team
    for steps in (10**5, 10**7, 10**9):
        plan = plan_record(steps, 10_000_000, row, 256 * 2**20)
        full_rows = plan.full_until_ns // 10_000_000
        rows = full_rows + (steps - full_rows) // plan.stride + 1
        windows = steps // plan.stride + 1
        assert rows * row + windows * 32 <= 256 * 2**20
    with pytest.raises(ValueError):
        plan_record(10**6, 10_000_000, row, 10_000)


def test_checker_rejects_an_estimate_beyond_its_bound(runs, capsys, tmp_path):
    target = tmp_path / "run"
    shutil.copytree(runs[3], target)
    s = runs[2].summary
    bars = dict(s["adaptation"]["a_bar"])
    assert s["adaptation"]["law"] == "projection" and bars["1"] == 8.0
    bars["1"] = s["a_hat_final"]["1"] / 2
    _summary(target, adaptation={"law": "projection", "a_bar": bars})
    code, out = _check(capsys, target)
    assert code == 1 and "agent 1: a recorded a_hat" in out and "exceeds its bound" in out
