"""`ltl-coord bench endurance` (in-process): its per-window table agrees with the run directory it
writes, which it decimates under a small bound; bad arguments are one line, exit 2."""

from __future__ import annotations

import json

import pytest

from ltl_coord_cli.main import main
from ltl_coord_core.sim import rundir


def test_windows_agree_with_the_run_directory(tmp_path, capsys):
    out = tmp_path / "run"
    figures = tmp_path / "figures.json"
    code = main(
        ["bench", "endurance", "--duration", "60", "--window", "20", "--record-mb", "1", "--out", str(out),
         "--json", str(figures)]
    )  # fmt: skip
    printed = capsys.readouterr().out
    assert code == 0, printed
    f = json.loads(figures.read_text())
    s = rundir.read_summary(out)
    windows = f["windows"]
    assert [(w["start"], w["end"]) for w in windows] == [(0.0, 20.0), (20.0, 40.0), (40.0, 60.0)]
    assert sum(w["goals"] for w in windows) == s["goals_reached"] >= 1
    # the bench's own monitor over the exchanges and the run's monitor (one sub-step per period)
    assert min(w["min_clearance"] for w in windows) == pytest.approx(s["min_clearance"], abs=1e-12)
    assert max(w["max_edge_ratio"] for w in windows) == pytest.approx(s["max_edge_ratio"], abs=1e-12)
    assert max(w["a_hat_max"] for w in windows) == pytest.approx(s["a_hat_max"], abs=1e-12)
    assert s["record"]["decimated"] and f["record"] == s["record"]
    assert f["disk_bytes"] == sum(p.stat().st_size for p in out.iterdir() if p.is_file())
    assert (out / rundir.TRAJECTORY_FILE).stat().st_size <= 2**20
    assert f["violations"] == 0 and "[       0,       20) s  goals" in printed


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--duration", "-1"], "--duration: must be a positive number"),
        (["--window", "nan"], "--window: must be a positive number"),
        (["--record-mb", "0.001"], "--record-mb: a record bound of"),
    ],
)
def test_bad_arguments(args, words, capsys, tmp_path):
    code = main(["bench", "endurance", "--duration", "10", "--out", str(tmp_path / "o"), *args])
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], err
