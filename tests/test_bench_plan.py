"""Section `plan` of `ltl-coord bench ltl`: instances, records, paper."""

from __future__ import annotations

import math

from ltl_coord_cli.bench import ltl as bench_ltl
from ltl_coord_cli.bench import ltl_plan
from ltl_coord_core.ltl.parser import parse_ltl
from ltl_coord_core.ltl.semantics import holds
from ltl_coord_core.ltl.syntax import atoms


def test_section_is_registered():
    assert "plan" in bench_ltl.SECTIONS


def test_instance_offers_every_proposition():
    for n, k in ((4, 10), (10, 10), (50, 10), (3, 2)):
        points, labels, start = ltl_plan.instance(n, k)
        assert len(points) == n and start == (0.0, 0.0, 0.0)
        offered = frozenset().union(*labels.values())
        assert offered == {f"p{j}" for j in range(k)}
        assert all(abs(c) <= 50.0 for p in points.values() for c in p)


def test_family_formulas_parse_with_k_propositions():
    for family, make in ltl_plan.FAMILIES.items():
        for k in (1, 3, 10):
            assert atoms(parse_ltl(make(k))) == {f"p{j}" for j in range(k)}, family


def test_measure_record():
    rec = ltl_plan.measure("GF-conjunction", 3, 6)
    assert rec["status"] == "ok"
    assert rec["states"] == 1 and rec["acc"] == 3
    assert rec["plan_ms"] >= 0 and rec["suffix_steps"] >= 3  # three services at distinct points
    assert rec["prefix_steps"] + rec["suffix_steps"] >= 3


def test_paper_comparison_is_never_worse_than_the_paper():
    rows = ltl_plan.paper_comparison()
    assert [r["id"] for r in rows] == [1, 2, 3, 4, 5]
    for r in rows:
        assert r["ours"]["total_cost_m"] <= r["paper"]["total_cost_m"] + 1e-9
        # The paper's plan as recorded here satisfies the agent's task.
        i = r["id"]
        prefix, suffix = ltl_plan.PAPER_PLANS[i]
        word = ([frozenset({f"{s}{i}"}) for _, s in prefix], [frozenset({f"{s}{i}"}) for _, s in suffix])
        assert holds(parse_ltl(r["formula"]), *word)
        assert math.isfinite(r["paper"]["prefix_cost_m"])
