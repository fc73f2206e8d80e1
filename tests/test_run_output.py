"""`run --out DIR`: a non-empty DIR is refused unless --overwrite, an empty path is an error; a
new DIR is marked PARTIAL until the run finished, and an overwritten one is written beside and
renamed at the end, so a run that dies leaves the complete old DIR or a directory clearly marked
partial, never a mix of two runs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ltl_coord_cli.main import main
from ltl_coord_core.runformat import PARTIAL_MARKER, SUMMARY_FILE

RUN = ("run", "--backend", "inprocess", "--no-plot", "--quiet")


def _cli(capsys, *argv: str) -> tuple[int, str]:
    code = main(list(argv))
    return code, capsys.readouterr().err


def _duration(run_dir: Path) -> float:
    return json.loads((run_dir / SUMMARY_FILE).read_text())["duration"]


@pytest.fixture
def old_run(capsys, tmp_path) -> Path:
    out = tmp_path / "run"
    assert _cli(capsys, *RUN, "--duration", "0.5", "--out", str(out))[0] == 0
    (out / "run.mcap").write_bytes(b"an earlier ROS run's bag")
    return out


def test_a_non_empty_out_is_refused(capsys, old_run):
    before = {p.name: p.read_bytes() for p in old_run.iterdir()}
    code, err = _cli(capsys, *RUN, "--duration", "0.2", "--out", str(old_run))
    assert code == 2 and f"--out {old_run}: directory is not empty" in err and "--overwrite" in err
    assert {p.name: p.read_bytes() for p in old_run.iterdir()} == before


def test_overwrite_replaces_the_whole_directory(capsys, old_run):
    code, _ = _cli(capsys, *RUN, "--duration", "0.2", "--out", str(old_run), "--overwrite")
    assert code == 0
    assert _duration(old_run) == 0.2
    assert not (old_run / "run.mcap").exists()  # nothing of the old run stays beside the new one
    assert not (old_run / PARTIAL_MARKER).exists()
    assert [p.name for p in old_run.parent.iterdir()] == ["run"]  # no staging or old copy left


def test_an_empty_existing_directory_is_used(capsys, tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    assert _cli(capsys, *RUN, "--duration", "0.2", "--out", str(out))[0] == 0
    assert _duration(out) == 0.2


def test_an_empty_out_path_is_an_error(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, err = _cli(capsys, *RUN, "--duration", "0.2", "--out", "")
    assert code == 2 and "--out: an empty path is not a run directory" in err
    assert list(tmp_path.iterdir()) == []


def test_a_run_that_dies_leaves_the_old_directory_and_a_marked_partial_one(capsys, old_run, monkeypatch):
    """The run dies (here: interrupted) after it started writing: DIR is the complete old run and
    the new files are in `.run.partial-<pid>` with its PARTIAL marker."""
    from ltl_coord_core.sim import inprocess

    before = {p.name: p.read_bytes() for p in old_run.iterdir()}

    def dying(scenario, duration=None, out_dir=None, **kwargs):
        (Path(out_dir) / "events.jsonl").write_text("")
        raise KeyboardInterrupt

    monkeypatch.setattr(inprocess, "run_inprocess", dying)
    code, _err = _cli(capsys, *RUN, "--duration", "0.2", "--out", str(old_run), "--overwrite")
    assert code == 130
    assert {p.name: p.read_bytes() for p in old_run.iterdir()} == before
    partial = [p for p in old_run.parent.iterdir() if p.name.startswith(".run.partial-")]
    assert len(partial) == 1 and (partial[0] / PARTIAL_MARKER).is_file()
    assert "did not finish" in (partial[0] / PARTIAL_MARKER).read_text()


def test_check_refuses_a_partial_directory(capsys, old_run):
    (old_run / PARTIAL_MARKER).write_text("")
    code, err = _cli(capsys, "check", str(old_run))
    assert code == 2 and "is a partial run directory" in err


def test_a_new_directory_is_marked_partial_until_the_run_finished(capsys, tmp_path, monkeypatch):
    from ltl_coord_core.sim import inprocess

    out = tmp_path / "new"
    seen: list[bool] = []
    original = inprocess.run_inprocess

    def watched(scenario, duration=None, out_dir=None, **kwargs):
        seen.append(Path(out_dir) == out and (out / PARTIAL_MARKER).is_file())
        return original(scenario, duration=duration, out_dir=out_dir, **kwargs)

    monkeypatch.setattr(inprocess, "run_inprocess", watched)
    assert _cli(capsys, *RUN, "--duration", "0.2", "--out", str(out))[0] == 0
    assert seen == [True] and not (out / PARTIAL_MARKER).exists() and _duration(out) == 0.2
