"""`ltl-coord bench campaign` end to end on a tiny campaign: three rows (local --jobs 1 and 2, the
cluster on virtual hosts), each with runs per minute and the comparison of its per-run figures with
the --jobs 1 row's, which is checked here again from the JSON record. No timing assertions."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from ltl_coord_cli.launch import hosts

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.integration


def test_bench_campaign_prints_three_rows_with_equal_figures(tmp_path):
    out = tmp_path / "bench.json"
    proc = subprocess.run(
        [sys.executable, "-m", "ltl_coord_cli.main", "bench", "campaign", "--runs", "3", "--duration", "1",
         "--agents", "2-3", "--out", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    record = json.loads(out.read_text())
    rows = record["rows"]
    assert [r["row"] for r in rows] == [
        "local cluster, --jobs 1",
        "local cluster, --jobs 2",
        "virtual hosts, scheduler + 2 workers",
    ]
    reason = hosts.unsupported()
    measured = rows if reason is None else rows[:2]
    for r in measured:
        assert r["ok"] and r["figures_equal_jobs1"] and r["runs"] == 3 and r["runs_per_minute"] > 0
        assert r["cpu_s_per_run"] > 0
    assert [r["workers"] for r in measured] == [1, 2, 2][: len(measured)]
    if reason is not None:
        assert rows[2] == {"row": rows[2]["row"], "ok": False, "skipped": reason}
    assert "runs/min" in proc.stdout and "per-run figures = jobs 1" in proc.stdout
