"""Language-preserving reductions of a transition-based generalized Büchi graph.

- `prune_useless`: keep the states reachable from the initial state that can reach an accepting SCC.
- `normalize_acceptance`: marks on edges that lie on no accepting cycle (between SCCs, or inside a
  non-accepting SCC) are cleared; acceptance sets that every accepting-SCC edge carries, or that are
  implied by another set (every edge of set k, on accepting SCCs, is also in set j → drop j), go.
- `bisimulation_quotient`: merge states with the same outgoing (guard, acceptance, class of target)
  structure (coarsest forward bisimulation by partition refinement).
- `merge_edges`: `c & p` and `c & !p` to the same target with the same marks become `c`; an edge is
  dropped when a weaker-guarded edge to the same target carries at least its marks.
- `simulation.simulation_reduce`: direct-simulation edge pruning and quotient.
- `renumber_bfs`: states numbered in breadth-first order from the initial state.
"""

from __future__ import annotations

from .graph import Graph, RawEdge
from .scc import accepting_components
from .simulation import simulation_reduce

_PAIRWISE_LIMIT = 300

Cube = tuple[frozenset[str], frozenset[str]]
# (pos, neg, acc) of an edge: its guard and its acceptance marks.
_Label = tuple[frozenset[str], frozenset[str], frozenset[int]]
# Sort key of a label: literal count, then the sorted positive, negative and mark lists.
_LabelKey = tuple[int, tuple[str, ...], tuple[str, ...], tuple[int, ...]]


def _components(g: Graph) -> tuple[list[int], set[int]]:
    return accepting_components(g.num_states, [(e[0], e[1], e[4]) for e in g.edges], g.num_acc, [g.initial])


def prune_useless(g: Graph) -> Graph | None:
    """Restrict to useful states (reachable, and reaching an accepting cycle); None if empty."""
    comp, accepting = _components(g)
    pred: list[list[int]] = [[] for _ in range(g.num_states)]
    for src, dst, *_ in g.edges:
        if comp[src] != -1:
            pred[dst].append(src)
    useful = [comp[s] in accepting for s in range(g.num_states)]
    stack = [s for s in range(g.num_states) if useful[s]]
    while stack:
        s = stack.pop()
        for p in pred[s]:
            if not useful[p]:
                useful[p] = True
                stack.append(p)
    if not useful[g.initial]:
        return None
    new_index = [-1] * g.num_states
    count = 0
    for s in range(g.num_states):
        if useful[s]:
            new_index[s] = count
            count += 1
    edges = [
        (new_index[e[0]], new_index[e[1]], e[2], e[3], e[4]) for e in g.edges if useful[e[0]] and useful[e[1]]
    ]
    return Graph(count, new_index[g.initial], edges, g.num_acc)


def normalize_acceptance(g: Graph) -> Graph:
    """Clear marks that lie on no accepting cycle, then remove redundant acceptance sets.

    Marks matter only on edges inside accepting SCCs (edges between SCCs or inside a rejecting SCC
    lie on no accepting cycle; with at least one set left, unmarked rejecting SCCs stay rejecting).
    A set j is dropped when every accepting-SCC edge carries it, or when every edge carrying another
    set k also carries j (visiting k infinitely often visits j). Sets are renumbered densely.
    """
    comp, accepting = _components(g)
    inside = [comp[e[0]] == comp[e[1]] and comp[e[0]] in accepting for e in g.edges]
    rejecting_cycle = any(
        comp[e[0]] == comp[e[1]] and comp[e[0]] != -1 and comp[e[0]] not in accepting for e in g.edges
    )
    masks = [0] * g.num_acc
    bit = 1
    for e, keep in zip(g.edges, inside):
        if keep:
            for j in e[4]:
                masks[j] |= bit
            bit <<= 1
    all_edges = bit - 1
    alive = list(range(g.num_acc))
    changed = True
    while changed:
        changed = False
        for j in list(alive):
            others = [k for k in alive if k != j]
            full = masks[j] == all_edges and (others or not rejecting_cycle)
            implied = any(masks[j] | masks[k] == masks[j] for k in others)
            if full or implied:
                alive.remove(j)
                changed = True
                break
    renumber = {j: n for n, j in enumerate(alive)}
    identity = len(alive) == g.num_acc
    empty: frozenset[int] = frozenset()
    edges = []
    for e, keep in zip(g.edges, inside):
        if not keep:
            acc = empty
        elif identity:
            acc = e[4]
        else:
            acc = frozenset(renumber[j] for j in e[4] if j in renumber)
        edges.append((e[0], e[1], e[2], e[3], acc))
    return Graph(g.num_states, g.initial, edges, len(alive))


