"""Cheapest prefix-suffix plan of one agent (paper section III-A).

A plan is a lasso of visits (point, provided services): the prefix once, then the suffix forever.
Its word (one letter per visit, the start provides none) must be accepted by the task's Büchi
automaton. We minimise  J = prefix_cost + beta * suffix_cost,  where prefix_cost is the travel
[m] from the start through the prefix to the first suffix step, and suffix_cost one full loop [m]
from the first suffix step back to it.

Algorithm (product moves and their grouping: `product.py`)
---------------------------------------------------------
Product nodes are (point, automaton state); a visit is a move into a node. Let the first suffix
step enter node s = (a, qa). The lasso is then: a prefix path from the start ending with a move
into s, and a closed walk from s back to s (>= 1 move) whose moves cover every acceptance set.
The step (a, sigma) is visited by both moves into s, so its letter sigma must satisfy both guards;
the agent provides sigma = pos(e) ∪ pos(e') of the prefix's last edge e and the loop's last edge
e' (their positive literals, exactly one edge's when they agree), allowed iff it meets neither
edge's negative literals. Hence
    J = min over anchors (a, qa) and compatible entry edges (e, e') of
        d(a, qa, e) + beta * c(a, qa, e'),
with d the cheapest prefix ending with edge e into (a, qa) and c the cheapest accepting closed
walk from (a, qa) ending with edge e' back into it. Both terms are computed exactly:

1. Prefix: one label-correcting shortest-path search from the start over the reachable product
   (a vector of labels per automaton state, relaxed group by group), then d for every anchor and
   entry edge by one more relaxation.
2. Loop: the cheapest closed walk from s covering all acceptance sets is a shortest path in the
   product lifted by the set S of acceptance sets already taken (a walk covers all sets iff the
   union of its marks is full; moves only enlarge S, so layers are processed in increasing S and
   each layer is closed by a label-correcting pass). One search handles all anchor points a of
   one anchor state qa at once (a matrix of labels: anchor x current point).
Exactness: every lasso of the product has this decomposition and every decomposition is a lasso,
so the minimum over anchors of the two exact minima is the optimum; it ranges over every
possible first suffix step, not only over states with accepting edges.

Only the reachable product is built: automaton states are explored from the initial state
through usable moves (a move is usable when some point offers its letter), and for each such
state the labels of all points form one vector.

Pruning (never cuts an optimal solution):
- automaton-level SCCs over usable moves: a closed walk lies inside one SCC, so only SCCs whose
  internal moves cover every acceptance set are searched, and only with their internal moves
  (no SCC at all: `NoPlanError`, "no accepting cycle reachable"; no accepting SCC even ignoring
  the points: "unsatisfiable");
- the moves available at (p, q) do not depend on p and costs are Euclidean (metric): a move that
  stays in the same automaton state and layer needs no further propagation (any continuation is
  at least as cheap directly from its source), so only changes of other states are re-queued;
- lower bounds instead of one Dijkstra per anchor: anchors are taken cheapest prefix first; a
  first batch of a few anchors, then every closing move found, gives an upper bound UB on J;
  a label L at point p for anchor a is masked when d(a) + beta (L + h) >= UB, where h is the
  straight way home |p - a|, or for every acceptance set j not yet taken the cheapest detour
  |p - x| + |x - a| through a point x where a move of set j can end (triangle inequality);
  anchors with d(a) >= UB are never searched. Masking never overwrites a label, so labels only
  decrease and every pass terminates.

After the search the plan is folded without changing its word: while the last prefix step equals
the last suffix step, it is dropped and the suffix rotated (saves one leg); a suffix made of k
copies of a block becomes the block (divides the loop cost by k). Then steps whose removal keeps
the word accepted (`automaton.accepts`) are dropped; by the triangle inequality that never costs
more (e.g. a second visit of the same point in a row). So the result is optimal over product
lassos and never worse than the plan of the optimal lasso.

Relation to the optimum over all plans (any subset of the available services per visit):
providing only positive literals loses nothing, since a letter satisfying a guard can be replaced
by the guard's positive literals at the same cost. Every plan whose word has an accepting run that
is in the same automaton state at every pass of the first suffix step is a product lasso, so it
cannot be cheaper than our result. A plan whose accepting runs all need several rounds of the
suffix (an automaton that counts rounds) is found as the unrolled loop and folded back. The tests
compare against an exhaustive brute force over plans of bounded length judged by `holds`.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Mapping
from dataclasses import dataclass
from itertools import pairwise
from typing import Literal, overload

import numpy as np
import numpy.typing as npt

from .automaton import Buchi, Edge, accepts, is_empty
from .budget import Budget
from .product import MoveGroup, Product, build_product
from .scc import acceptance_mask, accepting_mask_components

__all__ = [
    "MAX_ACCEPTANCE_SETS",
    "MAX_TASK_NODES",
    "NoPlanError",
    "Plan",
    "PlanInputError",
    "PlanStep",
    "UnknownPropositionError",
    "plan_for_formula",
    "synthesize_plan",
]

MAX_TASK_NODES = 400
"""Largest task formula (syntax tree nodes) `plan_for_formula` accepts."""

MAX_ACCEPTANCE_SETS = 16
"""The loop search is exponential in the number of acceptance sets (2^k layers)."""

_MINPLUS_BLOCK = 2_000_000  # elements of one min-plus temporary (bounds memory to ~16 MB)
_PROBE_ANCHORS = 4  # anchors of the first batch that sets the upper bound
_MAX_REDUCED_STEPS = 40  # plans up to this many steps get redundant steps removed
_MAX_REDUCTION_WORK = 4_000_000  # steps^2 * automaton edges: bound on the acceptance checks


class PlanInputError(ValueError):
    """The task cannot be planned as given (empty, too large, bad arguments)."""


class UnknownPropositionError(PlanInputError):
    """A proposition of the formula is not one of the agent's services."""

    def __init__(self, proposition: str, agent_id: int | None, services: frozenset[str]):
        self.proposition = proposition
        self.agent_id = agent_id
        self.services = frozenset(services)
        who = f"agent {agent_id}" if agent_id is not None else "the agent"
        offered = ", ".join(sorted(self.services)) or "none"
        super().__init__(
            f"proposition {proposition!r} of the task of {who} is not one of its services ({offered})"
        )


