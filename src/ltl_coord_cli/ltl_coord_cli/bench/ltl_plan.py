"""Section `plan` of `ltl-coord bench ltl`: plan synthesis time vs points and vs formula size.

Instances: points drawn uniformly in a 100 m cube (fixed seed), the start at the origin; with n
points and k propositions p0..p(k-1), point i offers p(i mod k) (with fewer points than
propositions, point i offers every p(j) with j mod n = i). Families with k propositions:
  GF-conjunction  G F p0 & ... & G F p(k-1)        (1 state, k acceptance sets: the loop is a
                                                    group TSP over the k services)
  patrol          G F (p0 & X (p1 & ... X p(k-1)))  (2^(k-1) states, 1 acceptance set)
  sequence        F (p0 & F (p1 & ... F p(k-1)))    (k+1 states: the prefix is the hard part)
Translation and planning are timed separately; "plan ms" is the wall-clock time of
`synthesize_plan` alone, "cpu ms" its process CPU time (robust when the machine is shared). The last
table compares our plans for the paper's scenario with the paper's published plans (section IV).
"""

from __future__ import annotations

import itertools
import math
import time

import numpy as np

from ltl_coord_cli.bench.measure import TimeLimitExceeded, table, time_limit

TITLE = "plan synthesis (product with the points of interest, cheapest prefix-suffix lasso)"
PLAN_LIMIT_S = 120.0  # per plan [s]

# Section IV of the paper: the published plans, (point, service letter) per step.
PAPER_PLANS = {
    1: ([], [("c1", "r"), ("c3", "g"), ("c4", "m"), ("c2", "b")]),
    2: ([("c2", "b"), ("c4", "m")], [("c1", "r"), ("c2", "b")]),
    3: ([("c4", "m"), ("c3", "g")], [("c1", "r"), ("c2", "b")]),
    4: ([], [("c3", "g"), ("c2", "b"), ("c4", "m"), ("c3", "g")]),
    5: ([("c1", "r")], [("c4", "m"), ("c3", "g"), ("c2", "b")]),
}


def gf_conjunction(k: int) -> str:
    return " & ".join(f"G F p{i}" for i in range(k))


def _nested(k: int, op: str) -> str:
    text = f"p{k - 1}"
    for i in range(k - 2, -1, -1):
        text = f"p{i} & {op} ({text})"
    return text


def patrol(k: int) -> str:
    return f"G F ({_nested(k, 'X')})"


def sequence(k: int) -> str:
    return f"F ({_nested(k, 'F')})"


FAMILIES = {"GF-conjunction": gf_conjunction, "patrol": patrol, "sequence": sequence}


def instance(n: int, k: int, seed: int = 0):
    """Points (name -> position [m]), labels (name -> services) and the start of one instance."""
    rng = np.random.default_rng(seed)
    points = {f"c{i}": tuple(float(v) for v in rng.uniform(-50.0, 50.0, 3)) for i in range(n)}
    if n >= k:
        labels = {f"c{i}": frozenset({f"p{i % k}"}) for i in range(n)}
    else:
        labels = {f"c{i}": frozenset(f"p{j}" for j in range(k) if j % n == i) for i in range(n)}
    return points, labels, (0.0, 0.0, 0.0)


def measure(family: str, k: int, n: int) -> dict:
    from ltl_coord_core.ltl.parser import parse_ltl
    from ltl_coord_core.ltl.planner import NoPlanError, synthesize_plan
    from ltl_coord_core.ltl.translate import translate

    text = FAMILIES[family](k)
    t0 = time.perf_counter()
    automaton = translate(parse_ltl(text))
    t1 = time.perf_counter()
    points, labels, start = instance(n, k)
    record = {
        "family": family,
        "k": k,
        "points": n,
        "formula": text,
        "states": automaton.num_states,
        "edges": len(automaton.edges),
        "acc": automaton.num_acc,
        "translate_ms": 1e3 * (t1 - t0),
    }
    try:
        with time_limit(PLAN_LIMIT_S):
            t2, c2 = time.perf_counter(), time.process_time()
            plan = synthesize_plan(automaton, points, labels, start)
            t3, c3 = time.perf_counter(), time.process_time()
    except TimeLimitExceeded:
        return {**record, "status": "timeout", "plan_ms": None, "plan_cpu_ms": None}
    except NoPlanError as exc:
        return {**record, "status": f"no plan: {exc.reason}", "plan_ms": None, "plan_cpu_ms": None}
    return {
        **record,
        "status": "ok",
        "plan_ms": 1e3 * (t3 - t2),
        "plan_cpu_ms": 1e3 * (c3 - c2),
        "prefix_steps": len(plan.prefix),
        "suffix_steps": len(plan.suffix),
        "total_cost_m": plan.total_cost,
    }


