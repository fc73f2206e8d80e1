"""Our LTL → TGBA translator and the automaton algorithms it relies on.

The oracle is `semantics.holds` (direct evaluation on lasso words, written independently of the
translator). Checks: random formulas × random lassos (accepts ⇔ holds); ltlcross-style
(`translate(f) ∩ translate(!f)` is empty, and a word read off a non-empty automaton satisfies the
formula, by `holds`); the same over every formula of the benchmark pattern files; exact sizes for
families whose minimal automata are derived by hand below.
"""

from __future__ import annotations

import itertools
import os
import random
import subprocess
import sys
from functools import cache

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ltl_coord_core.ltl import syntax as s
from ltl_coord_core.ltl.automaton import (
    Buchi,
    Edge,
    accepting_lasso,
    accepts,
    intersect,
    is_empty,
)
from ltl_coord_core.ltl.parser import parse_ltl
from ltl_coord_core.ltl.semantics import holds
from ltl_coord_core.ltl.translate import translate
from ltl_coord_core.package_share import package_share
from ltl_strategies import formulas, lassos

PATTERNS = package_share("ltl_coord_cli") / "ltl-patterns"

E = frozenset()


def fs(*names: str) -> frozenset[str]:
    return frozenset(names)


def pattern_formulas() -> list[str]:
    """Every formula of the benchmark pattern files (114 from the literature)."""
    texts = []
    for path in sorted(PATTERNS.glob("*.ltl")):
        for line in path.read_text().splitlines():
            if line.strip():
                texts.append(line.strip())
    return texts


@cache
def all_lassos(aps: tuple[str, ...], max_prefix: int, max_loop: int) -> tuple:
    """Every lasso with prefix length <= max_prefix and loop length 1..max_loop over `aps`."""
    letters = [frozenset(c) for r in range(len(aps) + 1) for c in itertools.combinations(aps, r)]
    out = []
    for np_ in range(max_prefix + 1):
        for nl in range(1, max_loop + 1):
            for word in itertools.product(letters, repeat=np_ + nl):
                out.append((tuple(word[:np_]), tuple(word[np_:])))
    return tuple(out)


def check_cross(f: s.Formula) -> None:
    """ltlcross-style check of f against !f, with witnesses confirmed by `holds`."""
    a = translate(f)
    b = translate(s.Not(f))
    assert is_empty(intersect(a, b)), f"A(f) & A(!f) non-empty for {s.to_string(f)}"
    for formula, aut in ((f, a), (s.Not(f), b)):
        word = accepting_lasso(aut)
        if word is None:
            # the automaton claims unsatisfiable: no short lasso may satisfy the formula
            aps = tuple(sorted(s.atoms(f)))[:3]
            for prefix, loop in all_lassos(aps, 1, 1):
                assert not holds(formula, prefix, loop), (s.to_string(formula), prefix, loop)
        else:
            prefix, loop = word
            assert accepts(aut, prefix, loop)
            assert holds(formula, prefix, loop), (s.to_string(formula), prefix, loop)
    # f is valid iff A(!f) is empty, unsatisfiable iff A(f) is empty: never both
    assert not (is_empty(a) and is_empty(b))


# --- automaton algorithms on hand-built automata ------------------------------------------------


def test_buchi_out_and_validation():
    e0 = Edge(0, 1, fs("a"), E, frozenset({0}))
    e1 = Edge(1, 1, E, fs("a"), E)
    aut = Buchi(("a",), 2, 0, (e0, e1), 1)
    assert aut.out(0) == (e0,) and aut.out(1) == (e1,)
    with pytest.raises(ValueError, match="out of range"):
        Buchi(("a",), 2, 2, (e0,), 1)
    with pytest.raises(ValueError, match="contradictory"):
        Buchi(("a",), 1, 0, (Edge(0, 0, fs("a"), fs("a"), E),), 0)
    with pytest.raises(ValueError, match="acceptance set"):
        Buchi(("a",), 1, 0, (Edge(0, 0, E, E, frozenset({1})),), 1)
    with pytest.raises(ValueError, match="propositions"):
        Buchi(("a",), 1, 0, (Edge(0, 0, fs("b"), E, E),), 0)


def _gf_a_and_gf_b() -> Buchi:
    """Hand-built: one state, set 0 on edges reading a, set 1 on edges reading b."""
    edges = (
        Edge(0, 0, E, E, E),
        Edge(0, 0, fs("a"), E, frozenset({0})),
        Edge(0, 0, fs("b"), E, frozenset({1})),
    )
    return Buchi(("a", "b"), 1, 0, edges, 2)


