"""An outsider on the team's domain (a plain rclpy node in a thread, without the team key), for
the attack tests: forged goal events (transient-local before the run, and mid-run), calls of the
simulator's start service (before the team is ready, and while it is), forged commands and
observations at 100 Hz, replays of this run's own earlier commands and of messages
recorded in an earlier run. It also records the raw bytes it sees, for the next run's replays."""

from __future__ import annotations

import secrets
from collections import deque
from dataclasses import dataclass, field

from node_thread import NodeThread

FORGE_PERIOD = 0.01  # [s] wall: 100 Hz
START_PERIOD = 0.1  # [s] wall between two forged start calls
START_CALLS = 40  # forged start calls at most (from before the team is ready until into the run)
REPLAY_AGE = 20  # [messages]: a command replayed is at most this many commands old


@dataclass
class Recorded:
    """Raw bytes of genuine messages seen on the team's topics."""

    control: list[bytes] = field(default_factory=list)  # /agent_<id>/control
    events: list[bytes] = field(default_factory=list)  # /events
    observation: list[bytes] = field(default_factory=list)  # /agent_<id>/observation


@dataclass
class Sent:
    forged_events: int = 0
    forged_commands: int = 0
    forged_observations: int = 0
    forged_starts: int = 0
    replayed_own: int = 0
    replayed_earlier: int = 0