def _row(rec: dict, first: str) -> list:
    plan_ms = f"{rec['plan_ms']:.0f}" if rec["plan_ms"] is not None else rec["status"]
    cpu_ms = f"{rec['plan_cpu_ms']:.0f}" if rec["plan_cpu_ms"] is not None else ""
    steps = f"{rec['prefix_steps']}+{rec['suffix_steps']}" if rec["status"] == "ok" else ""
    cost = f"{rec['total_cost_m']:.1f}" if rec["status"] == "ok" else ""
    return [
        first,
        rec["points"],
        rec["states"],
        rec["edges"],
        rec["acc"],
        f"{rec['translate_ms']:.0f}",
        plan_ms,
        cpu_ms,
        steps,
        cost,
    ]


HEADERS = [
    "family k",
    "points",
    "states",
    "edges",
    "acc",
    "transl ms",
    "plan ms",
    "cpu ms",
    "steps",
    "cost m",
]


def paper_comparison() -> list[dict]:
    """Our plan and the paper's for each agent of `scenarios/paper.yaml`, with their costs."""
    from ltl_coord_core.planning import plan_agent, scenario_points
    from ltl_coord_core.scenario import default_scenario_path, load_scenario

    scenario = load_scenario(default_scenario_path())
    points = scenario_points(scenario)
    rows = []
    for agent in scenario.agents:
        start = tuple(float(v) for v in agent.initial_position)
        plan = plan_agent(scenario, agent.id)
        paper = PAPER_PLANS.get(agent.id)
        record = {
            "id": agent.id,
            "formula": agent.formula,
            "ours": {
                "prefix": [s.point for s in plan.prefix],
                "suffix": [s.point for s in plan.suffix],
                "prefix_cost_m": plan.prefix_cost,
                "suffix_cost_m": plan.suffix_cost,
                "total_cost_m": plan.total_cost,
            },
        }
        if paper is not None:
            pre_pts = [points[p] for p, _ in paper[0]]
            suf_pts = [points[p] for p, _ in paper[1]]
            path = [start] + pre_pts + [suf_pts[0]]
            loop = suf_pts + [suf_pts[0]]
            pre = sum(math.dist(u, v) for u, v in itertools.pairwise(path))  # [m]
            suf = sum(math.dist(u, v) for u, v in itertools.pairwise(loop))  # [m]
            record["paper"] = {
                "prefix": [p for p, _ in paper[0]],
                "suffix": [p for p, _ in paper[1]],
                "prefix_cost_m": pre,
                "suffix_cost_m": suf,
                "total_cost_m": pre + scenario.gains.beta * suf,
            }
        rows.append(record)
    return rows


def _lasso(prefix: list[str], suffix: list[str]) -> str:
    return " ".join(prefix) + (" " if prefix else "") + "(" + " ".join(suffix) + ")^w"


def run(ctx) -> dict:
    point_counts = [4, 20] if ctx.quick else [4, 10, 25, 50, 100, 150, 200]
    gf_sizes = range(1, 5) if ctx.quick else range(1, 13)
    patrol_sizes = range(2, 5) if ctx.quick else range(2, 11)
    size_points = 20 if ctx.quick else 100
    vs_points, vs_size = [], []

    ctx.log("plan time vs number of points (k = 10 propositions)")
    lines = []
    for family in FAMILIES:
        for n in point_counts:
            rec = measure(family, 10, n)
            vs_points.append(rec)
            lines.append(_row(rec, f"{family} 10"))
    ctx.out("-- plan time vs number of points (10 propositions) --")
    ctx.out(table(HEADERS, lines))

    ctx.log(f"plan time vs formula size ({size_points} points)")
    lines = []
    for family, sizes in (("GF-conjunction", gf_sizes), ("patrol", patrol_sizes)):
        for k in sizes:
            rec = measure(family, k, size_points)
            vs_size.append(rec)
            lines.append(_row(rec, f"{family} {k}"))
    ctx.out(f"-- plan time vs formula size ({size_points} points) --")
    ctx.out(table(HEADERS, lines))

    paper = paper_comparison()
    lines = []
    for rec in paper:
        ours = rec["ours"]
        lines.append(
            [
                rec["id"],
                _lasso(ours["prefix"], ours["suffix"]),
                f"{ours['prefix_cost_m']:.3f}",
                f"{ours['suffix_cost_m']:.3f}",
                f"{ours['total_cost_m']:.3f}",
            ]
        )
        if "paper" in rec:
            p = rec["paper"]
            lines.append(
                [
                    "  paper",
                    _lasso(p["prefix"], p["suffix"]),
                    f"{p['prefix_cost_m']:.3f}",
                    f"{p['suffix_cost_m']:.3f}",
                    f"{p['total_cost_m']:.3f}",
                ]
            )
    ctx.out("-- paper scenario: our plans vs the published plans (section IV) --")
    ctx.out(table(["agent", "plan", "prefix m", "suffix m", "total m"], lines))
    return {"vs_points": vs_points, "vs_formula_size": vs_size, "paper": paper}
