"""Graph algorithms of the LTL library: strongly connected components (iterative Tarjan) and
generalized-Büchi SCC acceptance, the one implementation the automaton, its reductions and the
planner use."""

from __future__ import annotations

from collections.abc import Iterable, Sequence


def tarjan_scc(num_nodes: int, succ: Sequence[Sequence[int]], roots: Iterable[int]) -> list[int]:
    """SCC index of every node reachable from `roots` (-1 for unreachable nodes).

    SCCs are numbered in the order Tarjan completes them (a reverse topological order: an SCC's
    successors get smaller numbers).
    """
    index = [-1] * num_nodes
    low = [0] * num_nodes
    comp = [-1] * num_nodes
    on_stack = [False] * num_nodes
    stack: list[int] = []
    counter = 0
    ncomp = 0
    for root in roots:
        if index[root] != -1:
            continue
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack[root] = True
        work = [(root, 0)]
        while work:
            v, i = work[-1]
            children = succ[v]
            if i < len(children):
                work[-1] = (v, i + 1)
                w = children[i]
                if index[w] == -1:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack[w] = True
                    work.append((w, 0))
                elif on_stack[w] and index[w] < low[v]:
                    low[v] = index[w]
                continue
            work.pop()
            if work:
                u = work[-1][0]
                if low[v] < low[u]:
                    low[u] = low[v]
            if low[v] == index[v]:
                while True:
                    w = stack.pop()
                    on_stack[w] = False
                    comp[w] = ncomp
                    if w == v:
                        break
                ncomp += 1
    return comp


def acceptance_mask(acc: Iterable[int]) -> int:
    """The acceptance sets `acc` as a bit mask (bit i set: set i)."""
    mask = 0
    for i in acc:
        mask |= 1 << int(i)
    return mask


def accepting_mask_components(
    num_nodes: int,
    arcs: Sequence[tuple[int, int, int]],
    num_acc: int,
    roots: Iterable[int],
) -> tuple[list[int], set[int]]:
    """(SCC index per node, the SCCs that hold a cycle visiting every acceptance set 0..num_acc-1).

    `arcs` are (src, dst, mask) with the arc's acceptance sets as a bit mask (`acceptance_mask`);
    successors are visited in the order of `arcs`. An SCC is accepting when it has an internal arc
    and the union of its internal arcs' masks holds every set (with `num_acc == 0`, any internal
    arc will do).
    """
    succ: list[list[int]] = [[] for _ in range(num_nodes)]
    for src, dst, _ in arcs:
        succ[src].append(dst)
    comp = tarjan_scc(num_nodes, succ, roots)
    marks: dict[int, int] = {}
    for src, dst, mask in arcs:
        c = comp[src]
        if c != -1 and c == comp[dst]:
            marks[c] = marks.get(c, 0) | mask
    full = (1 << num_acc) - 1
    return comp, {c for c, m in marks.items() if m & full == full}


def accepting_components(
    num_nodes: int,
    arcs: Sequence[tuple[int, int, frozenset[int]]],
    num_acc: int,
    roots: Iterable[int],
) -> tuple[list[int], set[int]]:
    """`accepting_mask_components` with each arc's acceptance sets given as a set of indices."""
    return accepting_mask_components(
        num_nodes, [(src, dst, acceptance_mask(acc)) for src, dst, acc in arcs], num_acc, roots
    )
