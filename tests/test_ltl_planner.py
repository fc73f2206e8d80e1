"""Product and cheapest prefix-suffix plans, and bad planner input.

The planner is checked against an independent brute force that knows nothing of automata: it
enumerates plans in the paper's sense (any subset of the available services at each visit) and
judges each word with the direct semantics `holds`.
"""

from __future__ import annotations

import itertools
import math
import random

import pytest

from ltl_coord_core.ltl.automaton import Buchi, Edge
from ltl_coord_core.ltl.errors import LtlSyntaxError
from ltl_coord_core.ltl.parser import parse_ltl
from ltl_coord_core.ltl.planner import (
    NoPlanError,
    Plan,
    PlanInputError,
    UnknownPropositionError,
    plan_for_formula,
    synthesize_plan,
)
from ltl_coord_core.ltl.semantics import holds
from ltl_coord_core.ltl.syntax import (
    Always,
    And,
    Atom,
    Eventually,
    Formula,
    Next,
    Not,
    Or,
    Release,
    Until,
    to_string,
)
from ltl_coord_core.ltl.translate import translate

EPS = 1e-9


def euclid(p, q) -> float:
    return math.sqrt(sum((a - b) ** 2 for a, b in zip(p, q)))


def lasso_costs(start, prefix_pos, suffix_pos) -> tuple[float, float]:
    """Hand-rolled costs: start -> prefix -> first suffix step; one loop of the suffix."""
    path = [start] + list(prefix_pos) + [suffix_pos[0]]
    pre = sum(euclid(u, v) for u, v in itertools.pairwise(path))
    cyc = list(suffix_pos) + [suffix_pos[0]]
    suf = sum(euclid(u, v) for u, v in itertools.pairwise(cyc))
    return pre, suf


def check_plan_consistent(plan: Plan, points, labels, start, beta) -> None:
    """Steps name real points with their positions, provide only available services, and the
    reported costs equal the hand-rolled sums."""
    assert len(plan.suffix) >= 1
    for step in plan.steps:
        assert step.position == tuple(float(v) for v in points[step.point])
        assert step.services <= labels.get(step.point, frozenset())
    pre, suf = lasso_costs(start, [s.position for s in plan.prefix], [s.position for s in plan.suffix])
    assert plan.prefix_cost == pytest.approx(pre, abs=1e-9)
    assert plan.suffix_cost == pytest.approx(suf, abs=1e-9)
    assert plan.total_cost == pytest.approx(pre + beta * suf, abs=1e-9)


# --------------------------------------------------------------------------- brute force


def brute_force(formula: Formula, points, labels, start, beta: float, bound: int):
    """Cheapest plan with at most `bound` steps (prefix + suffix), or (inf, None).

    Exhaustive for the bound: every plan is a word w = w_1..w_n (n <= bound) split into a prefix
    w[:k] and a non-empty loop w[k:], plus a point for each position whose services contain its
    letter. We enumerate every n <= bound, every word over the letters some point can provide
    (every subset of every point's services), every split k < n and every consistent point
    assignment, so every plan of <= bound steps is costed; its word is judged by `holds` alone.
    """
    names = list(points)
    letters = sorted(
        {
            frozenset(c)
            for n in names
            for r in range(len(labels[n]) + 1)
            for c in itertools.combinations(sorted(labels[n]), r)
        },
        key=lambda s: (len(s), sorted(s)),
    )
    best, best_plan = math.inf, None
    for n in range(1, bound + 1):
        for word in itertools.product(letters, repeat=n):
            options = [[p for p in names if w <= labels[p]] for w in word]
            for k in range(n):
                if not holds(formula, word[:k], word[k:]):
                    continue
                for assign in itertools.product(*options):
                    pos = [points[p] for p in assign]
                    pre, suf = lasso_costs(start, pos[:k], pos[k:])
                    if pre + beta * suf < best - EPS:
                        best = pre + beta * suf
                        best_plan = (assign[:k], word[:k], assign[k:], word[k:])
    return best, best_plan


