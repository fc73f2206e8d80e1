"""Hypothesis strategies for LTL formulas and lasso words, shared by the LTL test files."""

from __future__ import annotations

from hypothesis import strategies as st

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

UNARY = (Not, Next, Eventually, Always)
BINARY = (Implies, Equiv, Xor, Until, Release, WeakUntil, StrongRelease)


def formulas(names=("a", "b", "c"), max_leaves: int = 12):
    """Random syntax trees over `names`, every node type included."""
    leaves = st.one_of(
        st.sampled_from([TrueF(), FalseF()]),
        st.sampled_from(tuple(names)).map(Atom),
    )

    def extend(inner):
        return st.one_of(
            st.tuples(st.sampled_from(UNARY), inner).map(lambda t: t[0](t[1])),
            st.tuples(st.sampled_from(BINARY), inner, inner).map(lambda t: t[0](t[1], t[2])),
            st.lists(inner, min_size=2, max_size=3).map(lambda xs: And(tuple(xs))),
            st.lists(inner, min_size=2, max_size=3).map(lambda xs: Or(tuple(xs))),
        )

    return st.recursive(leaves, extend, max_leaves=max_leaves)


def lassos(names=("a", "b", "c"), max_prefix: int = 4, max_loop: int = 4):
    """(prefix, loop) pairs of letters (frozensets of true propositions), loop non-empty."""
    letter = st.frozensets(st.sampled_from(tuple(names)))
    return st.tuples(st.lists(letter, max_size=max_prefix), st.lists(letter, min_size=1, max_size=max_loop))
