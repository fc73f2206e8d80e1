"""The simulator's publishers and what it publishes at each step: `/clock`, every agent's state
and sensing, the observers' topics, restores and re-published events."""

from __future__ import annotations

from typing import Any

from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import Point, PoseArray
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from visualization_msgs.msg import MarkerArray

from ltl_coord_core.scenario import Scenario
from ltl_coord_core.sim.stepper import Sensed
from ltl_coord_core.sim.team_session import Resume, TeamSession
from ltl_coord_msgs.msg import AgentState, GoalReached, MonitorStatus, SensedNeighbors
from ltl_coord_msgs.msg import Restore as RestoreMsg
from ltl_coord_ros import cdr_wire, conversions, qos
from ltl_coord_ros.stamps import set_stamp_ns, stamp_of_ns
from ltl_coord_sim import observers

# Control steps between two /clock messages: every node with use_sim_time pays a callback per
# /clock message, and no node keys anything on the clock (messages carry their step).
CLOCK_EVERY = 10


class TeamPublishers:
    def __init__(self, node: Node, session: TeamSession, scenario: Scenario, observer_every: int) -> None:
        self.node = node
        self.session = session
        self.scenario = scenario
        self.observer_every = observer_every  # control steps between observer messages (0: none)
        sim = session.sim
        self.clock_msg = ClockMsg()
        self.clock_step = -CLOCK_EVERY  # step of the last /clock message
        self.state_msgs = [AgentState(agent_id=a, radius=float(sim.radii[r])) for r, a in enumerate(sim.ids)]
        self.sensing_msgs = [
            SensedNeighbors(agent_id=a, sensing_radius=float(sim.d_con[r])) for r, a in enumerate(sim.ids)
        ]
        for m in self.state_msgs + self.sensing_msgs:
            m.header.frame_id = conversions.WORLD
        self.clock = self._pub(ClockMsg, qos.CLOCK_TOPIC, qos.CLOCK)
        self.state = [self._pub(AgentState, qos.agent_topic(a, qos.STATE_TOPIC), qos.STATE) for a in sim.ids]
        self.sensing = [
            self._pub(SensedNeighbors, qos.agent_topic(a, qos.SENSING_TOPIC), qos.STATE) for a in sim.ids
        ]
        self.restore = [
            self._pub(RestoreMsg, qos.agent_topic(a, qos.RESTORE_TOPIC), qos.COMMAND) for a in sim.ids
        ]
        self.events: Any = None  # created at the first re-publication of events
        self.poses = self._pub(PoseArray, qos.POSES_TOPIC, qos.OBSERVER)
        self.markers = self._pub(MarkerArray, qos.MARKERS_TOPIC, qos.OBSERVER)
        self.monitor = self._pub(MonitorStatus, qos.MONITOR_TOPIC, qos.OBSERVER)

    def _pub(self, msg_type: Any, topic: str, profile: Any) -> Any:
        return self.node.create_publisher(msg_type, topic, profile, event_callbacks=qos.NO_PUB_EVENTS)

    def step(self) -> None:
        """The current step: /clock (every CLOCK_EVERY steps), every agent's state and sensing,
        the observers' messages (every `observer_every` steps)."""
        sim = self.session.sim
        # t_k from the stepper's integer ns (the adaptive hold: t_k = k T only on the regular grid)
        stamp = stamp_of_ns(sim.t_ns)
        if sim.k - self.clock_step >= CLOCK_EVERY or sim.finished:  # realtime batches skip steps
            self.clock_step = sim.k
            set_stamp_ns(self.clock_msg.clock, sim.t_ns)
            self.clock.publish(self.clock_msg)
        x, v = sim.state[0].tolist(), sim.state[1].tolist()
        for r, s in enumerate(sim.sensed_all()):
            self.send_state(r, x[r], v[r], s, stamp)
        if self.observer_every and (sim.k % self.observer_every == 0 or sim.finished):
            self.poses.publish(observers.poses(sim, stamp))
            self.monitor.publish(observers.monitor_status(self.session, stamp))
            if self.markers.get_subscription_count():
                self.markers.publish(observers.markers(sim, self.scenario, self.session.held.modes, stamp))

    def send_state(self, r: int, x: list[float], v: list[float], s: Sensed, stamp: TimeMsg) -> None:
        """Row r's AgentState and SensedNeighbors of the current step: serialized straight from the
        numbers (`cdr_wire`) or, with LTL_COORD_MESSAGES=objects, through the reused message objects."""
        sim = self.session.sim
        k, aid, turns = sim.k, sim.ids[r], self.session.turns_completed
        if cdr_wire.SERIALIZED_IO:
            self.state[r].publish(
                cdr_wire.encode_agent_state(
                    stamp.sec, stamp.nanosec, b"world", aid, k, x, v, float(sim.radii[r]), turns
                )
            )
            self.sensing[r].publish(
                cdr_wire.encode_sensed_neighbors(
                    stamp.sec,
                    stamp.nanosec,
                    b"world",
                    aid,
                    k,
                    float(sim.d_con[r]),
                    s.ids,
                    s.positions.ravel().tolist(),
                    s.radii.tolist(),
                    s.d_con.tolist(),
                )
            )
            return
        m = self.state_msgs[r]
        m.step, m.turns_completed, m.header.stamp = k, turns, stamp
        m.position.x, m.position.y, m.position.z = x
        m.velocity.x, m.velocity.y, m.velocity.z = v
        self.state[r].publish(m)
        sm = self.sensing_msgs[r]
        sm.step, sm.header.stamp, sm.neighbor_ids = k, stamp, s.ids
        sm.positions = [Point(x=q[0], y=q[1], z=q[2]) for q in s.positions.tolist()]
        sm.radii, sm.sensing_radii = s.radii.tolist(), s.d_con.tolist()
        self.sensing[r].publish(sm)

    def resume(self, r: int, answer: Resume) -> None:
        """The answer to row r's resume request: events again, the Restore, the step's state again."""
        if answer.events:
            if self.events is None:
                self.events = self._pub(GoalReached, qos.EVENTS_TOPIC, qos.EVENTS)
            for step, event in answer.events:
                self.events.publish(conversions.goal_reached(event, step, event.position))
        self.restore[r].publish(conversions.restore_msg(answer.restore))
        if answer.resend_state:
            sim = self.session.sim
            self.send_state(
                r, sim.state[0][r].tolist(), sim.state[1][r].tolist(), sim.sensed(r), stamp_of_ns(sim.t_ns)
            )
