"""`ltl-coord plot`: the five PNGs of a real in-process run are written, are
real images with content (not blank), small enough for the README, and bad input is a clean error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ltl_coord_cli.main import main

DURATION = 50.0  # [s]: agent 1's first goal (t ~ 44 s) and the switch to agent 2
EXPECTED = ["distance_errors.png", "beta_con.png", "beta_col.png", "a_hat.png", "trajectories_3d.png"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    from ltl_coord_core.scenario import default_scenario_path, load_scenario
    from ltl_coord_core.sim.inprocess import run_inprocess

    out = tmp_path_factory.mktemp("plot_run")
    result = run_inprocess(load_scenario(default_scenario_path()), duration=DURATION, out_dir=out)
    assert result.events, "the fixture run should contain agent 1's first goal"
    return out


def test_plot_writes_the_five_figures(capsys, run_dir):
    import matplotlib.image as mpimg

    code = main(["plot", str(run_dir)])
    out, err = capsys.readouterr()
    assert code == 0, err
    printed = [Path(line) for line in out.splitlines()]
    assert [p.name for p in printed] == EXPECTED
    for path in printed:
        assert path.parent == run_dir / "plots"
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert path.stat().st_size <= 200_000, f"{path.name} is {path.stat().st_size} bytes"
        image = mpimg.imread(path)
        assert image.shape[0] >= 400 and image.shape[1] >= 600
        # drawn content: many distinct colours (curves, legend), not a blank canvas
        colours = np.unique((image[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0)
        assert len(colours) > 50, f"{path.name} looks blank"


def test_plot_to_another_directory(capsys, run_dir, tmp_path):
    code = main(["plot", str(run_dir), "--out", str(tmp_path / "figs")])
    capsys.readouterr()
    assert code == 0
    assert sorted(p.name for p in (tmp_path / "figs").iterdir()) == sorted(EXPECTED)


def test_plot_of_a_missing_directory_is_a_clean_error(capsys, tmp_path):
    code = main(["plot", str(tmp_path / "nothing")])
    _out, err = capsys.readouterr()
    assert code == 2
    assert "does not exist" in err and "Traceback" not in err


def test_outputs_after_run_report_instead_of_failing(run_dir, tmp_path):
    import io

    from ltl_coord_cli.commands.report import outputs_after_run

    text = io.StringIO()
    outputs_after_run(run_dir, animation=False, stream=text)
    assert text.getvalue().startswith(f"plots: {run_dir / 'plots'}/ (distance_errors.png, ")
    assert f"report: {run_dir / 'report.html'}" in text.getvalue()
    assert sorted(p.name for p in (run_dir / "plots").glob("*.png")) == sorted(EXPECTED)
    text = io.StringIO()
    outputs_after_run(tmp_path / "missing", animation=False, stream=text)
    assert text.getvalue().startswith("report: not written (run directory ")