def random_formula(rng: random.Random, aps: list[str], depth: int) -> Formula:
    if depth == 0 or rng.random() < 0.25:
        return Atom(rng.choice(aps))
    kind = rng.choice(["not", "and", "or", "X", "F", "G", "U", "R", "GF", "FG"])
    sub = lambda: random_formula(rng, aps, depth - 1)  # noqa: E731
    if kind == "not":
        return Not(sub())
    if kind == "and":
        return And((sub(), sub()))
    if kind == "or":
        return Or((sub(), sub()))
    if kind == "X":
        return Next(sub())
    if kind == "F":
        return Eventually(sub())
    if kind == "G":
        return Always(sub())
    if kind == "U":
        return Until(sub(), sub())
    if kind == "R":
        return Release(sub(), sub())
    if kind == "GF":
        return Always(Eventually(sub()))
    return Eventually(Always(sub()))


def random_instance(seed: int):
    rng = random.Random(seed)
    aps = ["a", "b"]
    npts = rng.choice([1, 2, 3])
    points = {f"c{k}": tuple(float(rng.randint(-3, 3)) for _ in range(3)) for k in range(npts)}
    labels = {name: frozenset(ap for ap in aps if rng.random() < 0.6) for name in points}
    start = tuple(float(rng.randint(-3, 3)) for _ in range(3))
    beta = rng.choice([1.0, 1.0, 0.5, 2.0])
    formula = random_formula(rng, aps, rng.choice([2, 3]))
    return formula, points, labels, start, beta


BOUND = 4


@pytest.mark.parametrize("seed", range(120))
def test_random_instances_against_brute_force(seed):
    formula, points, labels, start, beta = random_instance(seed)
    automaton = translate(formula)
    best, best_plan = brute_force(formula, points, labels, start, beta, BOUND)
    try:
        plan = synthesize_plan(automaton, points, labels, start, beta)
    except NoPlanError:
        assert best == math.inf, (to_string(formula), best_plan)
        return
    check_plan_consistent(plan, points, labels, start, beta)
    prefix_word, loop_word = plan.word()
    assert holds(formula, prefix_word, loop_word), to_string(formula)
    # Optimality: no plan of <= BOUND steps is cheaper than ours.
    assert plan.total_cost <= best + 1e-9, (to_string(formula), best_plan, plan)
    # The brute force is exhaustive up to BOUND, so it must find ours (or one as cheap).
    if len(plan.steps) <= BOUND:
        assert best <= plan.total_cost + 1e-9


# --------------------------------------------------------------------------- paper, section IV

PAPER_POINTS = {
    "c1": (10.0, 10.0, 10.0),
    "c2": (-5.0, 0.0, 5.0),
    "c3": (5.0, -2.0, -7.0),
    "c4": (0.0, -6.0, 2.0),
}
PAPER_STARTS = {
    1: (0.0, 0.0, 0.0),
    2: (-2.1, -2.3, 2.0),
    3: (1.3, 1.3, 1.5),
    4: (-2.0, 3.25, 2.2),
    5: (2.0, 2.4, -0.15),
}
PAPER_FORMULAS = {  # readings of the paper's tasks
    1: "G F (r1 & X (g1 & X (m1 & X b1)))",
    2: "F m2 & G F r2 & G F b2",
    3: "F m3 & G F r3 & G F b3",
    4: "G F (g4 & X (b4 & X (m4 & X g4)))",
    5: "r5 & G F b5 & G F (m5 & X g5)",
}
# The published plans, (point, service) pairs: (prefix, suffix).
PAPER_PLANS = {
    1: ([], [("c1", "r"), ("c3", "g"), ("c4", "m"), ("c2", "b")]),
    2: ([("c2", "b"), ("c4", "m")], [("c1", "r"), ("c2", "b")]),
    3: ([("c4", "m"), ("c3", "g")], [("c1", "r"), ("c2", "b")]),
    4: ([], [("c3", "g"), ("c2", "b"), ("c4", "m"), ("c3", "g")]),
    5: ([("c1", "r")], [("c4", "m"), ("c3", "g"), ("c2", "b")]),
}


def paper_labels(i: int) -> dict[str, frozenset[str]]:
    return {
        "c1": frozenset({f"r{i}"}),
        "c2": frozenset({f"b{i}"}),
        "c3": frozenset({f"g{i}"}),
        "c4": frozenset({f"m{i}"}),
    }


