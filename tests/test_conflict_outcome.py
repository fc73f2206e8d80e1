"""One planted event conflict through both backends: the outcome is reported the same way.

The plant: right after the team's first goal event (turn 0), a second, different copy of it (same
turn, step, agent and plan index; another point) reaches every agent. An agent that holds turn 0
already must reject the other copy (`AgentCore.offer_event`); the run stops with a
`hybrid_conflict` violation naming that agent and the event's agent, at the event's time t_k,
value = the turn. In-process the copy is relayed at once to every agent (`InProcessTeam.relay`);
over ROS a helper node holding the team key (a team member: an outsider's copy is refused for
its tag) publishes it on `/events` when it sees turn 0, and the agents report the
conflict in AgentStatus (`event_conflicts`, `conflict_*`). Expected, from the plant alone: every
violation is (hybrid_conflict, t of turn 0, (some agent, the emitter), 0.0); ok is False; the exit
code is 1; the summaries have the same keys; the other copy names no point of interest, so the
simulator keeps the real one in the record, whichever reached it first.
"""

from __future__ import annotations

import dataclasses
import threading
from pathlib import Path

import pytest

from ltl_coord_cli.launch.options import RunOptions
from ltl_coord_cli.launch.orchestrate import run_distributed
from ltl_coord_core.auth import tags
from ltl_coord_core.auth.keyfile import TeamKey, write_key_file
from ltl_coord_core.auth.tags import MessageAuth
from ltl_coord_core.control.hybrid import GoalEvent
from ltl_coord_core.exit_codes import ExitCode
from ltl_coord_core.scenario import load_scenario
from ltl_coord_core.sim import rundir
from ltl_coord_core.sim.inprocess import InProcessTeam, RunResult, result_of
from node_thread import NodeThread

ROOT = Path(__file__).resolve().parent.parent
FAST = ROOT / "tests" / "data" / "fast_events.yaml"
DURATION = 3.0  # [s] sim: the fast-events team's turn 0 comes within the first second
# [s] sim, the ROS run: it stops at the conflict, so this only has to outlast the forger's
# discovery of the team (a loaded host may take several seconds of wall time for it)
ROS_DURATION = 120.0


def _forged_point(point: str) -> str:
    return point + "_other"


def _violations(summary: dict) -> set[tuple]:
    return {(v["kind"], v["time"], tuple(v["agents"]), v["value"]) for v in summary["hybrid_violations"]}


def _planted_inprocess(out: Path) -> tuple[RunResult, GoalEvent]:
    team = InProcessTeam(load_scenario(FAST), DURATION)
    first: GoalEvent | None = None
    while team.running:
        for event in team.step():
            if event.turn == 0:
                first = event
                team.relay(
                    dataclasses.replace(event, point=_forged_point(event.point)), team.sim.event_steps[0]
                )
    assert first is not None, "no goal event in the run"
    return result_of(team, out), first


class Forger(NodeThread):
    """A node that publishes, once, a different copy of the first GoalReached it sees on /events,
    signed with the team key."""

    def __init__(self, key: TeamKey) -> None:
        super().__init__("forger")
        self.auth = MessageAuth(key)
        self.sent = threading.Event()

    def build(self, node) -> None:
        from rclpy.serialization import serialize_message

        from ltl_coord_msgs.msg import GoalReached
        from ltl_coord_ros import qos

        pub = node.create_publisher(GoalReached, qos.EVENTS_TOPIC, qos.EVENTS)

        def on_event(m: GoalReached) -> None:
            if m.turn == 0 and not self.sent.is_set():
                m.point = _forged_point(m.point)
                pub.publish(self.auth.sign(tags.EVENT, serialize_message(m)))
                self.sent.set()

        node.create_subscription(GoalReached, qos.EVENTS_TOPIC, on_event, qos.EVENTS)


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory):
    base = tmp_path_factory.mktemp("conflict")
    inproc, first = _planted_inprocess(base / "inprocess")
    key = TeamKey.new()
    write_key_file(base / "team.key", key)
    forger = Forger(key)
    forger.start()
    assert forger.ready.wait(30.0)
    scenario = load_scenario(FAST)
    options = RunOptions(
        scenario=FAST,
        agent_ids=tuple(a.id for a in scenario.agents),
        out_dir=base / "ros",
        duration=ROS_DURATION,
        mode="lockstep",
        progress=False,
        team_key_file=base / "team.key",
    )
    try:
        outcome = run_distributed(options)
    finally:
        forger.stop.set()
        forger.join(30.0)
    assert forger.sent.is_set(), "the forger saw no goal event"
    return inproc, first, outcome, rundir.read_summary(base / "ros")


pytestmark = pytest.mark.integration


def test_inprocess_reports_the_planted_conflict(outcomes):
    inproc, first, _, _ = outcomes
    ids = [a.id for a in load_scenario(FAST).agents]
    # every agent holds turn 0 when the other copy arrives: each reports it
    expected = {("hybrid_conflict", first.time, (a, first.agent), 0.0) for a in ids}
    assert _violations(inproc.summary) == expected
    assert not inproc.ok and inproc.exit_code == ExitCode.VIOLATION
    assert "could not apply the event of turn 0" in inproc.summary["stop_reason"]
    assert inproc.summary["event_conflicts"] == len(ids)
    # the other copy names no point of interest: the simulator keeps it out of the record
    assert inproc.summary["rejected_claims"] == 1
    assert inproc.summary["goal_times"][0]["point"] == first.point


def test_ros_lockstep_reports_it_the_same_way(outcomes):
    inproc, _, outcome, ros = outcomes
    assert outcome.exit_code == ExitCode.VIOLATION and not outcome.cause, outcome
    assert ros["ok"] is False and ros["backend"] == "ros"
    found = _violations(ros)
    # the agents' reports arrive in any order and the run stops at the first: a non-empty subset
    assert found and found <= _violations(inproc.summary), (found, _violations(inproc.summary))
    assert ros["event_conflicts"] >= 1
    reason = ros["stop_reason"]
    assert reason.startswith("agent ") and "could not apply the event of turn 0" in reason
    assert set(ros) == set(inproc.summary)
    # whichever copy reached the simulator first, the record holds the real one
    assert ros["goal_times"][0] == inproc.summary["goal_times"][0]
    assert ros["rejected_claims"] in (0, 1)
