"""Every error a user can cause is one line naming the file, key or argument and exit status 2,
never a traceback; a real bug still shows its traceback. Each case was a traceback (exit 1) before."""

from __future__ import annotations

import errno
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from ltl_coord_cli.main import main
from ltl_coord_core.scenario import default_scenario_path


def _cli(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _one_line_error(code: int, err: str, *words: str) -> None:
    assert code == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and ": error: " in lines[0], err
    for word in words:
        assert word in lines[0], (word, err)


def _paper() -> dict:
    return yaml.safe_load(default_scenario_path().read_text())


def _write(tmp_path: Path, data: dict, name: str = "s.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.mark.parametrize("command", ["plan", "run"])
def test_control_period_1e308(capsys, tmp_path, command):
    d = _paper()
    d["simulation"]["control_period"] = 1e308
    path = _write(tmp_path, d)
    code, _, err = _cli(capsys, command, str(path), *(["--backend", "inprocess"] if command == "run" else []))
    _one_line_error(code, err, str(path), "simulation.control_period", "[1e-06, 10] s")


@pytest.mark.parametrize("command", ["plan", "run"])
def test_inertia_1e308(capsys, tmp_path, command):
    d = _paper()
    d["agent_defaults"]["inertia"] = 1e308
    path = _write(tmp_path, d)
    code, _, err = _cli(capsys, command, str(path), *(["--backend", "inprocess"] if command == "run" else []))
    _one_line_error(code, err, "agent_defaults.inertia", "[0.001, 10000] kg")


@pytest.mark.parametrize("command", ["plan", "run"])
def test_translation_over_its_limit(capsys, tmp_path, command):
    d = _paper()
    agent = d["agents"][0]
    services = [f"p{i}" for i in range(12)]
    agent["labels"] = {"c1": services}
    agent["formula"] = " & ".join(f"G F {p}" for p in services)
    path = _write(tmp_path, d)
    extra = ["--backend", "inprocess", "--out", str(tmp_path / "out")] if command == "run" else []
    code, _, err = _cli(capsys, command, str(path), "--max-edges", "1000", *extra)
    _one_line_error(code, err, "formula too large to translate", "--max-edges")
    assert not (tmp_path / "out").exists()


def test_duration_1e308(capsys, tmp_path):
    code, _, err = _cli(
        capsys, "run", "--backend", "inprocess", "--duration", "1e308", "--out", str(tmp_path / "r")
    )
    _one_line_error(code, err, "--duration", "1e+06")


def test_out_names_a_file(capsys, tmp_path):
    target = tmp_path / "file"
    target.write_text("keep")
    code, _, err = _cli(capsys, "run", "--backend", "inprocess", "--duration", "0.1", "--out", str(target))
    _one_line_error(code, err, "--out", str(target), "not a directory")
    assert target.read_text() == "keep"


def test_out_dev_null(capsys):
    code, _, err = _cli(capsys, "run", "--backend", "inprocess", "--duration", "0.1", "--out", "/dev/null")
    _one_line_error(code, err, "--out /dev/null", "not a directory")


def test_out_inside_a_file(capsys, tmp_path):
    (tmp_path / "file").write_text("")
    code, _, err = _cli(
        capsys, "run", "--backend", "inprocess", "--duration", "0.1", "--out", str(tmp_path / "file" / "run")
    )
    _one_line_error(code, err, "--out", "cannot create the run directory")


@pytest.mark.parametrize(
    "number, words", [(errno.EROFS, "Read-only file system"), (errno.ENOSPC, "No space left on device")]
)
def test_out_on_a_read_only_or_full_file_system(capsys, tmp_path, monkeypatch, number, words):
    """The write of the run fails as a read-only or full file system makes it fail (errno set by
    the OS; here raised where the run directory's files are written)."""
    import os

    from ltl_coord_core.sim import rundir

    def failing(path, write):
        raise OSError(number, os.strerror(number), str(path))

    monkeypatch.setattr(rundir, "_atomic_write", failing)
    out = tmp_path / "r"
    code, _, err = _cli(
        capsys,
        "run",
        "--backend",
        "inprocess",
        "--duration",
        "0.1",
        "--out",
        str(out),
        "--no-plot",
        "--quiet",
    )
    _one_line_error(code, err, f"--out {out}", words, "partial")
    names = {p.name for p in out.iterdir()}
    assert "PARTIAL" in names and "summary.json" not in names  # clearly marked, never complete-looking


def test_topic_echo_bad_name(capsys):
    code, _, err = _cli(capsys, "topic", "echo", "/bad topic")
    _one_line_error(code, err, "'/bad topic'", "not a valid ROS topic name")


# --------------------------------------------------------------------------- check of a bad run dir


@pytest.fixture(scope="module")
def short_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("short") / "run"
    assert (
        main(["run", "--backend", "inprocess", "--duration", "1", "--out", str(out), "--no-plot", "--quiet"])
        == 0
    )
    return out


@pytest.fixture
def run_copy(short_run, tmp_path) -> Path:
    target = tmp_path / "run"
    shutil.copytree(short_run, target)
    return target


def test_check_truncated_trajectory(capsys, run_copy):
    path = run_copy / "trajectory.npz"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    code, _, err = _cli(capsys, "check", str(run_copy))
    _one_line_error(code, err, "trajectory.npz", "not a readable .npz")


def test_check_garbage_trajectory(capsys, run_copy):
    (run_copy / "trajectory.npz").write_bytes(b"PK\x03\x04" + bytes(range(256)) * 10)
    code, _, err = _cli(capsys, "check", str(run_copy))
    _one_line_error(code, err, "trajectory.npz")


def test_check_npy_under_the_npz_name(capsys, run_copy):
    with open(run_copy / "trajectory.npz", "wb") as fh:
        np.save(fh, np.zeros(3))
    code, _, err = _cli(capsys, "check", str(run_copy))
    _one_line_error(code, err, "trajectory.npz", "not an .npz archive")


@pytest.mark.parametrize(
    "field, value, words",
    [
        ("turn", "zero", "turn must be an integer"),
        ("turn", None, "turn must be an integer"),
        ("time", 1e999, "time must be a finite number"),
        ("services", 5, "services must be a list"),
        ("point", ["c2"], "point must be a string"),
        ("agent", True, "agent must be an integer"),
    ],
)
def test_check_event_fields_of_the_wrong_type(capsys, run_copy, field, value, words):
    lines = (run_copy / "events.jsonl").read_text().splitlines()
    event = (
        json.loads(lines[0])
        if lines
        else {"turn": 0, "time": 0.5, "agent": 1, "point": "c1", "services": ["r1"]}
    )
    event[field] = value
    text = json.dumps(event).replace("Infinity", "1e999")
    (run_copy / "events.jsonl").write_text(text + "\n" + "\n".join(lines[1:]))
    code, _, err = _cli(capsys, "check", str(run_copy))
    _one_line_error(code, err, "events.jsonl:1", words)


def test_check_events_not_utf8(capsys, run_copy):
    (run_copy / "events.jsonl").write_bytes(b'{"turn": 0, "point": "\xff\xfe"}\n')
    code, _, err = _cli(capsys, "check", str(run_copy))
    _one_line_error(code, err, "events.jsonl", "not UTF-8")


def test_check_event_that_is_not_an_object(capsys, run_copy):
    (run_copy / "events.jsonl").write_text("[1, 2]\n")
    code, _, err = _cli(capsys, "check", str(run_copy))
    _one_line_error(code, err, "events.jsonl:1", "must be a JSON object")


@pytest.mark.parametrize("key, shape", [("x", (3, 2)), ("mode", (4,)), ("time", (2, 2))])
def test_check_wrong_array_shapes(capsys, run_copy, key, shape):
    path = run_copy / "trajectory.npz"
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays[key] = np.zeros(shape)
    np.savez(path, **arrays)
    code, _, err = _cli(capsys, "check", str(run_copy))
    _one_line_error(code, err, "trajectory.npz", repr(key) if key != "time" else "'time'")


def test_check_summary_that_is_a_list(capsys, run_copy):
    (run_copy / "summary.json").write_text("[1, 2, 3]\n")
    code, _, err = _cli(capsys, "check", str(run_copy))
    _one_line_error(code, err, "summary.json", "must be a JSON object")


@pytest.mark.parametrize(
    "key, value",
    [("steps", "many"), ("min_clearance", "far"), ("plans", []), ("ok", 1), ("format_version", 99)],
)
def test_check_summary_fields_of_the_wrong_type(capsys, run_copy, key, value):
    path = run_copy / "summary.json"
    summary = json.loads(path.read_text())
    summary[key] = value
    path.write_text(json.dumps(summary))
    code, _, err = _cli(capsys, "check", str(run_copy))
    _one_line_error(code, err, "summary.json", key)


def test_a_real_bug_keeps_its_traceback(monkeypatch):
    """An exception no input can cause is not turned into a clean message."""
    from ltl_coord_cli.commands import check

    def broken(args):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(check, "run", broken)
    with pytest.raises(ZeroDivisionError):
        main(["check", "somewhere"])


@pytest.mark.parametrize(
    ("value", "words"),
    [
        (-1.0, ("must be above simulation.a_hat0 = 0",)),
        (1.5, ("uncertainty bound", "needs a_bar >= 2.22222")),
        (float("inf"), ("must be finite",)),
        (30.0, ("held damper", "needs a_bar < ")),
    ],
    ids=["negative", "below-uncertainty", "infinite", "unstable"],
)
def test_bad_adaptation_bound(capsys, tmp_path, value, words):
    d = _paper()
    d["agent_defaults"]["a_bar"] = value
    path = _write(tmp_path, d)
    code, _, err = _cli(capsys, "run", str(path), "--backend", "inprocess", "--out", str(tmp_path / "run"))
    _one_line_error(code, err, str(path), "agent_defaults.a_bar", *words)
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("value", ["0.5", "nan", "-3"])
def test_bad_record_bound(capsys, tmp_path, value):
    code, _, err = _cli(
        capsys, "run", "--backend", "inprocess", "--record-mb", value, "--out", str(tmp_path / "r")
    )
    _one_line_error(code, err, "--record-mb", "must be a number of MiB >= 1")
    assert not (tmp_path / "r").exists()