def test_accepts_generalized_condition_by_hand():
    aut = _gf_a_and_gf_b()
    assert accepts(aut, [], [fs("a"), fs("b")])
    assert accepts(aut, [fs()], [fs("a", "b")])
    assert not accepts(aut, [fs("b")], [fs("a")])
    assert not accepts(aut, [fs("a"), fs("b")], [fs()])
    with pytest.raises(ValueError, match="loop"):
        accepts(aut, [fs("a")], [])


def test_accepts_needs_the_cycle_in_the_loop_part():
    # state 0 --a, {0}--> 1, state 1 --true--> 1 without mark: only the prefix can visit set 0
    aut = Buchi(("a",), 2, 0, (Edge(0, 1, fs("a"), E, frozenset({0})), Edge(1, 1, E, E, E)), 1)
    assert not accepts(aut, [fs("a")], [fs()])
    assert is_empty(aut)
    assert accepting_lasso(aut) is None


def test_zero_acceptance_sets_accept_every_infinite_run():
    aut = Buchi(("a",), 2, 0, (Edge(0, 1, fs("a"), E, E), Edge(1, 1, E, fs("a"), E)), 0)
    assert accepts(aut, [fs("a")], [fs()])
    assert not accepts(aut, [], [fs()])  # no edge reads !a from state 0: the run dies
    assert not is_empty(aut)
    assert is_empty(Buchi(("a",), 1, 0, (), 0))


def test_intersect_by_hand():
    aut = _gf_a_and_gf_b()
    never_b = Buchi(("b",), 1, 0, (Edge(0, 0, E, fs("b"), E),), 0)
    both = intersect(aut, never_b)
    assert both.num_acc == 2 and both.aps == ("a", "b")
    assert is_empty(both)
    sometimes_b = Buchi(("b",), 1, 0, (Edge(0, 0, E, E, E),), 0)
    word = accepting_lasso(intersect(aut, sometimes_b))
    assert word is not None
    _prefix, loop = word
    assert any("a" in x for x in loop) and any("b" in x for x in loop)


# --- sizes derived by hand ----------------------------------------------------------------------


@pytest.mark.parametrize("n", range(1, 13))
def test_gf_conjunction_is_one_state(n):
    """GF p1 & ... & GF pn: a single state suffices (transition-based), with set i on the edges
    reading p_i. Guards are cubes, so the edges are the 2^n subsets S of true p's, guard S,
    marks S (an edge may not require a p without granting its mark, or it would be subsumed)."""
    f = parse_ltl(" & ".join(f"GF p{i}" for i in range(1, n + 1)))
    aut = translate(f)
    assert (aut.num_states, aut.num_acc) == (1, n)
    assert len(aut.edges) == 2**n
    assert all(not e.neg for e in aut.edges)
    assert len({e.pos for e in aut.edges}) == 2**n
    # each set j belongs to one proposition: the edges in set j are exactly those reading it
    owners = set()
    for j in range(n):
        in_j = {e.pos for e in aut.edges if j in e.acc}
        (owner,) = [p for p in aut.aps if in_j == {e.pos for e in aut.edges if p in e.pos}]
        owners.add(owner)
    assert len(owners) == n


@pytest.mark.parametrize("n", range(1, 6))
def test_f_conjunction_needs_all_subsets(n):
    """F p1 & ... & F pn: the automaton must remember which p's were already seen (2^n subsets,
    the full set being the accepting sink `true`); with fewer states two different subsets would be
    merged and a word missing one p accepted. One acceptance set suffices (cycles are self-loops)."""
    aut = translate(parse_ltl(" & ".join(f"F p{i}" for i in range(1, n + 1))))
    assert aut.num_states == 2**n
    assert aut.num_acc == 1


@pytest.mark.parametrize(
    "text, states, acc",
    [
        ("true", 1, 0),  # one state, a true self-loop
        ("G a", 1, 0),  # a self-loop reading a; safety: no acceptance set
        ("F a", 2, 1),  # wait (unmarked loop) / seen a (accepting sink)
        ("a U b", 2, 1),
        ("a W b", 2, 0),  # like a U b but waiting forever is fine: safety
        ("a R b", 2, 0),
        ("F G a", 2, 1),  # guess the point from which a holds
        ("G F a", 1, 1),
        ("G(a -> F b)", 2, 1),  # idle / waiting for b
        ("G G a", 1, 0),
        ("G(GF(GF a))", 1, 1),  # = GF a
        ("X F G a", 2, 1),  # = F G a (suspension)
        ("X G F a", 1, 1),  # = G F a
        ("F(a | b)", 2, 1),  # one eventuality, not a choice between Fa and Fb
        ("GF(a | b) & GF(b | c)", 1, 2),
        ("GF(a & F b)", 1, 2),  # = GF a & GF b
        ("G F (p0 & F(p1 & F p2))", 1, 3),  # = GF p0 & GF p1 & GF p2
        ("F(p0 & F(p1 & F p2))", 4, 1),  # waiting for p0, then p1, then p2; then the `true` sink
        ("F G (a | G b)", 3, 1),  # = F(G a | G b): guess, then stay in G a or in G b
        ("X a", 3, 0),  # initial, then a must hold, then anything
        ("false", 1, 0),  # the empty automaton: one state without edges
        ("a & !a", 1, 0),
    ],
)
def test_sizes_by_hand(text, states, acc):
    aut = translate(parse_ltl(text))
    assert (aut.num_states, aut.num_acc) == (states, acc)