@pytest.mark.parametrize("agent", sorted(PAPER_FORMULAS))
def test_paper_plans_satisfy_their_tasks_and_ours_is_no_costlier(agent):
    formula = parse_ltl(PAPER_FORMULAS[agent])
    start = PAPER_STARTS[agent]
    prefix, suffix = PAPER_PLANS[agent]
    paper_word = (
        [frozenset({f"{s}{agent}"}) for _, s in prefix],
        [frozenset({f"{s}{agent}"}) for _, s in suffix],
    )
    assert holds(formula, *paper_word)
    paper_pre, paper_suf = lasso_costs(
        start, [PAPER_POINTS[p] for p, _ in prefix], [PAPER_POINTS[p] for p, _ in suffix]
    )
    labels = paper_labels(agent)
    plan = plan_for_formula(PAPER_FORMULAS[agent], PAPER_POINTS, labels, start, agent_id=agent)
    check_plan_consistent(plan, PAPER_POINTS, labels, start, 1.0)
    assert holds(formula, *plan.word())
    assert plan.total_cost <= paper_pre + paper_suf + 1e-9


def test_paper_agent_1_plan_by_hand():
    # phi1 forces the loop r g m b (in some rotation); the loop c1 c3 c4 c2 costs the same in every
    # rotation, so the optimum enters it at the point nearest to x1 = 0: c2 (|c2| = sqrt 50).
    plan = plan_for_formula(PAPER_FORMULAS[1], PAPER_POINTS, paper_labels(1), PAPER_STARTS[1])
    assert plan.prefix == ()
    assert [s.point for s in plan.suffix] == ["c2", "c1", "c3", "c4"]
    assert plan.prefix_cost == pytest.approx(math.sqrt(50.0))
    loop = ["c1", "c3", "c4", "c2", "c1"]
    assert plan.suffix_cost == pytest.approx(
        sum(euclid(PAPER_POINTS[u], PAPER_POINTS[v]) for u, v in itertools.pairwise(loop))
    )


# --------------------------------------------------------------------------- hand-made automata


def one_state_gf_ab() -> Buchi:
    """GF a & GF b as a one-state TGBA: acceptance set 0 for a, set 1 for b."""
    e = frozenset()
    return Buchi(
        aps=("a", "b"),
        num_states=1,
        initial=0,
        edges=(
            Edge(0, 0, e, e, frozenset()),
            Edge(0, 0, frozenset({"a"}), e, frozenset({0})),
            Edge(0, 0, frozenset({"b"}), e, frozenset({1})),
        ),
        num_acc=2,
    )


def test_generalized_acceptance_needs_a_cycle_through_both_sets():
    # a at A = (4, 0, 0), b at B = (0, 3, 0) and at far F = (0, 30, 0); start at the origin.
    points = {"A": (4.0, 0.0, 0.0), "B": (0.0, 3.0, 0.0), "F": (0.0, 30.0, 0.0)}
    labels = {"A": frozenset({"a"}), "B": frozenset({"b"}), "F": frozenset({"b"})}
    plan = synthesize_plan(one_state_gf_ab(), points, labels, (0.0, 0.0, 0.0), beta=1.0)
    # Loop A <-> B costs 2 * 5 = 10; entering at B costs 3 (< 4 at A).
    assert {s.point for s in plan.suffix} == {"A", "B"}
    assert plan.prefix == ()
    assert plan.suffix[0].point == "B"
    assert plan.prefix_cost == pytest.approx(3.0)
    assert plan.suffix_cost == pytest.approx(10.0)


