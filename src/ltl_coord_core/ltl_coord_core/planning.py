"""Plan one agent or the whole team from a scenario (paper, section III-A): the agent's task
formula, labels, services and start, translated and planned by `ltl_coord_core.ltl.planner`.

The one place the agent node, the in-process run and `ltl-coord plan` build a plan from a scenario.
Errors are the planner's (`LtlSyntaxError`, `UnknownPropositionError`, `PlanInputError`,
`NoPlanError`, `TranslationLimitError`) plus `ValueError` for an agent id that is not in the scenario.
"""

from __future__ import annotations

from ltl_coord_core.ltl.budget import Budget
from ltl_coord_core.ltl.planner import Plan, plan_for_formula
from ltl_coord_core.scenario import AgentSpec, Scenario


def scenario_points(scenario: Scenario) -> dict[str, tuple[float, float, float]]:
    """The points of interest as plain float triples [m]."""
    return {name: (float(p[0]), float(p[1]), float(p[2])) for name, p in scenario.points.items()}


def agent_spec(scenario: Scenario, agent_id: int) -> AgentSpec:
    """The scenario's agent `agent_id` (ValueError naming the ids there are)."""
    spec = next((a for a in scenario.agents if a.id == agent_id), None)
    if spec is None:
        known = ", ".join(str(a.id) for a in scenario.agents)
        where = f" {scenario.path}" if scenario.path is not None else ""
        raise ValueError(f"agent id {agent_id} is not in the scenario{where} (ids: {known})")
    return spec


def plan_agent(
    scenario: Scenario, agent_id: int, beta: float | None = None, budget: Budget | None = None
) -> Plan:
    """Agent `agent_id`'s cheapest prefix-suffix plan; `beta` defaults to the scenario's gains.beta;
    the translation stays within `budget` (default `Budget()`, else `TranslationLimitError`)."""
    spec = agent_spec(scenario, agent_id)
    start = (
        float(spec.initial_position[0]),
        float(spec.initial_position[1]),
        float(spec.initial_position[2]),
    )
    return plan_for_formula(
        spec.formula,
        scenario_points(scenario),
        spec.labels,
        start,
        beta=scenario.gains.beta if beta is None else beta,
        services=spec.services,
        agent_id=spec.id,
        budget=budget,
    )


def plan_team(scenario: Scenario, beta: float | None = None, budget: Budget | None = None) -> dict[int, Plan]:
    """Every agent's plan, by agent id (each from its own formula, labels and start, within `budget`)."""
    return {a.id: plan_agent(scenario, a.id, beta, budget) for a in scenario.agents}
