"""Automaton output formats: HOA v1 (writer and reader), Graphviz, JSON, text."""

from __future__ import annotations

import json
import shutil
import subprocess

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ltl_coord_core.ltl.automaton import Buchi, Edge, accepts
from ltl_coord_core.ltl.dot import to_dot
from ltl_coord_core.ltl.hoa import HoaError, parse_hoa, parse_hoa_stream, to_hoa
from ltl_coord_core.ltl.json_format import from_json_dict, to_json, to_json_dict
from ltl_coord_core.ltl.text_format import to_text
from ltl_strategies import lassos

F = frozenset


def _gf_a_and_gf_b() -> Buchi:
    """Hand-built one-state TGBA of GFa & GFb (sets 0 for a, 1 for b)."""
    return Buchi(
        aps=("a", "b"),
        num_states=1,
        initial=0,
        edges=(
            Edge(0, 0, F({"a", "b"}), F(), F({0, 1})),
            Edge(0, 0, F({"a"}), F({"b"}), F({0})),
            Edge(0, 0, F({"b"}), F({"a"}), F({1})),
            Edge(0, 0, F(), F({"a", "b"}), F()),
        ),
        num_acc=2,
    )


def _edge_set(automaton: Buchi):
    return sorted((e.src, e.dst, sorted(e.pos), sorted(e.neg), sorted(e.acc)) for e in automaton.edges)


def _same(x: Buchi, y: Buchi) -> bool:
    return (x.aps, x.num_states, x.initial, x.num_acc, _edge_set(x)) == (
        y.aps,
        y.num_states,
        y.initial,
        y.num_acc,
        _edge_set(y),
    )


def test_hoa_text_of_a_hand_built_automaton():
    expected = "\n".join(
        [
            "HOA: v1",
            'name: "GFa & GFb"',
            "States: 1",
            "Start: 0",
            'AP: 2 "a" "b"',
            "acc-name: generalized-Buchi 2",
            "Acceptance: 2 Inf(0)&Inf(1)",
            "properties: trans-labels explicit-labels trans-acc",
            "--BODY--",
            "State: 0",
            "[0&1] 0 {0 1}",
            "[0&!1] 0 {0}",
            "[!0&1] 0 {1}",
            "[!0&!1] 0",
            "--END--",
            "",
        ]
    )
    assert to_hoa(_gf_a_and_gf_b(), "GFa & GFb") == expected


def test_hoa_acceptance_names_for_zero_and_one_set():
    safety = Buchi(("a",), 2, 0, (Edge(0, 1, F({"a"}), F(), F()), Edge(1, 1, F(), F(), F())), 0)
    text = to_hoa(safety)
    assert "acc-name: all\nAcceptance: 0 t\n" in text
    assert "[t] 1\n" in text and "\nname:" not in text
    one = Buchi(("a",), 1, 0, (Edge(0, 0, F({"a"}), F(), F({0})),), 1)
    assert "acc-name: Buchi\nAcceptance: 1 Inf(0)\n" in to_hoa(one)


def test_hoa_quotes_names():
    one = Buchi(('x "y"',), 1, 0, (Edge(0, 0, F({'x "y"'}), F(), F({0})),), 1)
    text = to_hoa(one, 'G"x \\"y\\""')
    assert 'AP: 1 "x \\"y\\""' in text
    assert parse_hoa(text).aps == ('x "y"',)


@st.composite
def automata(draw):
    aps = tuple(draw(st.lists(st.sampled_from(["a", "b", "c", "d e"]), unique=True, max_size=3)))
    n = draw(st.integers(1, 4))
    k = draw(st.integers(0, 3))
    edges = []
    for _ in range(draw(st.integers(0, 8))):
        pos = draw(st.frozensets(st.sampled_from(aps))) if aps else F()
        neg = (draw(st.frozensets(st.sampled_from(aps))) if aps else F()) - pos
        acc = draw(st.frozensets(st.integers(0, k - 1))) if k else F()
        edges.append(Edge(draw(st.integers(0, n - 1)), draw(st.integers(0, n - 1)), pos, neg, acc))
    return Buchi(aps, n, draw(st.integers(0, n - 1)), tuple(edges), k)


