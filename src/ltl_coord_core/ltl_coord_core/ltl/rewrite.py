"""From a syntax tree to a simplified NNF formula (`nnf.Node`).

`to_nnf` pushes negations to the atoms and expresses `->`, `<->`, `xor`, `W`, `M` with the core
operators (`a W b = b R (a | b)`, `a M b = b U (a & b)`); the `nnf.mk_*` constructors apply the local
rules on the way. `simplify` then applies implication-based rules (Somenzi–Bloem) bottom-up:
in a conjunction a conjunct implied by another is dropped and two contradicting conjuncts give
false (dually for disjunctions); `a U b = b` and `a R b = b` when `a` implies `b`, and the
"merge" rules `(a U c) & (b U c) = (a & b) U c`, `(a R b) | (a R c)` … as in Spot.
"""

from __future__ import annotations

from . import syntax as s
from .implication import contradicts, implies
from .nnf import (
    ALWAYS,
    AND,
    EVENTUALLY,
    FALSE,
    NEXT,
    OR,
    RELEASE,
    TRUE,
    UNTIL,
    Node,
    mk_always,
    mk_and,
    mk_ap,
    mk_eventually,
    mk_nap,
    mk_next,
    mk_or,
    mk_release,
    mk_until,
    negate,
    sort_nodes,
)


def to_nnf(formula: s.Formula, negated: bool = False) -> Node:
    """The NNF node of `formula` (of `!formula` when `negated`)."""
    memo: dict[tuple[int, bool], Node] = {}
    return _nnf(formula, negated, memo)


def _nnf(f: s.Formula, neg: bool, memo: dict[tuple[int, bool], Node]) -> Node:
    ident = (id(f), neg)
    cached = memo.get(ident)
    if cached is not None:
        return cached
    result = _nnf_node(f, neg, memo)
    memo[ident] = result
    return result


def _nnf_node(f: s.Formula, neg: bool, memo: dict[tuple[int, bool], Node]) -> Node:
    def rec(g: s.Formula, n: bool = neg) -> Node:
        return _nnf(g, n, memo)

    if isinstance(f, s.TrueF):
        return FALSE if neg else TRUE
    if isinstance(f, s.FalseF):
        return TRUE if neg else FALSE
    if isinstance(f, s.Atom):
        return mk_nap(f.name) if neg else mk_ap(f.name)
    if isinstance(f, s.Not):
        return rec(f.arg, not neg)
    if isinstance(f, s.Next):
        return mk_next(rec(f.arg))
    if isinstance(f, s.Eventually):
        return mk_always(rec(f.arg)) if neg else mk_eventually(rec(f.arg))
    if isinstance(f, s.Always):
        return mk_eventually(rec(f.arg)) if neg else mk_always(rec(f.arg))
    if isinstance(f, s.And):
        parts = [rec(a) for a in f.args]
        return mk_or(parts) if neg else mk_and(parts)
    if isinstance(f, s.Or):
        parts = [rec(a) for a in f.args]
        return mk_and(parts) if neg else mk_or(parts)
    if isinstance(f, s.Implies):
        if neg:
            return mk_and([rec(f.left, False), rec(f.right, True)])
        return mk_or([rec(f.left, True), rec(f.right, False)])
    if isinstance(f, (s.Equiv, s.Xor)):
        same = isinstance(f, s.Equiv) != neg
        a, na = rec(f.left, False), rec(f.left, True)
        b, nb = rec(f.right, False), rec(f.right, True)
        if same:
            return mk_or([mk_and([a, b]), mk_and([na, nb])])
        return mk_or([mk_and([a, nb]), mk_and([na, b])])
    if isinstance(f, s.Until):
        a, b = rec(f.left), rec(f.right)
        return mk_release(a, b) if neg else mk_until(a, b)
    if isinstance(f, s.Release):
        a, b = rec(f.left), rec(f.right)
        return mk_until(a, b) if neg else mk_release(a, b)
    if isinstance(f, s.WeakUntil):
        a, b = rec(f.left), rec(f.right)
        if neg:
            # !(a W b) = !b U (!a & !b)
            return mk_until(b, mk_and([a, b]))
        # a W b = b R (a | b)
        return mk_release(b, mk_or([a, b]))
    if isinstance(f, s.StrongRelease):
        a, b = rec(f.left), rec(f.right)
        if neg:
            # !(a M b) = !b R (!a | !b)
            return mk_release(b, mk_or([a, b]))
        # a M b = b U (a & b)
        return mk_until(b, mk_and([a, b]))
    raise TypeError(f"not an LTL formula: {f!r}")


def simplify(f: Node, rounds: int = 4) -> Node:
    """Implication-based simplification, bottom-up, repeated until nothing changes (at most `rounds`)."""
    for _ in range(rounds):
        memo: dict[int, Node] = {}
        g = _simplify(f, memo)
        if g is f:
            break
        f = g
    return f


def _simplify(f: Node, memo: dict[int, Node]) -> Node:
    cached = memo.get(id(f))
    if cached is not None:
        return cached
    result = f
    if f.args:
        args = [_simplify(a, memo) for a in f.args]
        result = _rebuild(f.op, args)
    memo[id(f)] = result
    return result


