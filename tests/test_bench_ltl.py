"""`ltl-coord bench ltl`: converters to the reference tools' syntaxes, output counters, a smoke run."""

from __future__ import annotations

import itertools
import json

import pytest

from ltl_coord_cli.bench.external_tools import (
    Unsupported,
    count_lbt_automaton,
    count_never_claim,
    to_lbt,
    to_spin,
)
from ltl_coord_cli.main import main
from ltl_coord_core.ltl.parser import parse_ltl
from ltl_coord_core.ltl.semantics import holds

SPIN_GFA_GFB = """never  {    /* []<>a && []<>b */
T0_init:
\tdo
\t:: ((a) && (b)) -> goto accept_S81
\t:: ((a)) -> goto T1_S81
\t:: (1) -> goto T0_init
\tod;
accept_S81:
\tdo
\t:: (1) -> goto T0_init
\tod;
T1_S81:
\tdo
\t:: ((b)) -> goto accept_S81
\t:: (1) -> goto T1_S81
\tod;
}
"""

SPIN_TRUE = """never  {    /* true */
accept_init:
T0_init:
\tdo
\t:: atomic { (1) -> assert(!(1)) }
\tod;
accept_all:
\tskip
}
"""

LBT_A_U_B = "4 1\n0 1 -1\n1 p0\n2 p1\n-1\n1 0 -1\n1 p0\n2 p1\n-1\n2 0 0 -1\n3 t\n-1\n3 0 0 -1\n3 t\n-1\n"


def test_never_claim_counting():
    assert count_never_claim(SPIN_GFA_GFB) == (3, 6)
    # accept_init/T0_init label one state; accept_all is the sink reached by the assert option
    assert count_never_claim(SPIN_TRUE) == (2, 2)


def test_lbt_output_counting():
    assert count_lbt_automaton(LBT_A_U_B) == (4, 6, 1)
    assert count_lbt_automaton("0 0\n") == (0, 0, 0)


def test_spin_syntax():
    assert to_spin(parse_ltl("GFa && b")) == "([](<>(a)) && b)"
    assert to_spin(parse_ltl("a V b")) == "((a) V (b))"
    with pytest.raises(Unsupported):
        to_spin(parse_ltl("X a"))
    with pytest.raises(Unsupported):
        to_spin(parse_ltl('"Door"'))


def test_lbt_syntax():
    names: dict[str, str] = {}
    assert to_lbt(parse_ltl("G(x -> F y) & x & true"), names) == "& & G i p0 F p1 p0 t"
    assert names == {"x": "p0", "y": "p1"}


def _words(aps):
    letters = [frozenset(c) for r in range(len(aps) + 1) for c in itertools.combinations(aps, r)]
    for plen in range(2):
        for prefix in itertools.product(letters, repeat=plen):
            for llen in (1, 2):
                for loop in itertools.product(letters, repeat=llen):
                    yield list(prefix), list(loop)


@pytest.mark.parametrize("text", ["a W b", "a M b", "a xor b", "!(a W Gb)"])
def test_expansions_for_the_tools_are_equivalent(text):
    # W, M and xor are rewritten for spin/lbt; read the rewritten Spin text back with our parser
    # (same operators, `V` = R, `&&`, `||`) and compare truth values on all small lassos.
    original = parse_ltl(text)
    rewritten = parse_ltl(to_spin(original))
    for prefix, loop in _words(("a", "b")):
        assert holds(original, prefix, loop) == holds(rewritten, prefix, loop)


def test_quick_run_without_reference_tools(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("PATH", str(tmp_path))  # neither spin nor lbt found
    patterns = tmp_path / "pat"
    patterns.mkdir()
    (patterns / "x.ltl").write_text("G(p0 -> Fp1)\n# comment\n\np0 U p1\n")
    out = tmp_path / "bench.json"
    code = main(["bench", "ltl", "--quick", "--no-install", "--patterns", str(patterns), "--out", str(out)])
    stdout, stderr = capsys.readouterr()
    assert code == 0
    assert "spin not available" in stderr
    record = json.loads(out.read_text())
    rows = record["sections"]["translate"]["rows"]
    families = [r["family"] for r in rows]
    assert families.count("GF-conjunction") == 6 and families.count("F-conjunction") == 5
    assert [r["formula"] for r in rows if r["family"] == "negated patterns"] == ["!(G(p0 -> Fp1))"]
    assert all(r["ours"]["status"] == "ok" and r["spin"] is None for r in rows)
    assert "-- summary --" in stdout