def bisimulation_quotient(g: Graph) -> Graph:
    """Merge bisimilar states (same guards, marks and target classes), coarsest partition."""
    out: list[list[RawEdge]] = [[] for _ in range(g.num_states)]
    for e in g.edges:
        out[e[0]].append(e)
    cls = [0] * g.num_states
    count = 1
    while True:
        ids: dict[tuple[int, frozenset[tuple[frozenset[str], frozenset[str], frozenset[int], int]]], int] = {}
        new_cls: list[int] = []
        for s in range(g.num_states):
            sig = (cls[s], frozenset((e[2], e[3], e[4], cls[e[1]]) for e in out[s]))
            new_cls.append(ids.setdefault(sig, len(ids)))
        cls = new_cls
        if len(ids) == count:
            break
        count = len(ids)
    if count == g.num_states:
        return g
    seen: set[RawEdge] = set()
    edges: list[RawEdge] = []
    done = [False] * count
    for s in range(g.num_states):
        c = cls[s]
        if done[c]:
            continue
        done[c] = True
        for e in out[s]:
            item = (c, cls[e[1]], e[2], e[3], e[4])
            if item not in seen:
                seen.add(item)
                edges.append(item)
    return Graph(count, cls[g.initial], edges, g.num_acc)


def merge_edges(g: Graph) -> Graph:
    """Merge complementary guards and drop subsumed edges, per (source, target)."""
    groups: dict[tuple[int, int], dict[frozenset[int], list[Cube]]] = {}
    for src, dst, pos, neg, acc in g.edges:
        groups.setdefault((src, dst), {}).setdefault(acc, []).append((pos, neg))
    edges: list[RawEdge] = []
    for (src, dst), by_acc in groups.items():
        merged: list[tuple[frozenset[str], frozenset[str], frozenset[int]]] = []
        for acc, cubes in by_acc.items():
            if len(cubes) > 1:
                cubes = _merge_cubes(list(dict.fromkeys(cubes)))
            merged.extend((pos, neg, acc) for pos, neg in cubes)
        if len(merged) > 1:
            merged = _drop_subsumed(merged)
        edges.extend((src, dst, pos, neg, acc) for pos, neg, acc in merged)
    return Graph(g.num_states, g.initial, edges, g.num_acc)


def _merge_cubes(cubes: list[Cube]) -> list[Cube]:
    """Combine `c & p` with `c & !p` into `c` until no pair combines (first pair in list order)."""
    current = cubes
    while len(current) > 1:
        partner: dict[tuple[frozenset[str], frozenset[str], str], Cube] = {}
        for pos, neg in current:
            for v in pos:
                partner[(pos - {v}, neg, v)] = (pos, neg)
        found: tuple[Cube, Cube, Cube] | None = None
        for pos, neg in current:
            for v in sorted(neg):
                other = partner.get((pos, neg - {v}, v))
                if other is not None:
                    found = ((pos, neg), other, (pos, neg - {v}))
                    break
            if found:
                break
        if found is None:
            break
        a, b, c = found
        current = [x for x in current if x != a and x != b]
        if c not in current:
            current.append(c)
    return current


def _drop_subsumed(items: list[_Label]) -> list[_Label]:
    """Drop (pos, neg, acc) when another item has a weaker guard and at least the same marks."""
    if len(items) > _PAIRWISE_LIMIT:
        return items
    items = sorted(dict.fromkeys(items), key=lambda x: (len(x[0]) + len(x[1]), -len(x[2])))
    kept: list[_Label] = []
    for pos, neg, acc in items:
        if any(kp <= pos and kn <= neg and ka >= acc for kp, kn, ka in kept):
            continue
        kept.append((pos, neg, acc))
    return kept


def renumber_bfs(g: Graph) -> Graph:
    """States renumbered breadth-first from the initial state (0); edges sorted canonically."""
    keys: dict[_Label, _LabelKey] = {}
    out: list[list[tuple[_LabelKey, RawEdge]]] = [[] for _ in range(g.num_states)]
    for e in g.edges:
        label = (e[2], e[3], e[4])
        key = keys.get(label)
        if key is None:
            key = keys[label] = _guard_key(e)
        out[e[0]].append((key, e))
    order = [g.initial]
    new_index = {g.initial: 0}
    i = 0
    while i < len(order):
        s = order[i]
        out[s].sort(key=lambda ke: (ke[0], ke[1][1]))
        for _, e in out[s]:
            if e[1] not in new_index:
                new_index[e[1]] = len(order)
                order.append(e[1])
        i += 1
    edges: list[RawEdge] = []
    for s in order:
        items = sorted(out[s], key=lambda ke: (new_index[ke[1][1]], ke[0]))
        src = new_index[s]
        edges.extend((src, new_index[e[1]], e[2], e[3], e[4]) for _, e in items)
    return Graph(len(order), 0, edges, g.num_acc)


def _guard_key(e: RawEdge) -> _LabelKey:
    return (len(e[2]) + len(e[3]), tuple(sorted(e[2])), tuple(sorted(e[3])), tuple(sorted(e[4])))


def reduce(g: Graph) -> Graph | None:
    """All reductions, repeated while they shrink the graph; None when the language is empty.

    Every step only merges or removes states and edges, so an unchanged size means a fixpoint.
    """
    current = prune_useless(g)
    if current is None:
        return None
    while True:
        current = normalize_acceptance(current)
        before = (current.num_states, len(current.edges))
        current = merge_edges(bisimulation_quotient(current))
        reduced = simulation_reduce(current)
        if reduced is not current:
            current = prune_useless(reduced)
            if current is None:
                return None
        if (current.num_states, len(current.edges)) == before:
            break
    return renumber_bfs(current)
