"""`ltl-coord plan`: each agent's cheapest prefix-suffix plan (paper section III-A).

    ltl-coord plan [SCENARIO] [--agent ID] [--json] [--beta B]

SCENARIO defaults to the paper's section IV scenario (`scenarios/paper.yaml`). For every agent (or
only agent ID) the task formula is translated into a Büchi automaton, multiplied with the points of
interest and the cheapest accepting lasso minimising prefix_cost + beta * suffix_cost [m] is
printed: the prefix once, then the suffix repeated forever; at each step the agent goes to the
point and provides the listed services. `--beta` overrides the scenario's `gains.beta`.

`--json` prints {"agents": [{"id", "formula", "prefix": [{"point", "position", "services"}],
"suffix": [...], "cost": {"prefix", "suffix", "total"}}]} (services sorted, positions [m]).
"""

from __future__ import annotations

import argparse
import json
import math

from ltl_coord_cli.commands.budget_args import add_budget_arguments, budget_from_args
from ltl_coord_cli.commands.scenario_arg import load_scenario_arg
from ltl_coord_cli.errors import CliError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plan",
        help="synthesize each agent's cheapest prefix-suffix plan from its LTL task",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "scenario", nargs="?", metavar="SCENARIO", help="scenario YAML file (default: scenarios/paper.yaml)"
    )
    p.add_argument("--agent", type=int, metavar="ID", help="plan only for the agent with this id")
    p.add_argument("--json", action="store_true", help="print the plans as one JSON object")
    p.add_argument(
        "--beta",
        type=float,
        metavar="B",
        help="weight of the suffix cost (default: the scenario's gains.beta)",
    )
    add_budget_arguments(p)
    p.set_defaults(func=run)


def _plan_agent(scenario, agent_id: int, beta: float, budget):
    from ltl_coord_core.ltl.errors import LtlSyntaxError
    from ltl_coord_core.ltl.planner import NoPlanError, PlanInputError
    from ltl_coord_core.ltl.translate import TranslationLimitError
    from ltl_coord_core.planning import plan_agent

    try:
        return plan_agent(scenario, agent_id, beta, budget)
    except LtlSyntaxError as exc:
        raise CliError(f"agent {agent_id}: bad task formula: {exc}") from None
    except (NoPlanError, PlanInputError, TranslationLimitError) as exc:
        raise CliError(f"agent {agent_id}: {exc}") from None


def _step_json(step) -> dict:
    return {
        "point": step.point,
        "position": [float(v) for v in step.position],
        "services": sorted(step.services),
    }


def plan_record(agent_id: int, formula: str, plan) -> dict:
    """One agent's entry of the `--json` output."""
    return {
        "id": agent_id,
        "formula": formula,
        "prefix": [_step_json(s) for s in plan.prefix],
        "suffix": [_step_json(s) for s in plan.suffix],
        "cost": {"prefix": plan.prefix_cost, "suffix": plan.suffix_cost, "total": plan.total_cost},
    }


def _format_step(number: int, step) -> str:
    where = ", ".join(f"{v:g}" for v in step.position)
    services = ", ".join(sorted(step.services)) or "nothing"
    return f"{number:>3}. {step.point} [{where}] m  provide {services}"


def _human(agent_id: int, formula: str, plan, beta: float) -> str:
    lines = [f"agent {agent_id}: {formula}"]
    lines.append("  prefix (once):" + ("" if plan.prefix else " empty"))
    lines += ["    " + _format_step(k + 1, s) for k, s in enumerate(plan.prefix)]
    first = len(plan.prefix) + 1
    lines.append("  suffix (repeated forever):")
    lines += ["    " + _format_step(first + k, s) for k, s in enumerate(plan.suffix)]
    lines.append(f"    then step {first} again")
    lines.append(
        f"  cost: prefix {plan.prefix_cost:.3f} m + {beta:g} x suffix {plan.suffix_cost:.3f} m"
        f" = {plan.total_cost:.3f} m"
    )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    scenario = load_scenario_arg(args.scenario)
    beta = scenario.gains.beta if args.beta is None else args.beta
    if not (math.isfinite(beta) and beta >= 0):
        raise CliError(f"--beta must be a finite number >= 0, got {beta:g}")
    agents = list(scenario.agents)
    if args.agent is not None:
        agents = [a for a in agents if a.id == args.agent]
        if not agents:
            ids = ", ".join(str(a.id) for a in scenario.agents)
            raise CliError(f"no agent with id {args.agent} in the scenario (agent ids: {ids})")
    records, blocks = [], []
    for agent in agents:
        plan = _plan_agent(scenario, agent.id, beta, budget_from_args(args))
        records.append(plan_record(agent.id, agent.formula, plan))
        blocks.append(_human(agent.id, agent.formula, plan, beta))
    if args.json:
        print(json.dumps({"agents": records}))
    else:
        print("\n\n".join(blocks))
    return 0
