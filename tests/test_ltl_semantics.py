"""`holds`: LTL on ultimately periodic words, the independent semantics."""

from __future__ import annotations

from functools import cache

import pytest
from hypothesis import given, settings

from ltl_coord_core.ltl.parser import parse_ltl
from ltl_coord_core.ltl.semantics import evaluate, holds
from ltl_coord_core.ltl.syntax import (
    Always,
    And,
    Atom,
    Equiv,
    Eventually,
    FalseF,
    Implies,
    Next,
    Not,
    Or,
    Release,
    StrongRelease,
    TrueF,
    Until,
    WeakUntil,
    Xor,
)
from ltl_strategies import formulas, lassos

E = frozenset()
A = frozenset({"a"})
B = frozenset({"b"})
AB = frozenset({"a", "b"})


# Truth values derived by hand from the definitions on the word prefix·loop^ω.
@pytest.mark.parametrize(
    "text, prefix, loop, expected",
    [
        # a, then nothing forever
        ("a", [A], [E], True),
        ("Xa", [A], [E], False),
        ("Fa", [A], [E], True),
        ("Ga", [A], [E], False),
        ("GFa", [A], [E], False),
        ("FG!a", [A], [E], True),
        ("XG!a", [A], [E], True),
        # (a b)^ω
        ("GFa & GFb", [], [A, B], True),
        ("G(a | b)", [], [A, B], True),
        ("a U b", [], [A, B], True),
        ("b U a", [], [A, B], True),
        ("G(a -> Xb)", [], [A, B], True),
        ("G(a -> Xa)", [], [A, B], False),
        ("FGa", [], [A, B], False),
        ("X(b & Xa)", [], [A, B], True),
        ("G(a xor b)", [], [A, B], True),
        ("G(a <-> !b)", [], [A, B], True),
        # a forever, b never
        ("a U b", [A, A], [A], False),
        ("a W b", [A, A], [A], True),
        ("a R b", [A, A], [A], False),
        ("b R a", [A, A], [A], True),
        ("b M a", [A, A], [A], False),
        # b, b, then a&b once, then nothing
        ("a M b", [B, B, AB], [E], True),
        ("a R b", [B, B, AB], [E], True),
        ("a U b", [B, B, AB], [E], True),
        ("b U a", [B, B, AB], [E], True),
        ("!a U (a & b)", [B, B, AB], [E], True),
        ("G b", [B, B, AB], [E], False),
        ("a M b", [B, B], [B], False),
        ("a R b", [B, B], [B], True),
        # the successor of the loop's last position is the loop's first: XXXa at 0 reads position 3
        ("XXXa", [E], [A, E], True),
        ("XXa", [E], [A, E], False),
        ("XXXXXa", [E], [A, E], True),
        # constants
        ("true", [], [E], True),
        ("false", [], [E], False),
        ("G true U false", [], [A], False),
        ("false R false", [], [A], False),
        ("true W false", [], [A], True),
        ("F false -> G a", [], [E], True),
        # the paper's task phi1 on its published plan: r1 g1 m1 b1 repeated from c1
        (
            "G F (r1 & X (g1 & X (m1 & X b1)))",
            [frozenset()],
            [frozenset({"r1"}), frozenset({"g1"}), frozenset({"m1"}), frozenset({"b1"})],
            True,
        ),
        (
            "G F (r1 & X (g1 & X (m1 & X b1)))",
            [frozenset()],
            [frozenset({"r1"}), frozenset({"m1"}), frozenset({"g1"}), frozenset({"b1"})],
            False,
        ),
    ],
)
def test_holds_matches_hand_derived_values(text, prefix, loop, expected):
    assert holds(parse_ltl(text), prefix, loop) is expected


def test_evaluate_gives_values_at_every_lasso_position():
    # positions: 0:{} 1:{a} 2:{} with 2 -> 1
    f = parse_ltl("X a")
    assert evaluate(f, [E], [A, E]) == (True, False, True)
    assert evaluate(parse_ltl("!a U a"), [E], [A, E]) == (True, True, True)
    assert evaluate(parse_ltl("a U Xa"), [E, A], [E]) == (True, False, False)