class NoPlanError(Exception):
    """No plan satisfies the task; `reason` says why (empty automaton, no reachable cycle)."""

    def __init__(self, reason: str, agent_id: int | None = None):
        self.reason = reason
        self.agent_id = agent_id
        who = f"agent {agent_id}" if agent_id is not None else "the agent"
        super().__init__(f"no plan satisfies the task of {who}: {reason}")


@dataclass(frozen=True)
class PlanStep:
    point: str
    position: tuple[float, float, float]  # [m]
    services: frozenset[str]


@dataclass(frozen=True)
class Plan:
    prefix: tuple[PlanStep, ...]
    suffix: tuple[PlanStep, ...]
    prefix_cost: float  # [m]
    suffix_cost: float  # [m]
    total_cost: float  # prefix_cost + beta * suffix_cost [m]

    @property
    def steps(self) -> tuple[PlanStep, ...]:
        """Prefix then suffix steps (plan index s = 0.. as in the step/event contract)."""
        return self.prefix + self.suffix

    def word(self) -> tuple[tuple[frozenset[str], ...], tuple[frozenset[str], ...]]:
        """The provided services as a lasso word (prefix letters, loop letters)."""
        return tuple(s.services for s in self.prefix), tuple(s.services for s in self.suffix)


# --------------------------------------------------------------------------- helpers


_FloatArray = npt.NDArray[np.float64]
_IntArray = npt.NDArray[np.int64]
# One plan step while the plan is assembled: (point index, letter provided there).
_Step = tuple[int, frozenset[str]]
# Back-pointers of one loop-search label matrix, per point: layer, state, point, move group.
_Preds = tuple[_IntArray, _IntArray, _IntArray, list[MoveGroup | None]]


