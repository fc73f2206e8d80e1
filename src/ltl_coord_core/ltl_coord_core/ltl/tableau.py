"""On-the-fly tableau: NNF formula → transition-based generalized Büchi graph (Couvreur's method).

A state is a set of obligation formulas (their conjunction), kept reduced (`reduce_state`: only
reductions that are sound with promise-based acceptance). Each state is expanded into its
*next-step normal form*:
a list of terms (guard cube, next obligations, promises). Expansion rules:

    f U g = g | (f & X(f U g) & promise(f U g))      F g = g | (X F g & promise(F g))
    f R g = (f & g) | (g & X(f R g))                 G g = g & X G g

One acceptance set per Until/Eventually node: an edge is in set j unless its term *promises* j (the
formula stays pending). A run is accepting iff no eventuality stays pending forever.
A `G F φ` conjunct with a bounded φ only waits while a match of φ is running (`recurrence.py`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Never

from .budget import DEFAULT_MAX_EDGES, Budget, BudgetClock
from .implication import contradicts, implies
from .nnf import (
    ALWAYS,
    AND,
    AP,
    EVENTUALLY,
    FALSE,
    FALSE_OP,
    NAP,
    NEXT,
    OR,
    RELEASE,
    TRUE_OP,
    UNTIL,
    Node,
    conjuncts,
    sort_nodes,
)
from .nnf import TRUE as TRUE_NODE
from .recurrence import bounded_recurrences


@dataclass(frozen=True)
class Term:
    """One disjunct of a next-step normal form."""

    pos: frozenset[str]
    neg: frozenset[str]
    nxt: frozenset[Node]
    prom: frozenset[Node]


@dataclass
class TableauGraph:
    """The explored graph: states in BFS order, raw edges (src, dst, pos, neg, promises)."""

    states: list[frozenset[Node]]
    edges: list[tuple[int, int, frozenset[str], frozenset[str], frozenset[Node]]]
    eventualities: list[Node]


# Covariant frozenset: the one empty set serves as a set of names and as a set of nodes.
_EMPTY: frozenset[Never] = frozenset()
_TRUE_TERM = Term(_EMPTY, _EMPTY, _EMPTY, _EMPTY)
_PRUNE_LIMIT = 160
MAX_EDGES = DEFAULT_MAX_EDGES
"""Default bound on the tableau's edges (and on the terms of one expansion): beyond it the translation stops
with `TranslationLimitError` instead of exhausting memory (`GF p1 & ... & GF p18` has 2^18)."""


class TranslationLimitError(ValueError):
    """The translation would exceed its budget (`MAX_EDGES` per expansion, `Budget` overall)."""

    def __init__(self, what: str, reason: str = ""):
        super().__init__(
            f"formula too large to translate: {reason or f'{what} exceeds the limit of {MAX_EDGES} edges'}"
        )


class Expander:
    """Caches the normal forms of nodes and the reduced form of obligation sets."""

    def __init__(
        self, recurrences: dict[Node, frozenset[Node]] | None = None, clock: BudgetClock | None = None
    ) -> None:
        self._expansions: dict[int, tuple[Term, ...]] = {}
        self._normal: dict[frozenset[Node], frozenset[Node] | None] = {}
        self._recurrences = recurrences or {}
        self._clock = clock  # the translation's budget, checked while one state expands

    def normalize(self, obligations: frozenset[Node]) -> frozenset[Node] | None:
        """The reduced obligation set equivalent to `obligations`; None when contradictory."""
        if len(obligations) <= 1:
            if FALSE in obligations:
                return None
            return obligations
        try:
            return self._normal[obligations]
        except KeyError:
            pass
        result = reduce_state(obligations)
        self._normal[obligations] = result
        return result

    def expand_state(self, state: frozenset[Node]) -> tuple[Term, ...]:
        terms: tuple[Term, ...] = (_TRUE_TERM,)
        for c in sorted(state, key=_expansion_order):
            threads = self._recurrences.get(c)
            if threads is not None and not threads.isdisjoint(state):
                # G F φ while a match of φ is running: only wait (see recurrence.py)
                expansion: tuple[Term, ...] = (Term(_EMPTY, _EMPTY, frozenset((c,)), frozenset(c.args)),)
            else:
                expansion = self.expand(c)
            terms = self._product(terms, expansion)
            if not terms:
                break
        return terms

    def expand(self, f: Node) -> tuple[Term, ...]:
        cached = self._expansions.get(id(f))
        if cached is None:
            cached = self._expand(f)
            self._expansions[id(f)] = cached
        return cached

    def _expand(self, f: Node) -> tuple[Term, ...]:
        op = f.op
        if op == TRUE_OP:
            return (_TRUE_TERM,)
        if op == FALSE_OP:
            return ()
        if op == AP:
            return (Term(frozenset((f.ap,)), _EMPTY, _EMPTY, _EMPTY),)
        if op == NAP:
            return (Term(_EMPTY, frozenset((f.ap,)), _EMPTY, _EMPTY),)
        if op == AND:
            terms: tuple[Term, ...] = (_TRUE_TERM,)
            for a in sorted(f.args, key=_expansion_order):
                terms = self._product(terms, self.expand(a))
                if not terms:
                    break
            return terms
        if op == OR:
            out: list[Term] = []
            for a in f.args:
                out.extend(self.expand(a))
            return _prune(out)
        if op == NEXT:
            nxt = self.normalize(frozenset(conjuncts(f.args[0])))
            return () if nxt is None else (Term(_EMPTY, _EMPTY, nxt, _EMPTY),)
        if op == EVENTUALLY:
            pending = Term(_EMPTY, _EMPTY, frozenset((f,)), frozenset((f,)))
            return _prune(list(self.expand(f.args[0])) + [pending])
        if op == ALWAYS:
            return self._product(self.expand(f.args[0]), (Term(_EMPTY, _EMPTY, frozenset((f,)), _EMPTY),))
        if op == UNTIL:
            left, right = f.args
            pending = Term(_EMPTY, _EMPTY, frozenset((f,)), frozenset((f,)))
            return _prune(list(self.expand(right)) + list(self._product(self.expand(left), (pending,))))
        if op == RELEASE:
            left, right = f.args
            stay = Term(_EMPTY, _EMPTY, frozenset((f,)), _EMPTY)
            both = self._product(self.expand(left), self.expand(right))
            return _prune(list(both) + list(self._product(self.expand(right), (stay,))))
        raise ValueError(f"unknown operator {op!r}")

    def _product(self, xs: tuple[Term, ...], ys: tuple[Term, ...]) -> tuple[Term, ...]:
        out: list[Term] = []
        for x in xs:
            for y in ys:
                pos = x.pos | y.pos
                neg = x.neg | y.neg
                if not pos.isdisjoint(neg):
                    continue
                if y.nxt and x.nxt:
                    nxt = self.normalize(x.nxt | y.nxt)
                    if nxt is None:
                        continue
                else:
                    nxt = x.nxt or y.nxt
                out.append(Term(pos, neg, nxt, x.prom | y.prom))
            if len(out) > MAX_EDGES:
                raise TranslationLimitError("the expansion of one state")
            over = self._clock.over(0, len(out)) if self._clock is not None else ""
            if over:
                raise TranslationLimitError("the expansion of one state", over)
        return _prune(out)


def reduce_state(obligations: frozenset[Node]) -> frozenset[Node] | None:
    """An obligation set accepting the same words under the promise-based acceptance; None if
    contradictory.

    Dropping a conjunct implied by another is *not* sound in general with promises: in
    `{F(a & F b), F b}` the conjunct `F b` is implied, but each time `F(a & F b)` is met it
    postpones a fresh `F b`, and `F b` would never be checked (a regression test holds it). Two rules are
    sound (the failure of a dropped conjunct is traced to a conjunct that is expanded anyway, or to
    a strictly smaller one, so a failing run still has an eventuality pending forever):
    - drop c when it is *effectively present*: a conjunct (via `&`, the body of `G`, the right side
      of `R`) of another kept member, which expands it with the same promise (`GF a & F a = GF a`);
    - drop c when a strictly smaller member implies it (syntactic implication).
    """
    items: set[Node] = set()
    for c in obligations:
        if c is FALSE:
            return None
        if c.op == AND:
            items.update(c.args)
        elif c is not TRUE_NODE:
            items.add(c)
    ordered = sorted(items, key=_size_order)
    for i, c in enumerate(ordered):
        for d in ordered[i + 1 :]:
            if contradicts(c, d):
                return None
    kept = [
        c for i, c in enumerate(ordered) if not any(d.size < c.size and implies(d, c) for d in ordered[:i])
    ]
    present: set[Node] = set()
    for d in kept:
        present.update(_effective_parts(d))
    return frozenset(c for c in kept if c not in present)


def _size_order(f: Node) -> tuple[int, str]:
    return (f.size, f.key)


_EFFECTIVE: dict[int, frozenset[Node]] = {}


def _effective_parts(f: Node) -> frozenset[Node]:
    """Proper subformulas that the expansion of f always expands too (with their own promises)."""
    cached = _EFFECTIVE.get(id(f))
    if cached is not None:
        return cached
    parts: set[Node] = set()
    if f.op == AND:
        children = f.args
    elif f.op == ALWAYS:
        children = (f.args[0],)
    elif f.op == RELEASE:
        children = (f.args[1],)
    else:
        children = ()
    for c in children:
        parts.add(c)
        parts.update(_effective_parts(c))
    result = frozenset(parts)
    _EFFECTIVE[id(f)] = result
    return result


def _expansion_order(f: Node) -> tuple[int, str]:
    """Literals first (they cut contradictory products early), then by canonical key."""
    return (0 if f.is_literal else 1, f.key)


def _weakness(t: Term) -> tuple[int, int, int]:
    return (len(t.pos) + len(t.neg), len(t.nxt), len(t.prom))


def _prune(terms: list[Term]) -> tuple[Term, ...]:
    """Drop duplicates and (for lists up to `_PRUNE_LIMIT`) terms subsumed by one with a weaker
    guard, fewer obligations and fewer promises. The order stays deterministic (it follows the
    canonical order of the conjuncts and disjuncts expanded)."""
    unique = list(dict.fromkeys(terms))
    if len(unique) > _PRUNE_LIMIT or len(unique) < 2:
        return tuple(unique)
    unique.sort(key=_weakness)
    # each term as a bit set over its literals, obligations and promises: k subsumes t iff
    # k's bits are a subset of t's
    bits: dict[tuple[int, object], int] = {}
    kept: list[Term] = []
    kept_masks: list[int] = []
    for t in unique:
        mask = 0
        for tag, items in ((0, t.pos), (1, t.neg), (2, t.nxt), (3, t.prom)):
            for x in items:
                mask |= 1 << bits.setdefault((tag, x), len(bits))
        outside = ~mask
        if any(not (k & outside) for k in kept_masks):
            continue
        kept.append(t)
        kept_masks.append(mask)
    return tuple(kept)


def build(formula: Node, budget: Budget | None = None) -> TableauGraph | None:
    """Explore the tableau of `formula` breadth-first; None when the formula reduces to false.

    `TranslationLimitError` as soon as the states, edges or seconds exceed `budget`."""
    clock = (budget or Budget()).clock()
    expander = Expander(bounded_recurrences(formula), clock)
    init = expander.normalize(frozenset(conjuncts(formula))) if formula is not FALSE else None
    if init is None:
        return None
    states: list[frozenset[Node]] = [init]
    index: dict[frozenset[Node], int] = {init: 0}
    edges: list[tuple[int, int, frozenset[str], frozenset[str], frozenset[Node]]] = []
    eventualities: set[Node] = set()
    i = 0
    while i < len(states):
        for t in expander.expand_state(states[i]):
            j = index.get(t.nxt)
            if j is None:
                j = len(states)
                index[t.nxt] = j
                states.append(t.nxt)
            edges.append((i, j, t.pos, t.neg, t.prom))
            eventualities.update(t.prom)
        over = clock.over(len(states), len(edges))
        if over:
            raise TranslationLimitError("the tableau", over)
        i += 1
    return TableauGraph(states, edges, sort_nodes(eventualities))
