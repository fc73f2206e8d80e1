"""Product of an agent's transition system with a Büchi automaton (paper section III-A).

The transition system T_i has the points of interest plus the agent's start position c_{i,0};
every point can move to every point (self-loops too) and a move costs the Euclidean distance
[m]. A product move (p, q) -> (p', q') exists for a Büchi edge e = q -> q' when the agent can take
e at p': it provides exactly the positive literals `e.pos` there, so `e.pos` must be a subset of
the services available at p' and must not meet `e.neg` (the provided letter has to satisfy the
guard). Providing more than `e.pos` never helps: any letter satisfying the guard can be replaced by
`e.pos` itself, which satisfies it too, at the same cost. The start provides no letter: the first
visit reads the automaton's first letter.

The available moves from (p, q) depend on q only, never on p, and the cost on the two points only.
So the product is stored implicitly, grouped by automaton edge pair and acceptance mark
(`MoveGroup`: all target points of one (q, q', acc) class); searches relax a whole group with one
vector operation. For one (q, q', p') only the edges with a maximal acceptance set are kept: an
edge with fewer marks to the same target is dominated (same cost, same successor, a subset of
the progress towards acceptance).

Only the reachable part is used: automaton states are explored from the initial state through
usable moves (a move is usable when at least one point offers its letter).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .automaton import Buchi, Edge
from .scc import acceptance_mask

__all__ = ["MoveGroup", "Product", "build_product"]


@dataclass(frozen=True, eq=False)
class MoveGroup:
    """Moves q -> q' with acceptance mask `acc`, one per target point in `targets`.

    `letters[j]` is the set of services provided at point `targets[j]` (an edge's `pos`).
    """

    src: int
    dst: int
    acc: int  # bit i set: the move takes an edge of acceptance set i
    targets: np.ndarray  # point indices, int, sorted
    letters: tuple[frozenset[str], ...]


@dataclass(frozen=True, eq=False)
class Product:
    """The implicit product T_i ⊗ A (moves grouped; reachable automaton states only)."""

    names: tuple[str, ...]  # point names, index = point id
    positions: np.ndarray  # (P, 3) [m]
    start: np.ndarray  # (3,) [m]
    dist: np.ndarray  # (P, P) Euclidean distances between points [m]
    dist_start: np.ndarray  # (P,) distances from the start [m]
    num_states: int
    initial: int
    num_acc: int
    groups_from: tuple[tuple[MoveGroup, ...], ...]  # per automaton state, usable groups
    reachable: frozenset[int]  # automaton states reachable through usable moves
    unusable_letters: tuple[frozenset[str], ...]  # consistent guards no single point offers
    point_labels: tuple[frozenset[str], ...]  # services available at each point
    edges_into: tuple[tuple[tuple[Edge, np.ndarray], ...], ...]  # per state: (edge, points)

    def supporters(self, letter: frozenset[str]) -> np.ndarray:
        """Indices of the points offering every service of `letter`."""
        return np.array([k for k, lab in enumerate(self.point_labels) if letter <= lab], dtype=np.int64)

    @property
    def full_mask(self) -> int:
        return (1 << self.num_acc) - 1


def _distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    diff = a[:, None, :] - b[None, :, :]
    out: np.ndarray = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))  # [m]
    return out


def build_product(
    automaton: Buchi,
    points: Mapping[str, tuple[float, float, float]],
    labels: Mapping[str, frozenset[str]],
    start: tuple[float, float, float],
) -> Product:
    """Group the automaton's edges into product moves over `points` (see the module docstring)."""
    names = tuple(points)
    positions = np.array([tuple(map(float, points[n])) for n in names], dtype=float).reshape(-1, 3)
    start_arr = np.asarray(tuple(map(float, start)), dtype=float)
    point_labels = [frozenset(labels.get(n, frozenset())) for n in names]
    dist = _distances(positions, positions)
    dist_start = _distances(start_arr[None, :], positions)[0] if names else np.zeros(0)

    supporters: dict[frozenset[str], np.ndarray] = {}
    edges_into: list[list[tuple[Edge, np.ndarray]]] = [[] for _ in range(automaton.num_states)]
    unusable: set[frozenset[str]] = set()
    # (src, dst, point) -> {acc mask: letter}; dominated masks removed below.
    by_target: dict[tuple[int, int], dict[int, dict[int, frozenset[str]]]] = {}
    for edge in automaton.edges:
        pos = frozenset(edge.pos)
        if pos & frozenset(edge.neg):
            continue  # the provided letter `pos` would violate the edge's own guard
        if pos not in supporters:
            supporters[pos] = np.array(
                [k for k, lab in enumerate(point_labels) if pos <= lab], dtype=np.int64
            )
        where = supporters[pos]
        if where.size == 0:
            unusable.add(pos)
            continue
        edges_into[edge.dst].append((edge, where))
        mask = acceptance_mask(edge.acc)
        per_point = by_target.setdefault((edge.src, edge.dst), {})
        for k in where.tolist():
            options = per_point.setdefault(k, {})
            if mask not in options or len(pos) < len(options[mask]):
                options[mask] = pos

    grouped: dict[tuple[int, int, int], list[tuple[int, frozenset[str]]]] = {}
    for (src, dst), per_point in by_target.items():
        for k, options in per_point.items():
            masks = list(options)
            for mask in masks:
                if any(other != mask and (other & mask) == mask for other in masks):
                    continue  # a superset mark is available at the same point: dominated
                grouped.setdefault((src, dst, mask), []).append((k, options[mask]))

    groups_from: list[list[MoveGroup]] = [[] for _ in range(automaton.num_states)]
    for (src, dst, mask), items in sorted(grouped.items()):
        items.sort()
        groups_from[src].append(
            MoveGroup(
                src=src,
                dst=dst,
                acc=mask,
                targets=np.array([k for k, _ in items], dtype=np.int64),
                letters=tuple(letter for _, letter in items),
            )
        )

    reachable = {automaton.initial}
    stack = [automaton.initial]
    while stack:
        q = stack.pop()
        for g in groups_from[q]:
            if g.dst not in reachable:
                reachable.add(g.dst)
                stack.append(g.dst)

    return Product(
        names=names,
        positions=positions,
        start=start_arr,
        dist=dist,
        dist_start=dist_start,
        num_states=automaton.num_states,
        initial=automaton.initial,
        num_acc=automaton.num_acc,
        groups_from=tuple(tuple(gs) for gs in groups_from),
        reachable=frozenset(reachable),
        unusable_letters=tuple(sorted(unusable, key=lambda s: (len(s), sorted(s)))),
        point_labels=tuple(point_labels),
        edges_into=tuple(tuple(es) for es in edges_into),
    )