@settings(max_examples=200, deadline=None)
@given(automata())
def test_hoa_and_json_round_trip(automaton):
    assert _same(parse_hoa(to_hoa(automaton, "f")), automaton)
    assert _same(from_json_dict(json.loads(to_json(automaton, "f"))), automaton)


@settings(max_examples=100, deadline=None)
@given(automata(), lassos(names=("a", "b", "c", "d e"), max_prefix=3, max_loop=3))
def test_hoa_round_trip_preserves_the_language(automaton, word):
    prefix, loop = word
    assert accepts(parse_hoa(to_hoa(automaton)), prefix, loop) == accepts(automaton, prefix, loop)


def test_hoa_stream_of_several_automata():
    a = _gf_a_and_gf_b()
    b = Buchi(("p",), 1, 0, (Edge(0, 0, F(), F({"p"}), F()),), 0)
    got = parse_hoa_stream(to_hoa(a, "x") + to_hoa(b, "y"))
    assert len(got) == 2 and _same(got[0], a) and _same(got[1], b)


def test_hoa_reader_splits_disjunctive_labels():
    text = "\n".join(
        [
            "HOA: v1",
            "States: 1",
            "Start: 0",
            'AP: 2 "a" "b"',
            "Acceptance: 1 Inf(0)",
            "--BODY--",
            "State: 0",
            "[0 | !1] 0 {0}",
            "--END--",
        ]
    )
    got = parse_hoa(text)
    assert _edge_set(got) == [(0, 0, [], ["b"], [0]), (0, 0, ["a"], [], [0])]


@pytest.mark.parametrize(
    "change, words",
    [
        (("HOA: v1", "HOA: v2"), "HOA: v1"),
        (("Acceptance: 2 Inf(0)&Inf(1)", "Acceptance: 2 Inf(0)|Inf(1)"), "Inf"),
        (("Acceptance: 2 Inf(0)&Inf(1)", "Acceptance: 1 Fin(0)"), "Inf"),
        (("[0&1] 0 {0 1}", "[0&1] 3 {0 1}"), "out of range"),
        (("[0&1] 0 {0 1}", "[0&2] 0 {0 1}"), "AP index"),
        (("[0&1] 0 {0 1}", "[0&1] 0 {0 2}"), "acceptance set"),
        (("[0&1] 0 {0 1}", "[(0&1)] 0"), "literal"),
        (("--END--\n", ""), "--END--"),
        (("Start: 0", "Start: 0&1"), "Start"),
        (('AP: 2 "a" "b"', 'AP: 3 "a" "b"'), "AP count"),
        (("States: 1", "Foo: 1"), "Foo"),
    ],
)
def test_hoa_reader_is_strict(change, words):
    text = to_hoa(_gf_a_and_gf_b()).replace(*change)
    with pytest.raises(HoaError, match=words):
        parse_hoa(text)


def test_json_form():
    data = to_json_dict(_gf_a_and_gf_b(), "GFa & GFb")
    assert data["aps"] == ["a", "b"] and data["states"] == 1 and data["acceptance_sets"] == 2
    assert data["edges"][1] == {"src": 0, "dst": 0, "pos": ["a"], "neg": ["b"], "acc": [0]}
    assert data["name"] == "GFa & GFb"


def test_text_form_lists_every_edge():
    text = to_text(_gf_a_and_gf_b(), "GFa & GFb")
    lines = text.splitlines()
    assert lines[0] == "TGBA for GFa & GFb: 1 state, 4 edges, 2 acceptance sets"
    assert "  [a & !b] -> 0 {0}" in lines
    assert "  [!a & !b] -> 0" in lines


def test_dot_form():
    text = to_dot(_gf_a_and_gf_b(), 'G"F"')
    assert text.startswith('digraph "G\\"F\\"" {')
    assert "__start -> 0;" in text
    assert '0 -> 0 [label="a & !b\\n{0}"];' in text
    assert text.count(" -> 0 [label=") == 4


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz `dot` not installed")
def test_dot_output_is_accepted_by_graphviz():
    result = subprocess.run(
        ["dot", "-Tsvg"],
        input=to_dot(_gf_a_and_gf_b(), "GFa & GFb"),
        text=True,
        capture_output=True,
        timeout=30,
    )
    assert result.returncode == 0, result.stderr
    assert "<svg" in result.stdout