def test_false_has_no_edges_and_true_is_a_loop():
    assert translate(parse_ltl("false")).edges == ()
    assert translate(parse_ltl("F a & G !a")).edges == ()
    (loop,) = translate(parse_ltl("true")).edges
    assert (loop.src, loop.dst, loop.pos, loop.neg) == (0, 0, E, E)


def test_too_large_formula_is_a_clear_error(monkeypatch):
    from ltl_coord_core.ltl import tableau
    from ltl_coord_core.ltl.translate import TranslationLimitError

    monkeypatch.setattr(tableau, "MAX_EDGES", 100)
    with pytest.raises(TranslationLimitError, match=r"too large.*limit of 100 edges"):
        translate(parse_ltl(" & ".join(f"GF p{i}" for i in range(8))))  # 256 edges in one state
    assert translate(parse_ltl("GF p0 & GF p1")).num_states == 1


def test_deep_nesting_does_not_recurse_too_deep():
    # the parser accepts up to 200 levels; X^150 a needs 152 states (a chain, then `true`)
    aut = translate(parse_ltl("X" * 150 + "a"))
    assert aut.num_states == 152
    assert accepts(aut, [frozenset()] * 150, [fs("a")])
    assert not accepts(aut, [frozenset()] * 150, [fs()])
    assert translate(parse_ltl("(a U " * 90 + "b" + ")" * 90)).num_states == 2  # a U (a U b) = a U b


def test_aps_are_the_formula_atoms_even_when_simplified_away():
    aut = translate(parse_ltl("b | (a & !a) | G true"))
    assert aut.aps == ("a", "b")


def test_deterministic_across_hash_seeds():
    """Same formula → same automaton, independent of Python's string hash randomisation."""
    code = (
        "from ltl_coord_core.ltl.parser import parse_ltl\n"
        "from ltl_coord_core.ltl.translate import translate\n"
        "for t in ['G(a -> F(b & X c)) & GF d', '(a U b) | (c R (d W a))', 'GFa -> GFb']:\n"
        "    b = translate(parse_ltl(t))\n"
        "    print(b.num_states, b.initial, b.num_acc, [(e.src, e.dst, sorted(e.pos), sorted(e.neg),"
        " sorted(e.acc)) for e in b.edges])\n"
    )
    outputs = set()
    for seed in ("1", "2", "3"):
        env = dict(os.environ, PYTHONHASHSEED=seed, PYTHONPATH=os.pathsep.join(sys.path))
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
        assert proc.returncode == 0, proc.stderr
        outputs.add(proc.stdout)
    assert len(outputs) == 1


def test_states_are_numbered_breadth_first():
    aut = translate(parse_ltl("a U (b U (c U d))"))
    assert aut.initial == 0
    seen = [0]
    for q in seen:
        for e in aut.out(q):
            if e.dst not in seen:
                seen.append(e.dst)
    assert seen == list(range(aut.num_states))


# --- regressions --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text",
    [
        "GFa -> GFb",
        "!(GF(p0 | p1) & GF(p1 | p2))",
        "(G(p1 | F(G(p0))) & G(p2 | F(G(!p0)))) | G(p1) | G(p2)",
        # dropping F p0 from {G(..), F p0, F(p4 & F p0)} as implied let every F p0 be postponed
        # forever (found by the pattern cross-check): see tableau.reduce_state
        "[] (p3 & X<> p4 -> X(<>(p4 & <> p0)))",
        "G(a -> X F(b & F c))",
    ],
)
def test_regressions(text):
    check_cross(parse_ltl(text))
    f = parse_ltl(text)
    aut = translate(f)
    aps = tuple(sorted(s.atoms(f)))[:3]
    for prefix, loop in all_lassos(aps, 1, 2):
        assert accepts(aut, prefix, loop) == holds(f, prefix, loop), (prefix, loop)


# --- property tests -----------------------------------------------------------------------------

SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@st.composite
def formula_and_aps(draw):
    names = ("a", "b", "c", "d")[: draw(st.integers(2, 4))]
    return draw(formulas(names=names, max_leaves=8)), names


@settings(max_examples=250, **SETTINGS)
@given(formula_and_aps(), st.data())
def test_accepts_agrees_with_holds(fa, data):
    f, names = fa
    aut = translate(f)
    for prefix, loop in data.draw(st.lists(lassos(names, max_prefix=3, max_loop=3), min_size=6, max_size=6)):
        assert accepts(aut, prefix, loop) == holds(f, prefix, loop), (s.to_string(f), prefix, loop)


@settings(max_examples=200, **SETTINGS)
@given(formula_and_aps())
def test_cross_check_with_negation(fa):
    check_cross(fa[0])


def test_pattern_files_are_there():
    assert len(pattern_formulas()) == 114


def bounded_formulas(names=("a", "b", "c")):
    """Formulas over literals, &, |, X only (what `recurrence.py` optimises under G F)."""
    leaves = st.sampled_from(names).map(s.Atom) | st.sampled_from(names).map(lambda n: s.Not(s.Atom(n)))
    return st.recursive(
        leaves,
        lambda inner: st.one_of(
            inner.map(s.Next),
            st.lists(inner, min_size=2, max_size=2).map(lambda xs: s.And(tuple(xs))),
            st.lists(inner, min_size=2, max_size=2).map(lambda xs: s.Or(tuple(xs))),
        ),
        max_leaves=5,
    )


@settings(max_examples=150, **SETTINGS)
@given(bounded_formulas(), st.one_of(st.none(), bounded_formulas(), formulas(max_leaves=5)), st.data())
def test_one_match_at_a_time_for_gf_of_bounded(phi, other, data):
    """G F φ with φ bounded starts a match only when none runs (recurrence.py): same language."""
    f = s.Always(s.Eventually(phi))
    if isinstance(other, s.Formula):
        f = s.And((f, s.Always(s.Eventually(other)) if data.draw(st.booleans()) else other))
    aut = translate(f)
    for prefix, loop in data.draw(st.lists(lassos(max_prefix=3, max_loop=6), min_size=8, max_size=8)):
        assert accepts(aut, prefix, loop) == holds(f, prefix, loop), (s.to_string(f), prefix, loop)
    check_cross(f)


def test_gf_of_a_sequence_is_a_cycle():
    """G F (r & X(g & X(m & X b))) — the paper's phi1 shape: wait, then read r, g, m, b in turn
    (4 states, one set on the r edge); overlapping matches need no states of their own."""
    aut = translate(parse_ltl("G F (r1 & X (g1 & X (m1 & X b1)))"))
    assert (aut.num_states, aut.num_acc, len(aut.edges)) == (4, 1, 5)
    sequence = "p9"
    for i in range(8, -1, -1):
        sequence = f"p{i} & X({sequence})"
    chain = translate(parse_ltl(f"G F ({sequence})"))
    assert chain.num_states == 10


@pytest.mark.parametrize("text", pattern_formulas())
def test_pattern_formulas(text):
    f = parse_ltl(text)
    check_cross(f)
    rng = random.Random(text)
    aps = sorted(s.atoms(f))
    for formula in (f, s.Not(f)):
        aut = translate(formula)
        for _ in range(12):
            prefix = [frozenset(p for p in aps if rng.random() < 0.5) for _ in range(rng.randrange(4))]
            loop = [frozenset(p for p in aps if rng.random() < 0.5) for _ in range(1 + rng.randrange(3))]
            assert accepts(aut, prefix, loop) == holds(formula, prefix, loop), (prefix, loop)


# --- bigger run (opt-in) ------------------------------------------------------------------------


@pytest.mark.slow
@settings(max_examples=3000, **SETTINGS)
@given(formula_and_aps(), st.data())
def test_accepts_agrees_with_holds_many(fa, data):
    f, names = fa
    aut = translate(f)
    words = st.lists(lassos(names, max_prefix=4, max_loop=4), min_size=10, max_size=10)
    for prefix, loop in data.draw(words):
        assert accepts(aut, prefix, loop) == holds(f, prefix, loop), (s.to_string(f), prefix, loop)
    check_cross(f)


@pytest.mark.slow
@settings(max_examples=400, **SETTINGS)
@given(st.tuples(formulas(names=("a", "b"), max_leaves=6)))
def test_exhaustive_short_lassos(t):
    (f,) = t
    aut = translate(f)
    for prefix, loop in all_lassos(("a", "b"), 2, 2):
        assert accepts(aut, prefix, loop) == holds(f, prefix, loop), (s.to_string(f), prefix, loop)
