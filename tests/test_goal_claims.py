"""The simulator's check of a goal event against the physics (`TeamStepper.claim_problem`, through
`TeamSession.offer_event`): an in-process run's own events pass; the same events changed to name
another point, an agent outside the team or not the turn's, or a point the agent was not at are
rejected claims, counted and kept out of the record. Expected distances come from the run's trajectory and the
scenario's points, not from the check."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from ltl_coord_core.scenario import load_scenario
from ltl_coord_core.sim.inprocess import InProcessTeam

FAST_EVENTS = Path(__file__).resolve().parent / "data" / "fast_events.yaml"


@pytest.fixture(scope="module")
def team():
    team = InProcessTeam(load_scenario(FAST_EVENTS), 2.0)
    events = []
    while team.running:
        events += [(e, team.sim.event_steps[e.turn]) for e in team.step()]
    assert len(events) >= 2, events
    return team, events


def test_the_runs_own_events_pass(team):
    t, events = team
    assert all(t.sim.claim_problem(e, k) is None for e, k in events)
    assert t.session.rejected_claims == 0


def test_a_point_the_agent_was_not_at_is_rejected_with_its_distance(team):
    t, events = team
    event, k = events[0]
    other = next(name for name in t.sim.scenario.points if name != event.point)
    c = t.sim.scenario.points[other]
    x = t.sim.rec_x[k - t.sim._base, t.sim.row[event.agent]]
    distance = math.dist([float(v) for v in x], [float(v) for v in c])
    radius = t.sim.scenario.agent(event.agent).radius
    assert distance >= radius  # the points of the fast-events team are farther apart than r_i
    problem = t.sim.claim_problem(dataclasses.replace(event, point=other), k)
    assert problem == (
        f"agent {event.agent} was {distance:.3f} m from {other} at step {k} (its radius {radius:g} m)"
    )


def test_an_unknown_point_and_an_unknown_agent_are_rejected(team):
    t, events = team
    event, k = events[0]
    assert t.sim.claim_problem(dataclasses.replace(event, point="nowhere"), k) == (
        "names 'nowhere', no point of interest of the scenario"
    )
    assert t.sim.claim_problem(dataclasses.replace(event, agent=99), k) == "agent 99 is not in the team"


def test_a_rejected_claim_is_counted_and_kept_out_of_the_record(team):
    t, events = team
    event, k = events[-1]
    turn = max(t.sim.events) + 1
    forged = dataclasses.replace(event, turn=turn, point="nowhere")
    before = t.session.rejected_claims
    assert t.session.offer_event(forged, k) is False
    assert t.session.rejected_claims == before + 1
    assert turn not in t.sim.events and turn not in t.session.events


def test_a_claim_by_an_agent_whose_turn_it_is_not_is_rejected(team):
    """Turn t belongs to the agent of priority (t mod N) + 1 (the scenario's priorities, Algorithm
    1); the same event under another team member's id is refused even where that agent stands."""
    t, events = team
    event, k = events[0]
    n = len(t.sim.scenario.agents)
    owner = next(a for a in t.sim.scenario.agents if a.priority == event.turn % n + 1)
    assert owner.id == event.agent
    other = next(a for a in t.sim.scenario.agents if a.id != event.agent)
    assert t.sim.claim_problem(dataclasses.replace(event, agent=other.id), k) == (
        f"turn {event.turn} is the priority-{owner.priority} agent's, not agent {other.id}'s"
    )
