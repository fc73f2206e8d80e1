"""Edge-guard rendering shared by the automaton output formats.

A guard is a conjunction of literals: the propositions in `pos` true, those in `neg` false; the empty
conjunction is `true`. Literals are listed in the order of the automaton's proposition tuple.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["guard_literals", "guard_text", "hoa_label"]


def guard_literals(aps: Sequence[str], pos: frozenset[str], neg: frozenset[str]) -> list[tuple[int, bool]]:
    """The guard as `(ap index, positive?)` pairs sorted by index (positive before negative)."""
    index = {name: i for i, name in enumerate(aps)}
    unknown = sorted((pos | neg) - index.keys())
    if unknown:
        raise ValueError(f"edge guard uses propositions not in the automaton's AP list: {unknown}")
    lits = [(index[a], True) for a in pos] + [(index[a], False) for a in neg]
    return sorted(lits, key=lambda lit: (lit[0], not lit[1]))


def guard_text(aps: Sequence[str], pos: frozenset[str], neg: frozenset[str]) -> str:
    """Readable guard with proposition names: `a & !b`, or `true`."""
    lits = guard_literals(aps, pos, neg)
    if not lits:
        return "true"
    return " & ".join(aps[i] if positive else f"!{aps[i]}" for i, positive in lits)


def hoa_label(aps: Sequence[str], pos: frozenset[str], neg: frozenset[str]) -> str:
    """HOA explicit label body with proposition indices: `0&!1`, or `t`."""
    lits = guard_literals(aps, pos, neg)
    if not lits:
        return "t"
    return "&".join(str(i) if positive else f"!{i}" for i, positive in lits)
