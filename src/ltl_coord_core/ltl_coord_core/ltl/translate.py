"""LTL → transition-based generalized Büchi automaton, our own translator.

Pipeline: NNF with local rewriting (`rewrite.to_nnf`), implication-based simplification
(`rewrite.simplify`), on-the-fly tableau with promises (`tableau.build`, with one match at a time
for `G F` of bounded formulas, `recurrence.py`), then reductions (`reduce.reduce`: useless states,
acceptance sets, bisimulation, edge merging, direct simulation). Deterministic: the same formula
always gives the same automaton, states numbered breadth-first from the initial state 0.
"""

from __future__ import annotations

import gc
from collections.abc import Iterator
from contextlib import contextmanager

from . import syntax as s
from .automaton import Buchi, Edge
from .budget import Budget
from .graph import Graph
from .nnf import Node
from .reduce import reduce
from .rewrite import simplify, to_nnf
from .tableau import MAX_EDGES, TranslationLimitError, build

__all__ = ["translate", "empty_automaton", "TranslationLimitError", "MAX_EDGES"]


def translate(formula: s.Formula, budget: Budget | None = None) -> Buchi:
    """A TGBA accepting exactly the words satisfying `formula`; its APs are the formula's atoms.

    Raises `TranslationLimitError` (a ValueError) when the tableau would exceed `budget` (default
    `Budget()`: states, `MAX_EDGES` edges, seconds).
    """
    aps = tuple(sorted(s.atoms(formula)))
    with _gc_paused():
        graph = _translate_graph(formula, budget)
    if graph is None:
        return empty_automaton(aps)
    return Buchi(
        aps=aps,
        num_states=graph.num_states,
        initial=graph.initial,
        edges=tuple(Edge(src, dst, pos, neg, acc) for src, dst, pos, neg, acc in graph.edges),
        num_acc=graph.num_acc,
    )


def _translate_graph(formula: s.Formula, budget: Budget | None) -> Graph | None:
    node = simplify(to_nnf(formula))
    tableau = build(node, budget)
    if tableau is None:
        return None
    num_acc = len(tableau.eventualities)
    marks: dict[frozenset[Node], frozenset[int]] = {}
    edges = []
    for src, dst, pos, neg, prom in tableau.edges:
        acc = marks.get(prom)
        if acc is None:
            # an edge is in set j unless it promises eventuality j (which then stays pending)
            acc = marks[prom] = frozenset(j for j, u in enumerate(tableau.eventualities) if u not in prom)
        edges.append((src, dst, pos, neg, acc))
    return reduce(Graph(len(tableau.states), 0, edges, num_acc))


@contextmanager
def _gc_paused() -> Iterator[None]:
    """The construction allocates many small, acyclic objects; the cyclic garbage collector's
    repeated full scans cost more than the translation itself on the larger families."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def empty_automaton(aps: tuple[str, ...]) -> Buchi:
    """The automaton of `false`: one state, no edges."""
    return Buchi(aps=aps, num_states=1, initial=0, edges=(), num_acc=0)
