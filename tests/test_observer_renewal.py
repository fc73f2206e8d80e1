"""The orchestrator's wait for the team's nodes when the observer's discovery looks stuck.

On a scripted clock and graph: a graph that stopped growing with nodes missing asks for the start
anyway once the start service is matched (the simulator checks every agent itself), and renews the
observer while it is not; a graph still growing is waited for; the waits double after a renewal.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import pairwise

import pytest

from ltl_coord_cli.launch import orchestrate
from ltl_coord_cli.launch.orchestrate import ObserverRenewal, wait_for_nodes
from ltl_coord_core import stuck_discovery

POLL = orchestrate.STARTUP_POLL  # [s] each spin advances the scripted clock by this


@dataclass
class Clock:
    now: float = 1000.0  # [s]

    def monotonic(self) -> float:
        return self.now


@dataclass
class Graph:
    """The observer's side: the nodes missing at each clock time, the start service's state."""

    clock: Clock
    missing_at: list[tuple[float, set[tuple[str, str]]]]  # (from [s], missing) in time order
    service_ready: bool = False

    def missing_nodes(self, expected: set[tuple[str, str]]) -> set[tuple[str, str]]:
        current: set[tuple[str, str]] = set()
        for since, missing in self.missing_at:
            if self.clock.now >= since:
                current = missing
        return set(current)

    def start_service_ready(self) -> bool:
        return self.service_ready


class Team:
    def first_dead(self) -> None:
        return None


@dataclass
class Said:
    renewed: list[tuple[float, str]] = field(default_factory=list)
    noted: list[tuple[float, str]] = field(default_factory=list)


def _wait(monkeypatch, graph: Graph, deadline: float, agents: int = 5) -> tuple[str, Said, ObserverRenewal]:
    monkeypatch.setattr(orchestrate, "time", graph.clock)
    said = Said()
    renewal = ObserverRenewal.for_team(
        lambda why: said.renewed.append((graph.clock.now, why)),
        lambda why: said.noted.append((graph.clock.now, why)),
        agents,
    )

    def spin(seconds: float) -> None:
        graph.clock.now += seconds

    expected = {("agent", f"/agent_{a}") for a in range(1, agents + 1)} | {("simulator", "/")}
    why = wait_for_nodes(graph, Team(), expected, graph.clock.now + deadline, spin, renewal)  # type: ignore[arg-type]
    return why, said, renewal


def test_a_graph_that_stopped_growing_asks_for_the_start_once_the_service_is_matched(monkeypatch):
    clock = Clock()
    t0 = clock.now
    graph = Graph(clock, [(t0, {("agent", "/agent_3"), ("agent", "/agent_5")})], service_ready=True)
    why, said, renewal = _wait(monkeypatch, graph, deadline=100.0)
    assert why == "" and not said.renewed and renewal.graph_given_up
    # the missing set is the same from the first look: the wait is FIRST_WAIT from the second
    assert len(said.noted) == 1
    at, text = said.noted[0]
    assert stuck_discovery.FIRST_WAIT <= at - t0 <= stuck_discovery.FIRST_WAIT + 3 * POLL
    assert text.startswith("/agent_3/agent, /agent_5/agent not in the observer's graph")
    # given up once: the next wait (stage 8's) returns at once while the service is matched
    again = wait_for_nodes(graph, Team(), {("agent", "/agent_3")}, clock.now + 1.0, lambda s: None, renewal)  # type: ignore[arg-type]
    assert again == ""


def test_a_graph_that_stopped_growing_without_the_service_renews_the_observer_twice_as_late_each_time(
    monkeypatch,
):
    clock = Clock()
    t0 = clock.now
    graph = Graph(clock, [(t0, {("agent", "/agent_3")})], service_ready=False)
    why, said, _ = _wait(monkeypatch, graph, deadline=100.0)
    assert why == "nodes not discovered: /agent_3/agent" and not said.noted
    first = stuck_discovery.FIRST_WAIT
    # renewals after first, then 2 first and 4 first more (each counted from a look after the
    # last; a few polls of the scripted clock later at most): 10, 30, 70 s of the 100
    times = [t0] + [at for at, _ in said.renewed]
    gaps = [b - a for a, b in pairwise(times)]
    assert len(gaps) == 3, times
    for gap, wait in zip(gaps, (first, 2 * first, 4 * first)):
        assert wait <= gap <= wait + 3 * POLL, gaps
    assert all("/agent_3/agent not in its graph" in why for _, why in said.renewed)


def test_a_graph_still_growing_is_waited_for(monkeypatch):
    clock = Clock()
    t0 = clock.now
    names = [("agent", f"/agent_{a}") for a in range(1, 6)]
    # one node more every 8 s (less than the wait), the whole graph after 40 s
    steps = [(t0 + 8.0 * k, set(names[k:])) for k in range(6)]
    graph = Graph(clock, steps, service_ready=True)
    why, said, renewal = _wait(monkeypatch, graph, deadline=100.0)
    assert why == "" and not said.noted and not said.renewed and not renewal.graph_given_up
    assert clock.now - t0 >= 40.0


def test_the_graph_wait_grows_with_the_team():
    renewal = ObserverRenewal.for_team(lambda why: None, lambda why: None, 50)
    assert renewal.graph.wait == pytest.approx(stuck_discovery.PER_PARTICIPANT * 52)
    small = ObserverRenewal.for_team(lambda why: None, lambda why: None, 5)
    assert small.graph.wait == stuck_discovery.FIRST_WAIT