class Outsider(NodeThread):
    def __init__(self, target: int, attack: bool, earlier: Recorded | None = None) -> None:
        super().__init__("outsider")
        self.target = target  # the agent whose control and observation topics are attacked
        self.attack = attack  # False: only record
        self.earlier = earlier or Recorded()
        self.recorded = Recorded()
        self.sent = Sent()
        self.start_answers: list[tuple[bool, str]] = []  # (success, message) of each forged start
        # the simulator's reader of the attacked control topic is matched by the forging publisher
        # (what it sends from then on is delivered: the topic is reliable); the newest step seen
        self.control_matched = False
        self.attached = False  # the per-step endpoints exist (the run's /clock was seen)
        # writers matched by its readers of the target's control topic, of /events (which counts
        # this node's own events writer too) and of /clock, looked at every FORGE_PERIOD
        self.control_writers = 0
        self.event_writers = 0
        self.clock_writers = 0

    def build(self, node) -> None:
        from rosgraph_msgs.msg import Clock

        from ltl_coord_msgs.msg import ControlInput, GoalReached, Observation
        from ltl_coord_msgs.srv import Start
        from ltl_coord_ros import cdr_wire, qos

        control_topic = qos.agent_topic(self.target, qos.CONTROL_TOPIC)
        observation_topic = qos.agent_topic(self.target, qos.OBSERVATION_TOPIC)
        events_pub = node.create_publisher(GoalReached, qos.EVENTS_TOPIC, qos.EVENTS)
        recent: deque[bytes] = deque(maxlen=REPLAY_AGE)
        state = {"step": 0, "turn": -1, "started": False}
        pubs: dict[str, object] = {}

        if self.attack:  # before the run: kept in the transient-local history for the team
            for forged in (self._event(GoalReached, 0), self._event(GoalReached, 1)):
                events_pub.publish(forged)
                self.sent.forged_events += 1
            for raw in self.earlier.events[:3]:
                events_pub.publish(raw)
                self.sent.replayed_earlier += 1

        def on_control(raw: bytes) -> None:
            self.recorded.control.append(raw)
            recent.append(raw)
            state["step"] = cdr_wire.decode_control_input(raw).step

        def on_event(raw: bytes) -> None:
            self.recorded.events.append(raw)

        def on_event_typed(m: GoalReached) -> None:
            if self.attack and m.turn > state["turn"] and m.tag.any():  # a genuine one: forge the next
                state["turn"] = m.turn
                events_pub.publish(self._event(GoalReached, m.turn + 1))
                self.sent.forged_events += 1

        def on_observation(raw: bytes) -> None:
            if len(self.recorded.observation) < 200:
                self.recorded.observation.append(raw)

        def on_clock(_m: Clock) -> None:
            if state["started"]:
                return
            # the run is on: attach to its per-step topics now (before, an endpoint here would count
            # as the team's in the simulator's start-up matching)
            state["started"] = True
            pubs["control"] = node.create_publisher(ControlInput, control_topic, qos.COMMAND)
            pubs["observation"] = node.create_publisher(Observation, observation_topic, qos.OBSERVATION)
            node.create_subscription(
                Observation, observation_topic, on_observation, qos.OBSERVATION, raw=True
            )
            if self.attack:
                node.create_timer(FORGE_PERIOD, forge)
            self.attached = True

        tick = {"n": 0}

        def forge() -> None:
            tick["n"] += 1
            self.control_matched = pubs["control"].get_subscription_count() > 0  # type: ignore[attr-defined]
            # this run's own command of an older step than the newest the target sent: a replay
            if (
                self.control_matched
                and recent
                and cdr_wire.decode_control_input(recent[0]).step < state["step"]
            ):
                pubs["control"].publish(recent[0])  # type: ignore[attr-defined]
                self.sent.replayed_own += 1
            cmd = ControlInput(agent_id=self.target, step=state["step"] + 1, mode=ControlInput.MODE_ACTIVE)
            cmd.force.x = 50.0  # [N]
            if tick["n"] % 2:
                pubs["control"].publish(cmd)  # type: ignore[attr-defined]  # zero tag
            else:
                cmd.tag = list(secrets.token_bytes(32))  # a made-up tag
                pubs["control"].publish(cmd)  # type: ignore[attr-defined]
            self.sent.forged_commands += 1
            obs = Observation(agent_id=self.target, step=state["step"] + 1)
            obs.position.x = 100.0  # [m]
            pubs["observation"].publish(obs)  # type: ignore[attr-defined]
            self.sent.forged_observations += 1
            if self.earlier.control:
                pubs["control"].publish(self.earlier.control[tick["n"] % len(self.earlier.control)])  # type: ignore[attr-defined]
                self.sent.replayed_earlier += 1

        start_client = node.create_client(Start, qos.START_SERVICE)

        def on_start_answer(future) -> None:
            answer = future.result()
            self.start_answers.append((bool(answer.success), answer.message))

        def forge_start() -> None:
            if self.sent.forged_starts >= START_CALLS or not start_client.service_is_ready():
                return
            request = Start.Request()
            if self.sent.forged_starts % 2:
                request.tag = list(secrets.token_bytes(32))  # a made-up tag; else the zero tag
            start_client.call_async(request).add_done_callback(on_start_answer)
            self.sent.forged_starts += 1

        if self.attack:
            node.create_timer(START_PERIOD, forge_start)
        # the commands are read from before the run (the start-up matching counts the control topic's
        # publishers, not its readers): a short run is over before a reader made at its start matches
        control_sub = node.create_subscription(ControlInput, control_topic, on_control, qos.COMMAND, raw=True)
        events_sub = node.create_subscription(GoalReached, qos.EVENTS_TOPIC, on_event, qos.EVENTS, raw=True)
        node.create_subscription(GoalReached, qos.EVENTS_TOPIC, on_event_typed, qos.EVENTS)
        clock_sub = node.create_subscription(Clock, qos.CLOCK_TOPIC, on_clock, qos.CLOCK)

        def look() -> None:
            self.control_writers = control_sub.get_publisher_count()
            self.event_writers = events_sub.get_publisher_count()
            self.clock_writers = clock_sub.get_publisher_count()

        node.create_timer(FORGE_PERIOD, look)

    def _event(self, msg_type, turn: int):
        m = msg_type(agent_id=1, turn=turn, step=1, plan_index=0, point="a1", services=["p1"])
        m.position.y = 0.8  # [m]
        return m
