"""Strongly connected components (iterative Tarjan) and generalized-Büchi SCC acceptance."""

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


def accepting_components(
    num_nodes: int,
    arcs: Sequence[tuple[int, int, frozenset[int]]],
    num_acc: int,
    roots: Iterable[int],
) -> tuple[list[int], set[int]]:
    """(SCC index per node, the SCCs that hold a cycle visiting every acceptance set 0..num_acc-1).

    `arcs` are (src, dst, marks). An SCC is accepting when it has an internal arc and the union of
    its internal arcs' marks is every set (with `num_acc == 0`, any internal arc will do).
    """
    succ: list[list[int]] = [[] for _ in range(num_nodes)]
    for src, dst, _ in arcs:
        succ[src].append(dst)
    comp = tarjan_scc(num_nodes, succ, roots)
    marks: dict[int, set[int]] = {}
    for src, dst, acc in arcs:
        c = comp[src]
        if c != -1 and c == comp[dst]:
            marks.setdefault(c, set()).update(acc)
    accepting = {c for c, m in marks.items() if len(m) >= num_acc and all(j in m for j in range(num_acc))}
    return comp, accepting
