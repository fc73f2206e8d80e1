"""Transition-based generalized Büchi automata (TGBA) and their basic algorithms.

A letter L (the set of true APs) satisfies an edge guard iff `pos <= L and not (neg & L)`. A run is
accepting iff it takes edges of every acceptance set `0..num_acc-1` infinitely often (with
`num_acc == 0` every infinite run accepts).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from .scc import accepting_components


@dataclass(frozen=True)
class Edge:
    src: int
    dst: int
    pos: frozenset[str]
    neg: frozenset[str]
    acc: frozenset[int]

    def enabled(self, letter: frozenset[str]) -> bool:
        """True when `letter` (the set of true APs) satisfies the guard."""
        return self.pos <= letter and not (self.neg & letter)


@dataclass(frozen=True)
class Buchi:
    aps: tuple[str, ...]
    num_states: int
    initial: int
    edges: tuple[Edge, ...]
    num_acc: int
    _out: tuple[tuple[Edge, ...], ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.num_states < 1:
            raise ValueError(f"a Büchi automaton needs at least one state, got {self.num_states}")
        if not 0 <= self.initial < self.num_states:
            raise ValueError(f"initial state {self.initial} out of range 0..{self.num_states - 1}")
        if self.num_acc < 0:
            raise ValueError(f"negative number of acceptance sets: {self.num_acc}")
        known = frozenset(self.aps)
        sets = frozenset(range(self.num_acc))
        n = self.num_states
        out: list[list[Edge]] = [[] for _ in range(n)]
        for e in self.edges:
            if not (0 <= e.src < n and 0 <= e.dst < n):
                raise ValueError(f"edge {e} leaves the states 0..{n - 1}")
            if not e.pos.isdisjoint(e.neg):
                raise ValueError(f"edge {e} has a contradictory guard")
            if not (e.pos <= known and e.neg <= known):
                raise ValueError(f"edge {e} uses propositions outside {self.aps}")
            if not e.acc <= sets:
                raise ValueError(f"edge {e} names an acceptance set outside 0..{self.num_acc - 1}")
            out[e.src].append(e)
        object.__setattr__(self, "_out", tuple(tuple(es) for es in out))

    def out(self, state: int) -> tuple[Edge, ...]:
        """The edges leaving `state`."""
        return self._out[state]


def accepts(buchi: Buchi, prefix: Sequence[frozenset[str]], loop: Sequence[frozenset[str]]) -> bool:
    """Does the automaton accept the ultimately periodic word prefix · loop^ω?

    Product of the automaton with the lasso positions 0..len(prefix)+len(loop)-1 (the last position
    wraps to len(prefix)); the word is accepted iff a reachable product SCC contains a cycle taking
    every acceptance set (such a cycle necessarily lies in the loop part).
    """
    if not loop:
        raise ValueError("the loop of a lasso word must not be empty")
    letters = [frozenset(a) for a in prefix] + [frozenset(a) for a in loop]
    npos = len(letters)
    start = len(prefix)
    index: dict[tuple[int, int], int] = {(buchi.initial, 0): 0}
    nodes = [(buchi.initial, 0)]
    arcs: list[tuple[int, int, frozenset[int]]] = []
    i = 0
    while i < len(nodes):
        q, k = nodes[i]
        nk = k + 1 if k + 1 < npos else start
        letter = letters[k]
        for e in buchi.out(q):
            if e.enabled(letter):
                target = (e.dst, nk)
                j = index.get(target)
                if j is None:
                    j = len(nodes)
                    index[target] = j
                    nodes.append(target)
                arcs.append((i, j, e.acc))
        i += 1
    _, accepting = accepting_components(len(nodes), arcs, buchi.num_acc, [0])
    return bool(accepting)


def is_empty(buchi: Buchi) -> bool:
    """True when the automaton accepts no word (no reachable SCC with an accepting cycle).

    Guards are cubes, so an edge is satisfiable by some letter iff pos and neg are disjoint, which
    `Buchi` enforces; the emptiness check is therefore a purely graph-theoretic one.
    """
    arcs = [(e.src, e.dst, e.acc) for e in buchi.edges]
    _, accepting = accepting_components(buchi.num_states, arcs, buchi.num_acc, [buchi.initial])
    return not accepting


def intersect(a: Buchi, b: Buchi) -> Buchi:
    """Synchronous product: accepts exactly the words both accept.

    Acceptance sets of `b` are shifted by `a.num_acc`; only reachable pairs are built.
    """
    index: dict[tuple[int, int], int] = {(a.initial, b.initial): 0}
    pairs = [(a.initial, b.initial)]
    edges: list[Edge] = []
    i = 0
    while i < len(pairs):
        qa, qb = pairs[i]
        for ea in a.out(qa):
            for eb in b.out(qb):
                pos = ea.pos | eb.pos
                neg = ea.neg | eb.neg
                if pos & neg:
                    continue
                target = (ea.dst, eb.dst)
                j = index.get(target)
                if j is None:
                    j = len(pairs)
                    index[target] = j
                    pairs.append(target)
                acc = ea.acc | frozenset(x + a.num_acc for x in eb.acc)
                edges.append(Edge(i, j, pos, neg, acc))
        i += 1
    aps = tuple(sorted(set(a.aps) | set(b.aps)))
    return Buchi(aps, len(pairs), 0, tuple(edges), a.num_acc + b.num_acc)


def accepting_lasso(buchi: Buchi) -> tuple[list[frozenset[str]], list[frozenset[str]]] | None:
    """A word (prefix, loop) the automaton accepts, or None when its language is empty.

    Each edge contributes its smallest satisfying letter (its positive literals). The loop starts in
    a reachable accepting SCC and visits an edge of every acceptance set before closing.
    """
    arcs = [(e.src, e.dst, e.acc) for e in buchi.edges]
    comp, accepting = accepting_components(buchi.num_states, arcs, buchi.num_acc, [buchi.initial])
    if not accepting:
        return None
    target = min(accepting)
    inside = [e for e in buchi.edges if comp[e.src] == target and comp[e.dst] == target]
    anchor = inside[0].src
    prefix = _path(buchi.edges, buchi.initial, {anchor})
    loop: list[Edge] = []
    here = anchor
    for j in range(buchi.num_acc):
        if any(j in e.acc for e in loop):
            continue
        marked = next(e for e in inside if j in e.acc)
        loop += _path(inside, here, {marked.src})
        loop.append(marked)
        here = marked.dst
    if not loop:
        first = next(e for e in inside if e.src == anchor)
        loop.append(first)
        here = first.dst
    loop += _path(inside, here, {anchor})
    return [e.pos for e in prefix], [e.pos for e in loop]


def _path(edges: Sequence[Edge], start: int, goals: set[int]) -> list[Edge]:
    """Shortest edge path from `start` to a state of `goals` (BFS; empty when start is a goal)."""
    if start in goals:
        return []
    out: dict[int, list[Edge]] = {}
    for e in edges:
        out.setdefault(e.src, []).append(e)
    parent: dict[int, Edge] = {}
    seen = {start}
    frontier = [start]
    while frontier:
        nxt: list[int] = []
        for q in frontier:
            for e in out.get(q, ()):
                if e.dst in seen:
                    continue
                seen.add(e.dst)
                parent[e.dst] = e
                if e.dst in goals:
                    path = [e]
                    while path[-1].src != start:
                        path.append(parent[path[-1].src])
                    return path[::-1]
                nxt.append(e.dst)
        frontier = nxt
    raise ValueError(f"no path from {start} to {sorted(goals)}")
