"""Direct-simulation reductions of a transition-based generalized Büchi graph.

State t *directly simulates* s (s ≼ t) when every edge s --g, A--> s' is matched by an edge
t --h, B--> t' with g ⇒ h (as cubes: h's literals are a subset of g's), A ⊆ B and s' ≼ t'.
Matching cube by cube under-approximates letter-by-letter matching, so the greatest such relation
is a (transitive, reflexive) direct simulation. Two reductions that preserve the language:

- *little brothers*: an edge s --g1, A1--> d1 is dropped when another edge of s strictly dominates
  it (g1 ⇒ g2, A1 ⊆ A2, d1 ≼ d2, and not the converse); the simulation stays valid because every
  dropped edge is dominated by a kept one;
- *quotient* by simulation equivalence (s ≼ t and t ≼ s): each class keeps the union of its
  members' edges.
"""

from __future__ import annotations

from .graph import Graph, RawEdge

EDGE_LIMIT = 600


def direct_simulation(g: Graph) -> list[list[bool]]:
    """sim[s][t] is True when t directly simulates s (greatest fixpoint, cube-wise matching).

    Worklist refinement: when a pair (s', t') is refuted, only the pairs (s, t) with an edge
    s → s' and an edge t → t' need to be checked again.
    """
    n = g.num_states
    out: list[list[RawEdge]] = [[] for _ in range(n)]
    pred: list[set[int]] = [set() for _ in range(n)]
    for e in g.edges:
        out[e[0]].append(e)
        pred[e[1]].add(e[0])
    sim = [[True] * n for _ in range(n)]
    coded = _coded_edges(out)
    # candidates[(s, t)][i]: targets of t's edges that locally match s's i-th edge
    candidates: dict[tuple[int, int], list[list[int]]] = {}
    refuted: list[tuple[int, int]] = []
    for s in range(n):
        mine = coded[s]
        for t in range(n):
            if s == t:
                continue
            theirs = coded[t]
            per_edge = [
                [d2 for l2, m2, d2 in theirs if not (l2 & ~l1) and not (m1 & ~m2)] for l1, m1, _ in mine
            ]
            candidates[(s, t)] = per_edge
            if any(not c for c in per_edge):
                sim[s][t] = False
                refuted.append((s, t))
    pending = set(candidates)
    while pending:
        for s, t in sorted(pending):
            if sim[s][t] and not _matched(sim, out[s], candidates[(s, t)]):
                sim[s][t] = False
                refuted.append((s, t))
        pending = set()
        for a, b in refuted:
            for s in pred[a]:
                for t in pred[b]:
                    if s != t and sim[s][t]:
                        pending.add((s, t))
        refuted = []
    return sim


def _coded_edges(out: list[list[RawEdge]]) -> list[list[tuple[int, int, int]]]:
    """Each edge as (guard literal bits, mark bits, target): f matches e locally iff f's literals
    are a subset of e's and e's marks a subset of f's."""
    bit: dict[tuple[bool, str], int] = {}
    coded: list[list[tuple[int, int, int]]] = []
    for edges in out:
        row = []
        for _, dst, pos, neg, acc in edges:
            lits = 0
            for v in sorted(pos):
                lits |= 1 << bit.setdefault((True, v), len(bit))
            for v in sorted(neg):
                lits |= 1 << bit.setdefault((False, v), len(bit))
            marks = 0
            for j in acc:
                marks |= 1 << j
            row.append((lits, marks, dst))
        coded.append(row)
    return coded


def _matched(sim: list[list[bool]], edges: list[RawEdge], per_edge: list[list[int]]) -> bool:
    for e, targets in zip(edges, per_edge):
        row = sim[e[1]]
        if not any(row[d] for d in targets):
            return False
    return True


def simulation_reduce(g: Graph) -> Graph:
    """Drop strictly dominated edges, then merge simulation-equivalent states (see module doc).
    Graphs with more than `EDGE_LIMIT` edges are returned unchanged (quadratic cost)."""
    if len(g.edges) > EDGE_LIMIT or g.num_states < 1:
        return g
    sim = direct_simulation(g)
    out: list[list[RawEdge]] = [[] for _ in range(g.num_states)]
    for e in g.edges:
        out[e[0]].append(e)
    coded = _coded_edges(out)

    def dominated(x: tuple[int, int, int], y: tuple[int, int, int]) -> bool:
        return not (y[0] & ~x[0]) and not (x[1] & ~y[1]) and sim[x[2]][y[2]]

    kept: list[RawEdge] = []
    for s in range(g.num_states):
        row = coded[s]
        for i, x in enumerate(row):
            if not any(j != i and dominated(x, y) and not dominated(y, x) for j, y in enumerate(row)):
                kept.append(out[s][i])
    cls = [-1] * g.num_states
    count = 0
    for s in range(g.num_states):
        if cls[s] != -1:
            continue
        cls[s] = count
        for t in range(s + 1, g.num_states):
            if cls[t] == -1 and sim[s][t] and sim[t][s]:
                cls[t] = count
        count += 1
    edges = list(dict.fromkeys((cls[e[0]], cls[e[1]], e[2], e[3], e[4]) for e in kept))
    return Graph(count, cls[g.initial], edges, g.num_acc)
