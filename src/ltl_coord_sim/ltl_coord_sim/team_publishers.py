"""The simulator's publishers and what it publishes: per step one Observation per agent it is for
(every agent in lockstep; realtime, the agents whose requested sample time came; the only
per-step output); at the observer rate (`observer_period` of sim time) and at every goal
event, off the critical path and best-effort, `/clock`, every agent's AgentState, `/team/poses`,
`/monitor` and `/team/markers`; restores and re-published events on a resume. Observations,
restores and events are signed with the team key (`ltl_coord_ros.team_auth`)."""

from __future__ import annotations

from typing import Any

from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import Point, PoseArray, Vector3
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from visualization_msgs.msg import MarkerArray

from ltl_coord_core.auth import tags
from ltl_coord_core.scenario import Scenario
from ltl_coord_core.sim.stepper import Sensed
from ltl_coord_core.sim.team_session import Resume, TeamSession
from ltl_coord_msgs.msg import AgentState, GoalReached, MonitorStatus, Observation
from ltl_coord_msgs.msg import Restore as RestoreMsg
from ltl_coord_ros import cdr_wire, conversions, qos
from ltl_coord_ros.stamps import set_stamp_ns, stamp_of_ns
from ltl_coord_ros.team_auth import TeamAuth
from ltl_coord_sim import observers


