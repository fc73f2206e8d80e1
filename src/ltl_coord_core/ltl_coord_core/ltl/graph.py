"""The mutable working form of a TGBA between the tableau and the final `automaton.Buchi`."""

from __future__ import annotations

from dataclasses import dataclass

RawEdge = tuple[int, int, frozenset[str], frozenset[str], frozenset[int]]
"""(src, dst, positive literals, negative literals, acceptance marks)."""


@dataclass
class Graph:
    num_states: int
    initial: int
    edges: list[RawEdge]
    num_acc: int
