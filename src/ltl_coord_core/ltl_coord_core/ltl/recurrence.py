"""One match at a time for `G F φ` with a bounded φ (a tableau optimisation).

For `G F φ` where φ uses only literals, `&`, `|` and `X` (a *bounded* formula: it looks at most
d = X-depth steps ahead), the plain tableau may start a new match of φ at every step while earlier
matches are still being checked, so `G F (r & X(g & X(m & X b)))` gets a state for every set of
overlapping matches (2^3 here). Starting a match only when none is running is enough:

- sound: it only removes transitions;
- complete: a word with infinitely many matches has infinitely many pairwise more than d apart;
  a run that starts exactly at those (and keeps `F φ` pending elsewhere) finds no match running
  at each of them and visits the acceptance set of `F φ` infinitely often.

"A match is running" must be visible in the state: the obligations that φ's matches create (the
conjuncts of its `X` arguments, `thread_nodes`) must be obligations that nothing else in the
formula can create. `bounded_recurrences` returns the `G F φ` nodes for which that holds.
"""

from __future__ import annotations

from .nnf import (
    ALWAYS,
    AND,
    EVENTUALLY,
    FALSE_OP,
    LITERAL_OPS,
    NEXT,
    OR,
    RELEASE,
    TRUE_OP,
    UNTIL,
    Node,
    conjuncts,
)

_BOUNDED_OPS = LITERAL_OPS | {AND, OR, NEXT, TRUE_OP, FALSE_OP}
_TEMPORAL_OPS = frozenset({EVENTUALLY, ALWAYS, UNTIL, RELEASE})


def bounded_recurrences(formula: Node) -> dict[Node, frozenset[Node]]:
    """{`G F φ` node: the obligations its matches create} for every eligible node of `formula`."""
    candidates = [n for n in _dag(formula, None) if _is_candidate(n)]
    out: dict[Node, frozenset[Node]] = {}
    for g in candidates:
        threads = thread_nodes(g.args[0].args[0])
        if not threads:
            continue
        if threads.isdisjoint(_obligations(formula, g)):
            out[g] = threads
    return out


def _is_candidate(n: Node) -> bool:
    return n.op == ALWAYS and n.args[0].op == EVENTUALLY and _is_bounded(n.args[0].args[0])


def _is_bounded(f: Node) -> bool:
    return all(n.op in _BOUNDED_OPS for n in _dag(f, None))


def thread_nodes(phi: Node) -> frozenset[Node]:
    """The obligations expanding φ can leave for later steps: conjuncts of its `X` arguments."""
    out: set[Node] = set()
    for n in _dag(phi, None):
        if n.op == NEXT:
            out.update(conjuncts(n.args[0]))
    return frozenset(out)


def _obligations(formula: Node, skip: Node) -> set[Node]:
    """Every obligation a state can hold that does not come from `skip`'s own expansion."""
    out: set[Node] = set(conjuncts(formula))
    for n in _dag(formula, skip):
        if n.op == NEXT:
            out.update(conjuncts(n.args[0]))
        elif n.op in _TEMPORAL_OPS:
            out.add(n)
    out.discard(skip)
    return out


def _dag(root: Node, skip: Node | None) -> list[Node]:
    """The distinct nodes reachable from root, not entering `skip`."""
    seen: set[int] = set()
    order: list[Node] = []
    stack = [root]
    while stack:
        n = stack.pop()
        if id(n) in seen or n is skip:
            continue
        seen.add(id(n))
        order.append(n)
        stack.extend(n.args)
    return order
