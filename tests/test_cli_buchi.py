"""`ltl-coord buchi` output: formats, --stats, --from-file, clean errors."""

from __future__ import annotations

import itertools
import json
import os
import re
import subprocess
from pathlib import Path

import pytest

from ltl_coord_cli.main import main
from ltl_coord_core.ltl.automaton import accepts
from ltl_coord_core.ltl.hoa import parse_hoa, parse_hoa_stream
from ltl_coord_core.ltl.parser import parse_ltl
from ltl_coord_core.ltl.semantics import holds

ROOT = Path(__file__).resolve().parent.parent
WRAPPER = ROOT / "scripts" / "ltl-coord"


def _run(capsys, *argv):
    code = main(["buchi", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def _small_lassos(aps):
    letters = [frozenset(c) for r in range(len(aps) + 1) for c in itertools.combinations(aps, r)]
    for plen in range(2):
        for llen in (1, 2):
            for prefix in itertools.product(letters, repeat=plen):
                for loop in itertools.product(letters, repeat=llen):
                    yield list(prefix), list(loop)


@pytest.mark.parametrize("formula", ["a U b", "GFa & GFb", "G(a -> X!a)", "F(a & Gb) | Ga"])
def test_hoa_output_accepts_exactly_the_models(capsys, formula):
    code, out, err = _run(capsys, formula)
    assert code == 0 and err == ""
    assert out.startswith("HOA: v1\n") and out.endswith("--END--\n")
    automaton = parse_hoa(out)
    assert f'name: "{formula}"' in out
    f = parse_ltl(formula)
    for prefix, loop in _small_lassos(automaton.aps):
        assert accepts(automaton, prefix, loop) == holds(f, prefix, loop), (prefix, loop)


def test_other_formats(capsys):
    code, out, _ = _run(capsys, "a U b", "--format", "json")
    data = json.loads(out)
    assert code == 0 and data["aps"] == ["a", "b"] and data["name"] == "a U b"
    code, out, _ = _run(capsys, "a U b", "--format", "dot")
    assert code == 0 and out.startswith('digraph "a U b" {') and out.rstrip().endswith("}")
    code, out, _ = _run(capsys, "a U b", "--format", "text")
    assert code == 0 and out.startswith("TGBA for a U b: ")


STATS = re.compile(r"states (\d+), edges (\d+), acceptance sets (\d+), time (\d+\.\d+) ms: (.*)")


def test_stats_alone_prints_one_line_per_formula(capsys):
    code, out, _ = _run(capsys, "GFa & GFb", "--stats")
    assert code == 0
    m = STATS.fullmatch(out.strip())
    assert m and m.group(5) == "GFa & GFb"
    _, hoa, _ = _run(capsys, "GFa & GFb")
    automaton = parse_hoa(hoa)
    assert (int(m.group(1)), int(m.group(2)), int(m.group(3))) == (
        automaton.num_states,
        len(automaton.edges),
        automaton.num_acc,
    )


def test_stats_with_explicit_format_go_to_stderr(capsys):
    code, out, err = _run(capsys, "Fa", "--stats", "--format", "hoa")
    assert code == 0 and parse_hoa(out).aps == ("a",)
    assert STATS.fullmatch(err.strip())


def test_from_file_prints_a_stream(capsys, tmp_path):
    path = tmp_path / "f.ltl"
    path.write_text("# comment\nGFa\n\n   a U b  \n  # indented comment\nG(b -> Fa)\n")
    code, out, err = _run(capsys, "--from-file", str(path))
    assert code == 0 and err == ""
    automata = parse_hoa_stream(out)
    assert [a.aps for a in automata] == [("a",), ("a", "b"), ("a", "b")]
    assert out.count("--END--\n") == 3
    assert 'name: "a U b"' in out
    code, out, _ = _run(capsys, "--from-file", str(path), "--format", "json")
    assert [json.loads(line)["name"] for line in out.splitlines()] == ["GFa", "a U b", "G(b -> Fa)"]
    code, out, _ = _run(capsys, "--from-file", str(path), "--stats")
    assert [STATS.fullmatch(line).group(5) for line in out.splitlines()] == ["GFa", "a U b", "G(b -> Fa)"]


def test_bad_formula_is_a_clean_error_with_a_caret(capsys):
    code, out, err = _run(capsys, "G(a -> ) & b")
    assert code == 2 and out == ""
    assert "Traceback" not in err
    lines = err.splitlines()
    assert lines[0].startswith("ltl-coord buchi: error: bad formula:")
    assert "column 8" in lines[0]
    assert lines[1:] == ["  G(a -> ) & b", "         ^"]


def test_bad_line_in_file_names_line_and_column(capsys, tmp_path):
    path = tmp_path / "f.ltl"
    path.write_text("GFa\n# fine\nG(a -> Bb)\nFa\n(a\n")
    code, out, err = _run(capsys, "--from-file", str(path))
    assert code == 2 and out == ""
    assert f"{path}:3:8: unexpected character 'B'" in err
    assert f"{path}:5:3: unexpected end of formula" in err
    assert "2 bad line(s)" in err


@pytest.mark.parametrize(
    "argv, words",
    [
        ([], "missing FORMULA"),
        (["a", "--from-file", "x.ltl"], "not both"),
        (["--from-file", "/nonexistent/f.ltl"], "cannot read /nonexistent/f.ltl"),
        (["   "], "empty formula"),
    ],
)
def test_usage_errors(capsys, argv, words):
    code, out, err = _run(capsys, *argv)
    assert code == 2 and out == "" and words in err and "Traceback" not in err


def test_file_without_formulas_is_an_error(capsys, tmp_path):
    path = tmp_path / "empty.ltl"
    path.write_text("# nothing\n\n")
    code, _, err = _run(capsys, "--from-file", str(path))
    assert code == 2 and "holds no formula" in err


@pytest.mark.integration
@pytest.mark.skipif(not os.access(WRAPPER, os.X_OK), reason="scripts/ltl-coord not present yet")
def test_wrapper_script_runs_buchi():
    result = subprocess.run(
        [str(WRAPPER), "buchi", "GFp0 & GFp1", "--stats"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    m = STATS.fullmatch(result.stdout.strip())
    assert m and m.group(5) == "GFp0 & GFp1"
    bad = subprocess.run([str(WRAPPER), "buchi", "a &"], capture_output=True, text=True, timeout=600)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr and "^" in bad.stderr