def test_first_suffix_step_need_not_be_an_accepting_edge_target():
    # Hand-made automaton for G F a & G (a -> X n) & G (!a -> X a)-like alternation: the accepting
    # edge is the move providing a (only at A, far away); after it the agent must provide n
    # (only at N, next to the start). The loop is A N (cost 2 * 9 = 18); entering it at A costs
    # 10, at N only 1, so the optimum's first suffix step is N, the target of a non-accepting edge.
    e = frozenset()
    a, n = frozenset({"a"}), frozenset({"n"})
    alt = Buchi(
        ("a", "n"),
        2,
        0,
        (Edge(0, 1, a, e, frozenset({0})), Edge(1, 0, n, e, frozenset())),
        1,
    )
    points = {"A": (10.0, 0.0, 0.0), "N": (1.0, 0.0, 0.0)}
    labels = {"A": a, "N": n}
    plan = synthesize_plan(alt, points, labels, (0.0, 0.0, 0.0), beta=1.0)
    # The first letter must be a: loop (A, a) (N, n) entered at A costs 10 + 18 = 28; entered at
    # N it needs the prefix (A, a): 10 + 9 + 18 = 37.
    assert plan.prefix == ()
    assert [s.point for s in plan.suffix] == ["A", "N"]
    assert plan.total_cost == pytest.approx(28.0)
    # Now let the run start in state 2, whose only edge provides n and leads to state 0: the loop
    # (N, n) (A, a) is entered at N (by 2 -> 0 from the start, by 1 -> 0 around the loop): 1 + 18.
    free = Buchi(
        ("a", "n"),
        3,
        2,
        (Edge(0, 1, a, e, frozenset({0})), Edge(1, 0, n, e, frozenset()), Edge(2, 0, n, e, frozenset())),
        1,
    )
    plan = synthesize_plan(free, points, labels, (0.0, 0.0, 0.0), beta=1.0)
    assert plan.prefix == ()
    assert [s.point for s in plan.suffix] == ["N", "A"]
    assert plan.total_cost == pytest.approx(19.0)


def test_loop_that_the_automaton_unrolls_is_folded():
    # The automaton counts visits modulo 4 (a b a b) and accepts once per round; the word
    # (a b)^omega needs two rounds of the point loop per automaton cycle. The plan states the
    # loop once: suffix A B (cost 2 * 5), not A B A B (cost 20).
    e = frozenset()
    a, b = frozenset({"a"}), frozenset({"b"})
    counter = Buchi(
        ("a", "b"),
        4,
        0,
        (
            Edge(0, 1, a, e, frozenset()),
            Edge(1, 2, b, e, frozenset()),
            Edge(2, 3, a, e, frozenset()),
            Edge(3, 0, b, e, frozenset({0})),
        ),
        1,
    )
    points = {"A": (0.0, 0.0, 0.0), "B": (5.0, 0.0, 0.0)}
    labels = {"A": a, "B": b}
    plan = synthesize_plan(counter, points, labels, (0.0, 0.0, 0.0))
    assert [s.point for s in plan.suffix] == ["A", "B"]
    assert plan.suffix_cost == pytest.approx(10.0)
    assert plan.prefix_cost == pytest.approx(0.0)


def test_beta_trades_prefix_against_suffix():
    # GF a: a at near N (loop cost 0) ... and the loop cost only matters through beta; with two
    # a-points the cheapest is the nearest one for every beta (self-loops are free).
    points = {"A": (3.0, 0.0, 0.0), "B": (0.0, 4.0, 0.0)}
    labels = {"A": frozenset({"a"}), "B": frozenset({"b"})}
    for beta in (0.0, 1.0, 5.0):
        plan = synthesize_plan(one_state_gf_ab(), points, labels, (0.0, 0.0, 0.0), beta=beta)
        # Loop A B costs 10; enter at A (3) — cheaper than at B (4).
        assert plan.suffix[0].point == "A"
        assert plan.total_cost == pytest.approx(3.0 + beta * 10.0)


# --------------------------------------------------------------------------- bad input


def test_unknown_proposition_names_it_and_the_agent():
    with pytest.raises(UnknownPropositionError) as info:
        plan_for_formula("G F r1 & F x9", PAPER_POINTS, paper_labels(1), PAPER_STARTS[1], agent_id=1)
    text = str(info.value)
    assert "'x9'" in text and "agent 1" in text
    assert info.value.proposition == "x9" and info.value.agent_id == 1


def test_unsatisfiable_task_is_reported_as_an_empty_automaton():
    with pytest.raises(NoPlanError) as info:
        plan_for_formula("G F r1 & G !r1", PAPER_POINTS, paper_labels(1), PAPER_STARTS[1], agent_id=1)
    text = str(info.value)
    assert text.startswith("no plan satisfies the task of agent 1")
    assert "unsatisfiable" in text and "accepts no word" in text


def test_two_services_at_two_points_in_one_step_has_no_plan():
    with pytest.raises(NoPlanError) as info:
        plan_for_formula("G F (r3 & b3)", PAPER_POINTS, paper_labels(3), PAPER_STARTS[3], agent_id=3)
    text = str(info.value)
    assert text.startswith("no plan satisfies the task of agent 3")
    assert "no accepting cycle is reachable" in text
    assert "{b3, r3}" in text