def _rebuild(op: str, args: list[Node]) -> Node:
    if op == AND:
        return simplify_and(args)
    if op == OR:
        return simplify_or(args)
    if op == NEXT:
        return mk_next(args[0])
    if op == EVENTUALLY:
        return mk_eventually(args[0])
    if op == ALWAYS:
        return mk_always(args[0])
    if op == UNTIL:
        a, b = args
        if implies(a, b):
            return b
        if implies(negate(b), a):
            return mk_eventually(b)
        return mk_until(a, b)
    if op == RELEASE:
        a, b = args
        if implies(b, a):
            return b
        if implies(b, negate(a)):
            return mk_always(b)
        return mk_release(a, b)
    raise ValueError(f"unknown operator {op!r}")


def _flatten(items: list[Node], op: str, unit: Node, zero: Node) -> list[Node] | None:
    """The operands of `op` over `items`, one level flattened, `unit` and repeats dropped, in first
    occurrence order; None when `zero` occurs."""
    flat: list[Node] = []
    seen: set[Node] = set()
    for a in items:
        for c in a.args if a.op == op else (a,):
            if c is zero:
                return None
            if c is unit or c in seen:
                continue
            seen.add(c)
            flat.append(c)
    return flat


def reduce_conjuncts(items: list[Node]) -> list[Node] | None:
    """Conjuncts with implied ones removed, in canonical order; None when contradictory."""
    flat = _flatten(items, AND, TRUE, FALSE)
    if flat is None:
        return None
    if len(flat) <= 1:
        return flat
    flat = _merge_conjuncts(sort_nodes(flat))
    if flat is None:
        return None
    kept: list[Node] = []
    for i, c in enumerate(flat):
        others = [d for j, d in enumerate(flat) if j != i and (j > i or d in kept)]
        if any(implies(d, c) for d in others):
            continue
        kept.append(c)
    for i, c in enumerate(kept):
        for d in kept[i + 1 :]:
            if contradicts(c, d):
                return None
    return kept


def _merge_conjuncts(items: list[Node]) -> list[Node] | None:
    """`(a U c) & (b U c) = (a & b) U c` and `(a R b) & (a R c) = a R (b & c)`."""
    untils: dict[Node, list[Node]] = {}
    releases: dict[Node, list[Node]] = {}
    rest: list[Node] = []
    for c in items:
        if c.op == UNTIL:
            untils.setdefault(c.args[1], []).append(c.args[0])
        elif c.op == RELEASE:
            releases.setdefault(c.args[0], []).append(c.args[1])
        else:
            rest.append(c)
    out = list(rest)
    for right, lefts in untils.items():
        out.append(mk_until(mk_and(lefts), right) if len(lefts) > 1 else mk_until(lefts[0], right))
    for left, rights in releases.items():
        out.append(mk_release(left, mk_and(rights)) if len(rights) > 1 else mk_release(left, rights[0]))
    if any(c is FALSE for c in out):
        return None
    flat: list[Node] = []
    for c in out:
        if c is TRUE:
            continue
        flat.extend(c.args if c.op == AND else (c,))
    return sort_nodes(set(flat))


def simplify_and(items: list[Node]) -> Node:
    kept = reduce_conjuncts(items)
    if kept is None:
        return FALSE
    return mk_and(kept)


def simplify_or(items: list[Node]) -> Node:
    flat = _flatten(items, OR, FALSE, TRUE)
    if flat is None:
        return TRUE
    if len(flat) <= 1:
        return mk_or(flat)
    flat = _merge_disjuncts(sort_nodes(flat))
    if flat is None:
        return TRUE
    kept: list[Node] = []
    for i, c in enumerate(flat):
        others = [d for j, d in enumerate(flat) if j != i and (j > i or d in kept)]
        if any(implies(c, d) for d in others):
            continue
        kept.append(c)
    for i, c in enumerate(kept):
        for d in kept[i + 1 :]:
            if implies(negate(c), d):
                return TRUE
    return mk_or(kept)


def _merge_disjuncts(items: list[Node]) -> list[Node] | None:
    """`(a U b) | (a U c) = a U (b | c)`, `Fa | Fb = F(a | b)`, `(a R c) | (b R c) = (a | b) R c`."""
    untils: dict[Node, list[Node]] = {}
    releases: dict[Node, list[Node]] = {}
    rest: list[Node] = []
    for c in items:
        if c.op == EVENTUALLY:
            untils.setdefault(TRUE, []).append(c.args[0])
        elif c.op == UNTIL:
            untils.setdefault(c.args[0], []).append(c.args[1])
        elif c.op == RELEASE:
            releases.setdefault(c.args[1], []).append(c.args[0])
        else:
            rest.append(c)
    out = list(rest)
    for left, rights in untils.items():
        out.append(mk_until(left, mk_or(rights)) if len(rights) > 1 else mk_until(left, rights[0]))
    for right, lefts in releases.items():
        out.append(mk_release(mk_or(lefts), right) if len(lefts) > 1 else mk_release(lefts[0], right))
    if any(c is TRUE for c in out):
        return None
    flat: list[Node] = []
    for c in out:
        if c is FALSE:
            continue
        flat.extend(c.args if c.op == OR else (c,))
    return sort_nodes(set(flat))