@overload
def _minplus(
    labels: _FloatArray, dist: _FloatArray, with_arg: Literal[True]
) -> tuple[_FloatArray, _IntArray]: ...
@overload
def _minplus(
    labels: _FloatArray, dist: _FloatArray, with_arg: Literal[False] = ...
) -> tuple[_FloatArray, None]: ...
@overload
def _minplus(
    labels: _FloatArray, dist: _FloatArray, with_arg: bool
) -> tuple[_FloatArray, _IntArray | None]: ...
def _minplus(
    labels: _FloatArray, dist: _FloatArray, with_arg: bool = False
) -> tuple[_FloatArray, _IntArray | None]:
    """out[r, x] = min_p labels[r, p] + dist[p, x] over the finite columns p (rows = anchors)."""
    rows, _ = labels.shape
    cols = np.flatnonzero(np.isfinite(labels).any(axis=0))
    width = dist.shape[1]
    out = np.full((rows, width), np.inf)
    arg = np.full((rows, width), -1, dtype=np.int64) if with_arg else None
    if cols.size == 0:
        return out, arg
    sub = labels[:, cols]
    dsub = dist[cols]
    step = max(1, _MINPLUS_BLOCK // (cols.size * width))
    for lo in range(0, rows, step):
        block = sub[lo : lo + step, :, None] + dsub[None, :, :]
        if arg is not None:
            k = block.argmin(axis=1)
            arg[lo : lo + step] = cols[k]
            out[lo : lo + step] = np.take_along_axis(block, k[:, None, :], axis=1)[:, 0, :]
        else:
            out[lo : lo + step] = block.min(axis=1)
    return out, arg


def _letter_at(group: MoveGroup | None, point: int) -> frozenset[str]:
    if group is None:
        raise ValueError(f"no move into point {point} was recorded on the search's path")
    j = int(np.searchsorted(group.targets, point))
    return group.letters[j]


@dataclass
class _Prefix:
    """Shortest prefix labels: dist[q, p] over nodes (p, q); back-pointers for the path."""

    dist: np.ndarray  # (Q, P) [m]
    pred_state: np.ndarray  # (Q, P), -1: the move came from the start
    pred_point: np.ndarray  # (Q, P)
    pred_group: list[list[MoveGroup | None]]


def _prefix_search(prod: Product) -> _Prefix:
    nq, npts = prod.num_states, len(prod.names)
    dist = np.full((nq, npts), np.inf)
    pred_state = np.full((nq, npts), -2, dtype=np.int64)
    pred_point = np.full((nq, npts), -1, dtype=np.int64)
    pred_group: list[list[MoveGroup | None]] = [[None] * npts for _ in range(nq)]

    def relax(
        q_from: int, cand_all: np.ndarray, arg: np.ndarray | None, heap: list[tuple[float, int]]
    ) -> None:
        for g in prod.groups_from[q_from]:
            idx = g.targets
            cand = cand_all[idx]
            better = cand < dist[g.dst, idx]
            if not better.any():
                continue
            hit = idx[better]
            dist[g.dst, hit] = cand[better]
            pred_state[g.dst, hit] = -1 if arg is None else q_from
            pred_point[g.dst, hit] = -1 if arg is None else arg[hit]
            for k in hit.tolist():
                pred_group[g.dst][k] = g
            if arg is None or g.dst != q_from:
                heapq.heappush(heap, (float(dist[g.dst].min()), g.dst))

    heap: list[tuple[float, int]] = []
    relax(prod.initial, prod.dist_start, None, heap)
    while heap:
        key, q = heapq.heappop(heap)
        if key > dist[q].min():
            continue
        out, arg = _minplus(dist[q][None, :], prod.dist, with_arg=True)
        relax(q, out[0], arg[0], heap)
    return _Prefix(dist, pred_state, pred_point, pred_group)


@dataclass(frozen=True)
class _Entry:
    """Cheapest way to enter anchor (a, qa) by one specific move (for d and for c)."""

    cost: float
    pos: frozenset[str]
    neg: frozenset[str]
    src_state: int  # automaton state before the move (-1: the start)
    src_point: int  # point before the move (-1: the start)
    layer: int  # acceptance layer before the move (loop entries only)


_EntryEdges = dict[int, list[tuple[Edge, np.ndarray]]]


def _entry_edges(prod: Product, qa: int, scc: frozenset[int] | None) -> _EntryEdges:
    """Usable edges into qa (from inside `scc` if given) by source state: {q: [(edge, points)]}."""
    result: _EntryEdges = {}
    for e, where in prod.edges_into[qa]:
        if scc is None or e.src in scc:
            result.setdefault(e.src, []).append((e, where))
    return result


def _prefix_entries(prod: Product, pre: _Prefix, qa: int) -> dict[int, list[_Entry]]:
    """For each point a: the cheapest prefix ending with each distinct guard into (a, qa)."""
    best: dict[tuple[int, frozenset[str], frozenset[str]], _Entry] = {}
    for q, items in _entry_edges(prod, qa, None).items():
        sources: list[tuple[np.ndarray, np.ndarray | None]] = []
        if q == prod.initial:
            sources.append((prod.dist_start, None))
        if q in prod.reachable and np.isfinite(pre.dist[q]).any():
            out, arg = _minplus(pre.dist[q][None, :], prod.dist, with_arg=True)
            sources.append((out[0], arg[0]))
        for cand_all, via in sources:
            for e, where in items:
                for a in where.tolist():
                    cost = float(cand_all[a])
                    if not math.isfinite(cost):
                        continue
                    key = (a, frozenset(e.pos), frozenset(e.neg))
                    if key not in best or cost < best[key].cost:
                        src_state = -1 if via is None else q
                        src_point = -1 if via is None else int(via[a])
                        best[key] = _Entry(cost, key[1], key[2], src_state, src_point, 0)
    per_point: dict[int, list[_Entry]] = {}
    for (a, _, _), entry in best.items():
        per_point.setdefault(a, []).append(entry)
    return per_point


@dataclass
class _LoopResult:
    entries: list[dict[tuple[frozenset[str], frozenset[str]], _Entry]]  # per anchor row
    preds: dict[tuple[int, int], _Preds] | None  # (layer, state) -> back-pointers (recorded runs)


def _loop_search(
    prod: Product,
    scc: frozenset[int],
    qa: int,
    anchors: np.ndarray,
    d_anchor: np.ndarray,
    beta: float,
    upper: float,
    entry_edges: _EntryEdges,
    record: bool,
    prefix_entries: dict[int, list[_Entry]] | None = None,
) -> _LoopResult:
    """Cheapest accepting closed walks from (a, qa) back into it, for every anchor point a.

    Labels live in layers (acceptance mask S) x automaton state: a matrix (anchor, point).
    With `prefix_entries` (not when recording), every closing move found lowers `upper` to the
    objective of the lasso it completes, so the rest of the search is pruned harder.
    """
    full = prod.full_mask
    nrow, npts = anchors.size, len(prod.names)
    back = prod.dist[anchors]  # (nrow, P): |p - a| [m], lower bound of the way home
    rows = np.arange(nrow)
    layers: dict[int, dict[int, np.ndarray]] = {}
    preds: dict[tuple[int, int], _Preds] = {}
    pending: list[int] = []
    entries: list[dict[tuple[frozenset[str], frozenset[str]], _Entry]] = [dict() for _ in range(nrow)]
    groups = {q: [g for g in prod.groups_from[q] if g.dst in scc] for q in scc}
    # detour[j][r, p]: min over points x where a move of acceptance set j can end of
    # |p - x| + |x - a_r| [m], a lower bound of any way home from p that still takes set j.
    detour: list[np.ndarray] = []
    home_of_layer: dict[int, np.ndarray] = {}

    def home(layer: int) -> np.ndarray:
        if not detour:
            for j in range(prod.num_acc):
                ends = [g.targets for q in scc for g in groups[q] if g.acc >> j & 1]
                x = np.unique(np.concatenate(ends)) if ends else np.zeros(0, dtype=np.int64)
                if x.size == 0:
                    detour.append(np.full((nrow, npts), np.inf))
                    continue
                via, _ = _minplus(prod.dist[x][:, anchors].T, prod.dist[x])  # (nrow, P)
                detour.append(via)
        h = home_of_layer.get(layer)
        if h is None:
            h = back
            for j in range(prod.num_acc):
                if not layer >> j & 1:
                    h = np.maximum(h, detour[j])
            home_of_layer[layer] = h
        return h

    def matrix(layer: int, q: int) -> np.ndarray:
        states = layers.get(layer)
        if states is None:
            states = layers[layer] = {}
            heapq.heappush(pending, layer)
        m = states.get(q)
        if m is None:
            m = states[q] = np.full((nrow, npts), np.inf)
            if record:
                preds[(layer, q)] = (
                    np.full(npts, -2, dtype=np.int64),
                    np.full(npts, -2, dtype=np.int64),
                    np.full(npts, -2, dtype=np.int64),
                    [None] * npts,
                )
        return m

    def update(
        layer: int,
        g: MoveGroup,
        cand: np.ndarray,
        prev_layer: int,
        prev_state: int,
        prev_point: np.ndarray | None,
    ) -> bool:
        m = matrix(layer, g.dst)
        view = m[:, g.targets]
        better = cand < view
        if not better.any():
            return False
        m[:, g.targets] = np.where(better, cand, view)
        if record:
            hit = better[0]
            idx = g.targets[hit]
            pl, ps, pp, pg = preds[(layer, g.dst)]
            pl[idx] = prev_layer
            ps[idx] = prev_state
            pp[idx] = -1 if prev_point is None else prev_point[hit]
            for k in idx.tolist():
                pg[k] = g
        return True

    # First move out of the anchor (>= 1 step in every loop).
    for g in groups[qa]:
        cand = prod.dist[np.ix_(anchors, g.targets)]
        update(g.acc, g, cand, -1, -1, None)

    while pending:
        layer = heapq.heappop(pending)
        states = layers[layer]
        work = sorted(states)
        queued = set(work)
        while work:
            q = work.pop(0)
            queued.discard(q)
            m = states[q]
            if math.isfinite(upper):
                # Labels are only masked for this expansion, never overwritten: a stored label
                # only ever decreases, which keeps the label-correcting passes finite.
                with np.errstate(invalid="ignore"):
                    m = np.where(d_anchor[:, None] + beta * (m + home(layer)) >= upper, np.inf, m)
                if not np.isfinite(m).any():
                    continue
            out, arg = _minplus(m, prod.dist, with_arg=record)
            # Closing moves: back into (a, qa) with every acceptance set taken.
            for e, where in entry_edges.get(q, ()):
                if layer | acceptance_mask(e.acc) != full:
                    continue
                ok = np.isin(anchors, where)
                for r in rows[ok].tolist():
                    cost = float(out[r, anchors[r]])
                    if not math.isfinite(cost):
                        continue
                    key = (frozenset(e.pos), frozenset(e.neg))
                    old = entries[r].get(key)
                    if old is None or cost < old.cost:
                        src_point = int(arg[r, anchors[r]]) if arg is not None else -1
                        entries[r][key] = _Entry(cost, key[0], key[1], q, src_point, layer)
                        if prefix_entries is not None and not record:
                            for pe in prefix_entries.get(int(anchors[r]), ()):
                                if not (pe.pos | key[0]) & (pe.neg | key[1]):
                                    upper = min(upper, pe.cost + beta * cost)
            for g in groups[q]:
                target = layer | g.acc
                prev_point = arg[0, g.targets] if arg is not None else None
                changed = update(target, g, out[:, g.targets], layer, q, prev_point)
                if changed and target == layer and g.dst != q and g.dst not in queued:
                    work.append(g.dst)
                    queued.add(g.dst)
        if not record:
            del layers[layer]
            home_of_layer.pop(layer, None)
    return _LoopResult(entries, preds if record else None)


def _accepting_sccs(prod: Product) -> list[frozenset[int]]:
    """The automaton-level SCCs over usable moves whose internal moves cover every acceptance set."""
    nodes = sorted(prod.reachable)
    # successors in increasing state order: the SCC numbering (and so the search order) is stable
    arcs = sorted((q, g.dst, g.acc) for q in nodes for g in prod.groups_from[q])
    comp, accepting = accepting_mask_components(prod.num_states, arcs, prod.num_acc, nodes)
    members: dict[int, set[int]] = {}
    for q in nodes:
        members.setdefault(comp[q], set()).add(q)
    return [frozenset(members[c]) for c in sorted(accepting)]


def _no_cycle_reason(prod: Product) -> str:
    text = "no accepting cycle is reachable in the product with the points of interest"
    offered = frozenset().union(*prod.point_labels)
    missing = sorted(set().union(*prod.unusable_letters) - offered)
    apart = [sorted(s) for s in prod.unusable_letters if len(s) > 1 and s <= offered]
    notes = []
    if missing:
        notes.append("no point offers " + ", ".join(missing))
    if apart:
        shown = "; ".join("{" + ", ".join(n) + "}" for n in apart[:3])
        more = f" and {len(apart) - 3} more" if len(apart) > 3 else ""
        notes.append(f"no single point offers together {shown}{more}")
    return text + (f" ({'; '.join(notes)})" if notes else "")


# --------------------------------------------------------------------------- search driver


@dataclass(frozen=True)
class _Choice:
    objective: float
    scc: frozenset[int]
    qa: int
    anchor: int
    prefix_entry: _Entry
    loop_entry: _Entry


def _best_choice(
    rows: np.ndarray, result: _LoopResult, pentries: dict[int, list[_Entry]], beta: float
) -> list[tuple[float, _Entry, _Entry] | None]:
    """Per anchor row: the cheapest compatible (objective, prefix entry, loop entry), if any."""
    out: list[tuple[float, _Entry, _Entry] | None] = []
    for r, a in enumerate(rows.tolist()):
        best: tuple[float, _Entry, _Entry] | None = None
        for le in result.entries[r].values():
            for pe in pentries.get(a, ()):
                if (pe.pos | le.pos) & (pe.neg | le.neg):
                    continue  # no single letter satisfies both entry guards
                value = pe.cost + beta * le.cost
                if best is None or value < best[0]:
                    best = (value, pe, le)
        out.append(best)
    return out


def synthesize_plan(
    automaton: Buchi,
    points: Mapping[str, tuple[float, float, float]],
    labels: Mapping[str, frozenset[str]],
    start: tuple[float, float, float],
    beta: float = 1.0,
) -> Plan:
    """The cheapest accepting prefix-suffix plan (see the module docstring); NoPlanError if none."""
    if not (isinstance(beta, (int, float)) and math.isfinite(beta) and beta >= 0):
        raise PlanInputError(f"beta must be a finite number >= 0, got {beta!r}")
    unknown = sorted(set(labels) - set(points))
    if unknown:
        raise PlanInputError(f"labels name points that do not exist: {', '.join(unknown)}")
    if not points:
        raise NoPlanError("there are no points of interest")
    if automaton.num_acc > MAX_ACCEPTANCE_SETS:
        raise PlanInputError(
            f"the task's automaton has {automaton.num_acc} acceptance sets; the planner handles at "
            f"most {MAX_ACCEPTANCE_SETS} (its loop search is exponential in that number)"
        )
    if is_empty(automaton):
        raise NoPlanError("the formula is unsatisfiable (its Büchi automaton accepts no word)")
    prod = build_product(automaton, points, labels, start)
    sccs = _accepting_sccs(prod)
    if not sccs:
        raise NoPlanError(_no_cycle_reason(prod))
    pre = _prefix_search(prod)

    # Candidate anchors (a, qa), cheapest prefix first.
    candidates: list[tuple[float, int, int, frozenset[int]]] = []
    pentries_by_state: dict[int, dict[int, list[_Entry]]] = {}
    loop_edges_by_state: dict[int, _EntryEdges] = {}
    for scc in sccs:
        for qa in sorted(scc):
            pentries = _prefix_entries(prod, pre, qa)
            pentries_by_state[qa] = pentries
            loop_edges_by_state[qa] = _entry_edges(prod, qa, scc)
            for a, entries in pentries.items():
                candidates.append((min(e.cost for e in entries), qa, a, scc))
    candidates.sort(key=lambda c: (c[0], c[1], c[2]))

    best: _Choice | None = None

    def run(batch: list[tuple[float, int, int, frozenset[int]]], upper: float) -> None:
        nonlocal best
        by_state: dict[int, list[tuple[float, int, int, frozenset[int]]]] = {}
        for c in batch:
            by_state.setdefault(c[1], []).append(c)
        for qa, items in sorted(by_state.items()):
            scc = items[0][3]
            anchors = np.array([c[2] for c in items], dtype=np.int64)
            d_anchor = np.array([c[0] for c in items])
            bound = best.objective if best is not None else upper
            result = _loop_search(
                prod,
                scc,
                qa,
                anchors,
                d_anchor,
                beta,
                bound,
                loop_edges_by_state[qa],
                False,
                pentries_by_state[qa],
            )
            for r, choice in enumerate(_best_choice(anchors, result, pentries_by_state[qa], beta)):
                if choice is not None and (best is None or choice[0] < best.objective):
                    best = _Choice(choice[0], scc, qa, int(anchors[r]), choice[1], choice[2])

    run(candidates[:_PROBE_ANCHORS], math.inf)
    rest = [c for c in candidates[_PROBE_ANCHORS:] if best is None or c[0] < best.objective]
    if rest:
        run(rest, math.inf)
    if best is None:
        raise NoPlanError(_no_cycle_reason(prod))
    return _build_plan(automaton, prod, pre, best, beta)


def _build_plan(automaton: Buchi, prod: Product, pre: _Prefix, choice: _Choice, beta: float) -> Plan:
    # Re-run the loop search for the chosen anchor alone, recording back-pointers; the bound is
    # the optimum plus a little slack (labels on an optimal walk stay below it).
    anchors = np.array([choice.anchor], dtype=np.int64)
    key = (choice.loop_entry.pos, choice.loop_entry.neg)
    le = None
    for upper in (choice.objective * (1 + 1e-9) + 1e-9, math.inf):
        result = _loop_search(
            prod,
            choice.scc,
            choice.qa,
            anchors,
            np.array([choice.prefix_entry.cost]),
            beta,
            upper,
            _entry_edges(prod, choice.qa, choice.scc),
            True,
        )
        le = result.entries[0].get(key)
        if le is not None and le.cost <= choice.loop_entry.cost * (1 + 1e-9) + 1e-9:
            break
    assert le is not None, "the recorded loop search lost the optimal closing move"
    pe = choice.prefix_entry
    a = choice.anchor
    first_letter = pe.pos | le.pos

    # Loop: walk the back-pointers from the closing move's source to the anchor's first move.
    loop_steps: list[_Step] = [(a, first_letter)]
    layer, q, p = le.layer, le.src_state, le.src_point
    preds = result.preds
    assert preds is not None, "a recorded loop search keeps its back-pointers"
    while q != -1:
        pl, ps, pp, pg = preds[(layer, q)]
        loop_steps.append((p, _letter_at(pg[p], p)))
        layer, q, p = int(pl[p]), int(ps[p]), int(pp[p])
    loop_steps = [loop_steps[0]] + loop_steps[:0:-1]

    # Prefix: the entry move into the anchor, then back-pointers of the prefix search.
    prefix_steps: list[_Step] = []
    q, p = pe.src_state, pe.src_point
    while q != -1:
        prefix_steps.append((p, _letter_at(pre.pred_group[q][p], p)))
        q, p = int(pre.pred_state[q, p]), int(pre.pred_point[q, p])
    prefix_steps.reverse()

    prefix_steps, loop_steps = _fold(prefix_steps, loop_steps)
    prefix_steps, loop_steps = _drop_redundant(automaton, prod, prefix_steps, loop_steps, beta)
    return _plan_from_indices(prod, prefix_steps, loop_steps, beta)


def _drop_redundant(
    automaton: Buchi, prod: Product, prefix: list[_Step], loop: list[_Step], beta: float
) -> tuple[list[_Step], list[_Step]]:
    """Remove steps whose removal keeps the word accepted (e.g. a repeated visit of a point).

    Dropping a step never costs more (the legs around it are replaced by the straight line), so
    this only simplifies the plan. Long plans (see `_MAX_REDUCED_STEPS`, `_MAX_REDUCTION_WORK`)
    are left as they are.
    """
    steps = len(prefix) + len(loop)
    if steps > _MAX_REDUCED_STEPS or steps * steps * len(automaton.edges) > _MAX_REDUCTION_WORK:
        return prefix, loop

    def cost(pre: list[_Step], lp: list[_Step]) -> float:
        plan = _plan_from_indices(prod, pre, lp, beta)
        return plan.total_cost

    current = cost(prefix, loop)
    changed = True
    while changed:
        changed = False
        options = [(prefix[:i] + prefix[i + 1 :], loop) for i in range(len(prefix))]
        if len(loop) > 1:
            options += [(prefix, loop[:i] + loop[i + 1 :]) for i in range(len(loop))]
        for pre, lp in options:
            value = cost(pre, lp)
            if value > current + 1e-9 * (1.0 + current):
                continue
            if accepts(automaton, [s for _, s in pre], [s for _, s in lp]):
                prefix, loop, current = pre, lp, min(current, value)
                changed = True
                break
    return prefix, loop


def _fold(prefix: list[_Step], loop: list[_Step]) -> tuple[list[_Step], list[_Step]]:
    """Shorten the plan without changing its word (see the module docstring)."""
    while prefix and prefix[-1] == loop[-1]:
        prefix = prefix[:-1]
        loop = [loop[-1]] + loop[:-1]
    n = len(loop)
    for period in range(1, n):
        if n % period == 0 and loop == loop[:period] * (n // period):
            loop = loop[:period]
            break
    return prefix, loop


def _plan_from_indices(prod: Product, prefix: list[_Step], loop: list[_Step], beta: float) -> Plan:
    def step(k: int, letter: frozenset[str]) -> PlanStep:
        x, y, z = (float(v) for v in prod.positions[k])
        return PlanStep(prod.names[k], (x, y, z), frozenset(letter))

    path = [k for k, _ in prefix] + [loop[0][0]]
    prefix_cost = float(prod.dist_start[path[0]]) + sum(
        float(prod.dist[u, v]) for u, v in pairwise(path)
    )  # [m]
    cycle = [k for k, _ in loop]
    suffix_cost = sum(float(prod.dist[u, v]) for u, v in zip(cycle, cycle[1:] + cycle[:1]))  # [m]
    return Plan(
        prefix=tuple(step(k, s) for k, s in prefix),
        suffix=tuple(step(k, s) for k, s in loop),
        prefix_cost=prefix_cost,
        suffix_cost=suffix_cost,
        total_cost=prefix_cost + beta * suffix_cost,
    )


# --------------------------------------------------------------------------- formula front end


def plan_for_formula(
    formula_text: str,
    points: Mapping[str, tuple[float, float, float]],
    labels: Mapping[str, frozenset[str]],
    start: tuple[float, float, float],
    beta: float = 1.0,
    services: frozenset[str] | None = None,
    agent_id: int | None = None,
    budget: Budget | None = None,
) -> Plan:
    """Parse, check the propositions against the agent's services, translate (within `budget`,
    `TranslationLimitError` beyond it) and plan.

    `services` defaults to every service offered at some point. Raises `LtlSyntaxError`,
    `UnknownPropositionError`, `PlanInputError` (empty or too large task) or `NoPlanError`
    (carrying `agent_id`).
    """
    from .parser import parse_ltl
    from .syntax import atoms, size
    from .translate import translate

    who = f"agent {agent_id}" if agent_id is not None else "the agent"
    if not isinstance(formula_text, str) or not formula_text.strip():
        raise PlanInputError(f"the task of {who} is empty: give an LTL formula")
    formula = parse_ltl(formula_text)
    nodes = size(formula)
    if nodes > MAX_TASK_NODES:
        raise PlanInputError(
            f"the task of {who} is too large: {nodes} syntax tree nodes "
            f"(the planner accepts at most {MAX_TASK_NODES})"
        )
    offered = (
        frozenset(services)
        if services is not None
        else frozenset().union(*(frozenset(v) for v in labels.values()))
    )
    for name in sorted(atoms(formula)):
        if name not in offered:
            raise UnknownPropositionError(name, agent_id, offered)
    automaton = translate(formula, budget)
    try:
        return synthesize_plan(automaton, points, labels, start, beta)
    except NoPlanError as exc:
        raise NoPlanError(exc.reason, agent_id) from None