class TeamPublishers:
    def __init__(
        self, node: Node, session: TeamSession, scenario: Scenario, observer_period_ns: int, auth: TeamAuth
    ) -> None:
        self.node = node
        self.auth = auth
        self.session = session
        self.scenario = scenario
        self.observer_period_ns = observer_period_ns  # [ns] sim between observer messages (0: none)
        self.next_observer_ns = 0  # [ns] sim: the observers are due at the first step at or after it
        self.events_observed = 0  # goal events received when the observers were last published
        sim = session.sim
        self.clock_msg = ClockMsg()
        self.observation_msgs = [
            Observation(agent_id=a, radius=float(sim.radii[r]), sensing_radius=float(sim.d_con[r]))
            for r, a in enumerate(sim.ids)
        ]
        for m in self.observation_msgs:
            m.header.frame_id = conversions.WORLD
        observation_qos = qos.per_step(session.config.mode)[0]
        self.observation = [
            self._pub(Observation, qos.agent_topic(a, qos.OBSERVATION_TOPIC), observation_qos)
            for a in sim.ids
        ]
        self.restore = [
            self._pub(RestoreMsg, qos.agent_topic(a, qos.RESTORE_TOPIC), qos.RESUME) for a in sim.ids
        ]
        self.events: Any = None  # created at the first re-publication of events
        self.clock = self._pub(ClockMsg, qos.CLOCK_TOPIC, qos.CLOCK)
        self.state = [
            self._pub(AgentState, qos.agent_topic(a, qos.STATE_TOPIC), qos.OBSERVER) for a in sim.ids
        ]
        self.poses = self._pub(PoseArray, qos.POSES_TOPIC, qos.OBSERVER)
        self.markers = self._pub(MarkerArray, qos.MARKERS_TOPIC, qos.OBSERVER)
        self.monitor = self._pub(MonitorStatus, qos.MONITOR_TOPIC, qos.OBSERVER)

    def _pub(self, msg_type: Any, topic: str, profile: Any) -> Any:
        return self.node.create_publisher(msg_type, topic, profile, event_callbacks=qos.NO_PUB_EVENTS)

    def step(self) -> None:
        """The current step: the Observation of every agent it is for (`TeamSession.due`: every
        agent in lockstep; realtime, the agents whose sample time came), then (when due) the
        observers' messages."""
        sim = self.session.sim
        # t_k from the stepper's integer ns (the adaptive hold: t_k = k T only on the regular grid)
        stamp = stamp_of_ns(sim.t_ns)
        x, v = sim.state[0].tolist(), sim.state[1].tolist()
        due = self.session.due
        if len(due) == sim.n:
            for r, s in enumerate(sim.sensed_all()):
                self.send_observation(r, x[r], v[r], s, stamp)
        else:
            for r in due:
                self.send_observation(r, x[r], v[r], sim.sensed(r), stamp)
        if self.observer_period_ns and (
            sim.t_ns >= self.next_observer_ns or len(sim.events) != self.events_observed or sim.finished
        ):
            self.publish_observers(stamp, x, v)

    def publish_observers(self, stamp: TimeMsg, x: list[list[float]], v: list[list[float]]) -> None:
        """/clock, every agent's AgentState, /team/poses, /monitor and (when someone listens)
        /team/markers of the current step; the next are due one observer period later."""
        sim = self.session.sim
        period = self.observer_period_ns
        self.next_observer_ns = (sim.t_ns // period + 1) * period
        self.events_observed = len(sim.events)
        set_stamp_ns(self.clock_msg.clock, sim.t_ns)
        self.clock.publish(self.clock_msg)
        turns = self.session.turns_completed
        for r, aid in enumerate(sim.ids):
            self.state[r].publish(
                cdr_wire.encode_agent_state(
                    stamp.sec, stamp.nanosec, b"world", aid, sim.k, x[r], v[r], float(sim.radii[r]), turns
                )
            )
        self.poses.publish(observers.poses(sim, stamp))
        self.monitor.publish(observers.monitor_status(self.session, stamp))
        if self.markers.get_subscription_count():
            self.markers.publish(observers.markers(sim, self.scenario, self.session.held.modes, stamp))

    def send_observation(self, r: int, x: list[float], v: list[float], s: Sensed, stamp: TimeMsg) -> None:
        """Row r's Observation of the current step: serialized straight from the numbers
        (`cdr_wire`) or, with LTL_COORD_MESSAGES=objects, through the reused message object."""
        sim = self.session.sim
        k, aid, turns = sim.k, sim.ids[r], self.session.turns_completed
        if cdr_wire.SERIALIZED_IO:
            self.auth.publish_bytes(
                tags.OBSERVATION,
                self.observation[r],
                cdr_wire.encode_observation(
                    stamp.sec,
                    stamp.nanosec,
                    b"world",
                    aid,
                    k,
                    x,
                    v,
                    float(sim.radii[r]),
                    float(sim.d_con[r]),
                    turns,
                    s.ids,
                    s.positions.ravel().tolist(),
                    s.velocities.ravel().tolist(),
                    s.radii.tolist(),
                    s.d_con.tolist(),
                ),
            )
            return
        m = self.observation_msgs[r]
        m.step, m.turns_completed, m.header.stamp = k, turns, stamp
        m.position.x, m.position.y, m.position.z = x
        m.velocity.x, m.velocity.y, m.velocity.z = v
        m.neighbor_ids = s.ids
        m.neighbor_positions = [Point(x=q[0], y=q[1], z=q[2]) for q in s.positions.tolist()]
        m.neighbor_velocities = [Vector3(x=q[0], y=q[1], z=q[2]) for q in s.velocities.tolist()]
        m.neighbor_radii, m.neighbor_sensing_radii = s.radii.tolist(), s.d_con.tolist()
        self.auth.publish(tags.OBSERVATION, self.observation[r], m)

    def resume(self, r: int, answer: Resume, request_id: int) -> None:
        """The answer to row r's resume request `request_id`: events again, the Restore (carrying
        the request's id), the step's observation again."""
        if answer.events:
            if self.events is None:
                self.events = self._pub(GoalReached, qos.EVENTS_TOPIC, qos.EVENTS)
            for step, event in answer.events:
                self.auth.publish(
                    tags.EVENT, self.events, conversions.goal_reached(event, step, event.position)
                )
        restore = conversions.restore_msg(answer.restore)
        restore.request_id = request_id
        self.auth.publish(tags.RESTORE, self.restore[r], restore)
        if answer.resend_state:
            sim = self.session.sim
            self.send_observation(
                r, sim.state[0][r].tolist(), sim.state[1][r].tolist(), sim.sensed(r), stamp_of_ns(sim.t_ns)
            )