def test_empty_loop_is_rejected():
    with pytest.raises(ValueError, match="non-empty"):
        holds(Atom("a"), [A], [])


def test_letters_may_be_any_iterables_of_names():
    assert holds(parse_ltl("a & X b"), [["a"], ("b",)], [set()])


def _oracle(formula, prefix, loop):
    """Naive semantics by the textbook definitions over absolute positions.

    On prefix·loop^ω, position k has the same suffix as `norm(k)`, and from any position every
    reachable suffix occurs within the next `len(prefix) + len(loop)` positions; so the quantifiers
    "for some/all k >= i" of U, R, W, M, F, G range over that window without changing their value.
    """
    p, n = len(prefix), len(prefix) + len(loop)
    word = list(prefix) + list(loop)

    def norm(k):
        return k if k < p else p + (k - p) % len(loop)

    @cache
    def ev(f, i):
        window = range(i, i + n)
        if isinstance(f, TrueF):
            return True
        if isinstance(f, FalseF):
            return False
        if isinstance(f, Atom):
            return f.name in word[i]
        if isinstance(f, Not):
            return not ev(f.arg, i)
        if isinstance(f, And):
            return all(ev(x, i) for x in f.args)
        if isinstance(f, Or):
            return any(ev(x, i) for x in f.args)
        if isinstance(f, Implies):
            return (not ev(f.left, i)) or ev(f.right, i)
        if isinstance(f, Equiv):
            return ev(f.left, i) == ev(f.right, i)
        if isinstance(f, Xor):
            return ev(f.left, i) != ev(f.right, i)
        if isinstance(f, Next):
            return ev(f.arg, norm(i + 1))
        if isinstance(f, Eventually):
            return any(ev(f.arg, norm(k)) for k in window)
        if isinstance(f, Always):
            return all(ev(f.arg, norm(k)) for k in window)

        def until(lhs, rhs):
            return any(rhs(norm(k)) and all(lhs(norm(j)) for j in range(i, k)) for k in window)

        def release(lhs, rhs):
            return all(rhs(norm(k)) or any(lhs(norm(j)) for j in range(i, k)) for k in window)

        def left(k):
            return ev(f.left, k)

        def right(k):
            return ev(f.right, k)

        if isinstance(f, Until):
            return until(left, right)
        if isinstance(f, WeakUntil):
            return until(left, right) or all(left(norm(k)) for k in window)
        if isinstance(f, Release):
            return release(left, right)
        if isinstance(f, StrongRelease):
            return release(left, right) and any(left(norm(k)) for k in window)
        raise TypeError(f)

    return tuple(ev(formula, i) for i in range(n))


@settings(max_examples=400, deadline=None)
@given(formulas(max_leaves=15), lassos())
def test_fixpoint_evaluation_agrees_with_the_naive_oracle(f, word):
    prefix, loop = word
    assert evaluate(f, prefix, loop) == _oracle(f, prefix, loop)


@settings(max_examples=200, deadline=None)
@given(formulas(max_leaves=10), lassos())
def test_duality_laws_hold(f, word):
    prefix, loop = word
    g = Atom("b")
    assert holds(Not(Eventually(f)), prefix, loop) == holds(Always(Not(f)), prefix, loop)
    assert holds(Release(f, g), prefix, loop) == holds(Not(Until(Not(f), Not(g))), prefix, loop)
    assert holds(WeakUntil(f, g), prefix, loop) == holds(Or((Until(f, g), Always(f))), prefix, loop)
    assert holds(StrongRelease(f, g), prefix, loop) == holds(
        And((Release(f, g), Eventually(f))), prefix, loop
    )


@settings(max_examples=100, deadline=None)
@given(formulas(max_leaves=10), lassos(max_prefix=2, max_loop=3))
def test_value_depends_only_on_the_word_not_its_lasso_presentation(f, word):
    prefix, loop = word
    # the same word: loop unrolled twice, and one loop letter moved into the prefix
    assert holds(f, prefix, loop) == holds(f, prefix, loop + loop)
    assert holds(f, prefix, loop) == holds(f, prefix + loop[:1], loop[1:] + loop[:1])
