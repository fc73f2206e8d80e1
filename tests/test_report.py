"""The animation and the one-page report of a run (`ltl-coord report`, and the end of `ltl-coord run`).

The report is opened in a real browser (headless Chromium from Debian, over the DevTools
protocol): every image decoded (no broken image), the goal table shows the run's goal events.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from devtools_page import DevtoolsPage, find_chromium
from ltl_coord_cli.main import main

DURATION = "60"  # [s] sim: the paper run's first goal event is at t = 44.5 s


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("report") / "run"
    assert main(["run", "--backend", "inprocess", "--duration", DURATION, "--out", str(out), "--quiet"]) == 0
    return out


def _events(run_dir: Path) -> list[dict]:
    return [json.loads(line) for line in (run_dir / "events.jsonl").read_text().splitlines() if line.strip()]


def test_run_writes_animation_and_self_contained_report(run_dir: Path):
    html = (run_dir / "report.html").read_text()
    assert (run_dir / "plots" / ("team.mp4" if shutil.which("ffmpeg") else "team.gif")).is_file()
    sources = re.findall(r'(?:src|poster|href)="([^"]*)"', html)
    assert sources and all(s.startswith("data:") for s in sources), [s[:40] for s in sources]
    assert "http://" not in html and "https://" not in html
    for name in ("distance_errors.png", "beta_con.png", "beta_col.png", "a_hat.png", "trajectories_3d.png"):
        assert (run_dir / "plots" / name).is_file()
    assert html.count('<img alt="Fig.') == 4


@pytest.mark.skipif(shutil.which("ffprobe") is None, reason="ffmpeg (ffprobe) is not installed")
def test_mp4_is_at_most_30_s_and_under_10_mb(run_dir: Path):
    path = run_dir / "plots" / "team.mp4"
    probe = subprocess.run(
        [
            "ffprobe",
            "-v",
            "error",
            "-show_entries",
            "format=duration:stream=width,height,nb_frames",
            "-of",
            "json",
            str(path),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    info = json.loads(probe.stdout)
    assert 0 < float(info["format"]["duration"]) <= 30.0
    assert path.stat().st_size < 10e6
    stream = info["streams"][0]
    assert (stream["width"], stream["height"]) == (800, 400)


def test_gif_fallback_without_ffmpeg(run_dir: Path, tmp_path: Path):
    from PIL import Image

    from ltl_coord_cli.outputs.animation import GIF_FPS, MAX_SECONDS, animate_run

    anim = animate_run(run_dir, tmp_path, use_ffmpeg=False)
    assert anim.path == tmp_path / "team.gif" and anim.poster.is_file()
    with Image.open(anim.path) as gif:
        frames = gif.n_frames
        frame_ms = gif.info["duration"]
    assert frames == anim.frames <= GIF_FPS * MAX_SECONDS
    assert frames * frame_ms / 1000.0 <= 30.0
    assert anim.path.stat().st_size < 10e6


def test_frame_rows_time_lapse_bounds():
    from ltl_coord_cli.outputs.animation import frame_rows

    t = np.arange(100001) * 0.01  # the 1000 s paper run
    rows = frame_rows(t, 10, 24.0)
    assert len(rows) == 240 and rows[0] == 0 and rows[-1] == 100000
    assert np.all(np.diff(rows) > 0)
    gaps = np.diff(t[rows])
    assert gaps.max() - gaps.min() < 0.011  # evenly spaced in simulated time (to one step)
    short = np.arange(50) * 0.01
    assert list(frame_rows(short, 10, 24.0)) == list(range(50))  # a short run shows every row


def test_report_in_headless_chromium_has_no_broken_image_and_shows_the_goal_table(
    run_dir: Path, tmp_path: Path
):
    chromium = find_chromium()
    if chromium is None:
        pytest.skip("chromium is not installed (scripts/setup installs it with apt-get when run as root)")
    url = (run_dir / "report.html").resolve().as_uri()
    with DevtoolsPage.open(chromium, url, tmp_path / "profile") as page:
        page.wait_for("document.readyState === 'complete'")
        images = page.evaluate("Array.from(document.images).map(i => [i.alt, i.complete, i.naturalWidth])")
        rows = page.evaluate(
            "Array.from(document.querySelectorAll('#goals tbody tr'))"
            ".map(r => Array.from(r.cells).map(c => c.innerText))"
        )
        visible = page.evaluate("document.querySelector('#goals').getBoundingClientRect().height > 0")
        shot = page.screenshot(tmp_path / "report.png")
    assert len(images) >= 5
    broken = [alt for alt, complete, width in images if not complete or width == 0]
    assert broken == []
    events = _events(run_dir)
    assert events, "the run should have reached a goal"
    assert rows == [
        [str(e["turn"]), f"{e['time']:.2f}", str(e["agent"]), e["point"], ", ".join(e["services"])]
        for e in events
    ]
    assert visible
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_report_command_on_a_missing_run_dir_is_one_clear_line(tmp_path: Path, capsys):
    assert main(["report", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"ltl-coord report: error: run directory {tmp_path / 'nope'} does not exist"]


def test_the_report_lists_every_failsafe_interval():
    from types import SimpleNamespace

    from ltl_coord_cli.outputs.report import _failsafe_section

    spans = {
        "3": [{"start": 15.0, "duration": 0.95, "distance": 0.0021, "displacement": 0.0012}],
        "1": [
            {"start": 2.0, "duration": 0.5, "distance": 0.001, "displacement": 0.0008},
            {"start": 9.5, "duration": 2.0, "distance": 0.004, "displacement": 0.003},
        ],
    }
    html = "\n".join(_failsafe_section(SimpleNamespace(summary={"failsafe_intervals": spans})))
    rows = re.findall(r"<tr><td>(\d+)</td><td>([\d.]+)</td><td>([\d.]+)</td>", html)
    assert rows == [("1", "2.00", "0.50"), ("1", "9.50", "2.00"), ("3", "15.00", "0.95")], html
    assert _failsafe_section(SimpleNamespace(summary={"failsafe_intervals": {}})) == []