def test_service_offered_nowhere_has_no_plan():
    labels = {"c1": frozenset({"r1"}), "c2": frozenset(), "c3": frozenset(), "c4": frozenset()}
    with pytest.raises(NoPlanError) as info:
        plan_for_formula(
            "F b1", PAPER_POINTS, labels, PAPER_STARTS[1], services=frozenset({"r1", "b1"}), agent_id=1
        )
    assert "no point offers b1" in str(info.value)


@pytest.mark.parametrize("text", ["", "   "])
def test_empty_formula_is_a_clear_error(text):
    with pytest.raises(PlanInputError, match="empty"):
        plan_for_formula(text, PAPER_POINTS, paper_labels(1), PAPER_STARTS[1], agent_id=1)


def test_huge_formula_is_a_clear_error():
    text = " & ".join("F r1" for _ in range(250))  # 501 syntax tree nodes
    with pytest.raises(PlanInputError, match=r"too large.*at most"):
        plan_for_formula(text, PAPER_POINTS, paper_labels(1), PAPER_STARTS[1], agent_id=1)


def test_syntax_error_points_at_the_place():
    with pytest.raises(LtlSyntaxError) as info:
        plan_for_formula("G F (r1 &", PAPER_POINTS, paper_labels(1), PAPER_STARTS[1], agent_id=1)
    assert info.value.position == len("G F (r1 &")


def test_bad_arguments():
    with pytest.raises(PlanInputError, match="beta"):
        synthesize_plan(one_state_gf_ab(), {"A": (0.0, 0.0, 0.0)}, {}, (0.0, 0.0, 0.0), beta=-1.0)
    with pytest.raises(PlanInputError, match="Z"):
        synthesize_plan(one_state_gf_ab(), {"A": (0.0, 0.0, 0.0)}, {"Z": frozenset()}, (0.0, 0.0, 0.0))
    with pytest.raises(NoPlanError, match="no points"):
        synthesize_plan(one_state_gf_ab(), {}, {}, (0.0, 0.0, 0.0))


# --------------------------------------------------------------------------- larger instances


def reference_objective(automaton: Buchi, points, labels, start, beta: float) -> float:
    """Textbook version of the planner's optimum, for instances too large for the brute force.

    Explicit product nodes (point, state); a move into (p', q') by edge e needs pos(e) within the
    services of p'. Lasso = prefix into the anchor s by edge e, closed walk from s back into s by
    edge e' covering every acceptance set (plain Dijkstra per anchor over (node, sets taken)),
    with one letter at s satisfying both e and e'. No pruning, no vectors, no shared code.
    """
    import heapq

    names = list(points)
    full = (1 << automaton.num_acc) - 1
    moves = []  # (src state, dst state, point, acc mask, pos, neg)
    for e in automaton.edges:
        for p in names:
            if e.pos <= labels.get(p, frozenset()):
                mask = sum(1 << j for j in e.acc)
                moves.append((e.src, e.dst, p, mask, e.pos, e.neg))
    out: dict[int, list] = {}
    for mv in moves:
        out.setdefault(mv[0], []).append(mv)

    def dist(u, v):
        return euclid(points[u] if u != "<start>" else start, points[v])

    # Prefix: Dijkstra over nodes from the start node ("<start>", initial).
    d = {("<start>", automaton.initial): 0.0}
    heap = [(0.0, "<start>", automaton.initial)]
    done = set()
    while heap:
        c, p, q = heapq.heappop(heap)
        if (p, q) in done:
            continue
        done.add((p, q))
        for _, dst, p2, _, _, _ in out.get(q, ()):
            c2 = c + dist(p, p2)
            if c2 < d.get((p2, dst), math.inf):
                d[(p2, dst)] = c2
                heapq.heappush(heap, (c2, p2, dst))
    entry: dict[tuple, float] = {}  # (anchor point, anchor state, pos, neg) -> cheapest prefix
    for (p, q), c in d.items():
        for _, dst, p2, _, pos, neg in out.get(q, ()):
            key = (p2, dst, pos, neg)
            entry[key] = min(entry.get(key, math.inf), c + dist(p, p2))

    best = math.inf
    anchors = {(a, qa) for a, qa, _, _ in entry}
    for a, qa in anchors:
        lab = {(a, qa, 0): 0.0}
        heap = [(0.0, a, qa, 0)]
        closed: dict[tuple, float] = {}
        seen = set()
        while heap:
            c, p, q, s = heapq.heappop(heap)
            if (p, q, s) in seen:
                continue
            seen.add((p, q, s))
            for _, dst, p2, mask, pos, neg in out.get(q, ()):
                c2 = c + dist(p, p2)
                s2 = s | mask
                if p2 == a and dst == qa and s2 == full:
                    closed[(pos, neg)] = min(closed.get((pos, neg), math.inf), c2)
                if c2 < lab.get((p2, dst, s2), math.inf):
                    lab[(p2, dst, s2)] = c2
                    heapq.heappush(heap, (c2, p2, dst, s2))
        for (a2, q2, pos1, neg1), c1 in entry.items():
            if (a2, q2) != (a, qa):
                continue
            for (pos2, neg2), c2 in closed.items():
                if not (pos1 | pos2) & (neg1 | neg2):
                    best = min(best, c1 + beta * c2)
    return best


