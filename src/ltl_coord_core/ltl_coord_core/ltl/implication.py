"""Syntactic implication between NNF formulas (Somenzi–Bloem, CAV'00, extended as in Spot).

`implies(f, g)` returning True means f → g is valid; False means "not proved" (incomplete, sound).
"""

from __future__ import annotations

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
    negate,
)

_MEMO: dict[tuple[int, int], bool] = {}


def implies(f: Node, g: Node) -> bool:
    """Sound, incomplete check that f implies g."""
    if f is g or f is FALSE or g is TRUE:
        return True
    if f is TRUE or g is FALSE:
        return False
    ident = (id(f), id(g))
    cached = _MEMO.get(ident)
    if cached is None:
        cached = _implies(f, g)
        _MEMO[ident] = cached
    return cached


def contradicts(f: Node, g: Node) -> bool:
    """Sound check that f & g is unsatisfiable."""
    return implies(f, negate(g))


def _implies(f: Node, g: Node) -> bool:
    gop = g.op
    fop = f.op
    if gop == AND:
        return all(implies(f, gi) for gi in g.args)
    if fop == OR:
        return all(implies(fi, g) for fi in f.args)
    if gop == OR and any(implies(f, gi) for gi in g.args):
        return True
    if fop == AND and any(implies(fi, g) for fi in f.args):
        return True
    if _implies_right(f, g):
        return True
    return _implies_left(f, g)


def _implies_right(f: Node, g: Node) -> bool:
    """Rules decomposing the right-hand side g."""
    gop = g.op
    fop = f.op
    if gop == EVENTUALLY:
        g1 = g.args[0]
        if implies(f, g1):
            return True
        if fop == EVENTUALLY and implies(f.args[0], g1):
            return True
        if fop == UNTIL and implies(f.args[1], g1):
            return True
        if fop == NEXT and implies(f.args[0], g):
            return True
        return False
    if gop == UNTIL:
        g1, g2 = g.args
        if implies(f, g2):
            return True
        if fop == UNTIL and implies(f.args[0], g1) and implies(f.args[1], g2):
            return True
        return False
    if gop == ALWAYS:
        g1 = g.args[0]
        if fop == ALWAYS and implies(f.args[0], g1):
            return True
        if f.universal and implies(f, g1):
            return True
        return False
    if gop == RELEASE:
        g1, g2 = g.args
        if implies(f, g1) and implies(f, g2):
            return True
        if fop == RELEASE and implies(f.args[0], g1) and implies(f.args[1], g2):
            return True
        if fop == ALWAYS and implies(f.args[0], g2):
            return True
        if f.universal and implies(f, g2):
            return True
        return False
    if gop == NEXT:
        g1 = g.args[0]
        if fop == NEXT and implies(f.args[0], g1):
            return True
        if f.universal and implies(f, g1):
            return True
        return False
    return False


def _implies_left(f: Node, g: Node) -> bool:
    """Rules decomposing the left-hand side f."""
    fop = f.op
    if fop == ALWAYS:
        return implies(f.args[0], g)
    if fop == RELEASE:
        return implies(f.args[1], g)
    if fop == UNTIL:
        return implies(f.args[0], g) and implies(f.args[1], g)
    if fop in (EVENTUALLY, NEXT):
        return g.eventual and implies(f.args[0], g)
    return False
