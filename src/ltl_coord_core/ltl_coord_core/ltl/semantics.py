"""Direct LTL semantics on ultimately periodic words (the test oracle of the translator).

The word is `prefix · loop^ω`; its distinct suffixes are the lasso positions `0 .. n-1`
(`n = len(prefix) + len(loop)`), position `i` followed by `i + 1`, and the last one by the loop's first
position `len(prefix)`. Each subformula is evaluated once, bottom-up, to a tuple of truth values over
the positions: Boolean operators pointwise, `X` by the successor, the until family as fixpoints of
their one-step expansions — least for `U`, `M`, `F` (the eventuality must be met), greatest for
`R`, `W`, `G` (the obligation may hold forever). This module shares only the syntax tree with the
translator.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence

from ltl_coord_core.ltl.syntax import (
    BINARY_TYPES,
    Always,
    And,
    Atom,
    Equiv,
    Eventually,
    FalseF,
    Formula,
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
    children,
)

__all__ = ["holds", "evaluate"]

Letter = frozenset[str]
Step = Callable[[bool, bool, bool], bool]


def holds(formula: Formula, prefix: Sequence[Iterable[str]], loop: Sequence[Iterable[str]]) -> bool:
    """True iff the word `prefix · loop^ω` (letters = sets of true propositions) satisfies `formula`."""
    return evaluate(formula, prefix, loop)[0]


def evaluate(
    formula: Formula, prefix: Sequence[Iterable[str]], loop: Sequence[Iterable[str]]
) -> tuple[bool, ...]:
    """Truth value of `formula` at every lasso position (`0 .. len(prefix)+len(loop)-1`)."""
    if len(loop) == 0:
        raise ValueError("the loop of an ultimately periodic word must be non-empty")
    word = [frozenset(letter) for letter in prefix] + [frozenset(letter) for letter in loop]
    n = len(word)
    succ = tuple(range(1, n)) + (len(prefix),)
    values: dict[Formula, tuple[bool, ...]] = {}
    stack: list[tuple[Formula, bool]] = [(formula, False)]
    while stack:
        node, expanded = stack.pop()
        if node in values:
            continue
        if not expanded:
            stack.append((node, True))
            stack.extend((c, False) for c in children(node) if c not in values)
            continue
        values[node] = _node_values(node, word, succ, values)
    return values[formula]


def _node_values(
    node: Formula,
    word: list[Letter],
    succ: tuple[int, ...],
    values: dict[Formula, tuple[bool, ...]],
) -> tuple[bool, ...]:
    n = len(word)
    if isinstance(node, TrueF):
        return (True,) * n
    if isinstance(node, FalseF):
        return (False,) * n
    if isinstance(node, Atom):
        return tuple(node.name in letter for letter in word)
    if isinstance(node, Not):
        return tuple(not v for v in values[node.arg])
    if isinstance(node, And):
        cols = [values[a] for a in node.args]
        return tuple(all(c[i] for c in cols) for i in range(n))
    if isinstance(node, Or):
        cols = [values[a] for a in node.args]
        return tuple(any(c[i] for c in cols) for i in range(n))
    if isinstance(node, Next):
        arg = values[node.arg]
        return tuple(arg[succ[i]] for i in range(n))
    if isinstance(node, Eventually):
        # F g = least x with x_i = g_i | x_succ(i)
        return _fixpoint(values[node.arg], values[node.arg], succ, False, lambda f, g, x: g or x)
    if isinstance(node, Always):
        # G f = greatest x with x_i = f_i & x_succ(i)
        return _fixpoint(values[node.arg], values[node.arg], succ, True, lambda f, g, x: f and x)
    if not isinstance(node, BINARY_TYPES):
        raise TypeError(f"not an LTL formula: {node!r}")
    left, right = values[node.left], values[node.right]
    if isinstance(node, Implies):
        return tuple((not a) or b for a, b in zip(left, right))
    if isinstance(node, Equiv):
        return tuple(a == b for a, b in zip(left, right))
    if isinstance(node, Xor):
        return tuple(a != b for a, b in zip(left, right))
    if isinstance(node, Until):
        # f U g = least x with x_i = g_i | (f_i & x_succ(i))
        return _fixpoint(left, right, succ, False, lambda f, g, x: g or (f and x))
    if isinstance(node, StrongRelease):
        # f M g = least x with x_i = g_i & (f_i | x_succ(i))
        return _fixpoint(left, right, succ, False, lambda f, g, x: g and (f or x))
    if isinstance(node, Release):
        # f R g = greatest x with x_i = g_i & (f_i | x_succ(i))
        return _fixpoint(left, right, succ, True, lambda f, g, x: g and (f or x))
    if isinstance(node, WeakUntil):
        # f W g = greatest x with x_i = g_i | (f_i & x_succ(i))
        return _fixpoint(left, right, succ, True, lambda f, g, x: g or (f and x))
    raise TypeError(f"not an LTL formula: {node!r}")


def _fixpoint(
    left: tuple[bool, ...],
    right: tuple[bool, ...],
    succ: tuple[int, ...],
    start: bool,
    step: Step,
) -> tuple[bool, ...]:
    """Least (`start=False`) or greatest (`start=True`) solution of `x_i = step(l_i, r_i, x_succ(i))`.

    Chaotic (Gauss-Seidel) iteration of a monotone map from the bottom or top element, sweeping the
    positions backwards so values flow against the successor edges; it stops when a sweep changes
    nothing, which takes at most a few sweeps.
    """
    n = len(succ)
    x = [start] * n
    changed = True
    while changed:
        changed = False
        for i in range(n - 1, -1, -1):
            value = step(left[i], right[i], x[succ[i]])
            if value != x[i]:
                x[i] = value
                changed = True
    return tuple(x)