def larger_instance(seed: int):
    rng = random.Random(10_000 + seed)
    aps = ["a", "b", "c"]
    npts = rng.randint(4, 8)
    points = {f"c{k}": tuple(float(rng.randint(-9, 9)) for _ in range(3)) for k in range(npts)}
    labels = {n: frozenset(ap for ap in aps if rng.random() < 0.4) for n in points}
    start = tuple(float(rng.randint(-9, 9)) for _ in range(3))
    beta = rng.choice([1.0, 0.3, 3.0])
    if seed % 3 == 0:
        formula = parse_ltl(" & ".join(f"G F {ap}" for ap in aps))
    else:
        formula = random_formula(rng, aps, 3)
    return formula, points, labels, start, beta


@pytest.mark.parametrize("seed", range(60))
def test_larger_instances_against_textbook_search(seed):
    formula, points, labels, start, beta = larger_instance(seed)
    automaton = translate(formula)
    expected = reference_objective(automaton, points, labels, start, beta)
    try:
        plan = synthesize_plan(automaton, points, labels, start, beta)
    except NoPlanError:
        assert expected == math.inf, to_string(formula)
        return
    check_plan_consistent(plan, points, labels, start, beta)
    assert holds(formula, *plan.word()), to_string(formula)
    # Folding and dropping redundant steps may only make our plan cheaper than the lasso optimum.
    assert plan.total_cost <= expected + 1e-9, to_string(formula)


def test_alternating_task_with_two_states_in_one_layer_terminates():
    # Regression: two automaton states updating each other within one acceptance layer while the
    # upper bound masked their labels used to ping-pong forever (G F (p0 & X p1), 4 points).
    points = {
        "c0": (10.0, 0.0, 0.0),
        "c1": (0.0, 10.0, 0.0),
        "c2": (-10.0, 0.0, 0.0),
        "c3": (0.0, -10.0, 0.0),
    }
    labels = {name: frozenset({f"p{k % 2}"}) for k, name in enumerate(points)}
    formula = parse_ltl("G F (p0 & X p1)")
    plan = synthesize_plan(translate(formula), points, labels, (0.0, 0.0, 0.0))
    assert holds(formula, *plan.word())
    # Loop between c0 and a neighbour p1-point: 2 * |c0 - c1| = 20 sqrt 2, entered from the origin
    # at distance 10.
    assert plan.total_cost == pytest.approx(10.0 + 20.0 * math.sqrt(2.0))


def test_fold_keeps_the_word():
    from ltl_coord_core.ltl.planner import _fold

    x, y, z = frozenset({"x"}), frozenset({"y"}), frozenset({"z"})
    # x y (z y)^w = x (y z)^w: the last prefix step equals the last loop step.
    assert _fold([(0, x), (1, y)], [(2, z), (1, y)]) == ([(0, x)], [(1, y), (2, z)])
    # (a b a b)^w = (a b)^w.
    assert _fold([], [(0, x), (1, y), (0, x), (1, y)]) == ([], [(0, x), (1, y)])
    # Nothing to fold: the same step with another letter is another step.
    assert _fold([(1, z)], [(2, z), (1, y)]) == ([(1, z)], [(2, z), (1, y)])
