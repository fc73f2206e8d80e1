"""Simulator node: owns time and the true state of the team; integrates eq. (1) with each agent's
u_i held over the control period (`ltl_coord_core.sim.stepper.TeamStepper`: the control-core integrator
and invariant monitor).

Publishes `/clock` at most every `CLOCK_EVERY` control steps and at the last (every other node runs with
`use_sim_time`, which they use for their logs only: every message they act on carries its step
index and stamp; the simulator itself is the time source and times its timers with the steady
clock), per agent
`/agent_<id>/state` (AgentState) and `/agent_<id>/sensing` (SensedNeighbors: the agents within
that agent's d_con, ascending id), and for observers `/team/poses` (PoseArray), `/team/markers`
(MarkerArray) and `/monitor` (MonitorStatus), all best-effort (set RViz's topic reliability to
Best Effort) at `observer_period` of sim time.
Subscribes to every `/agent_<id>/control` (u_i and the controller state recorded with it: mode,
a_hat, kappa, plan index, goal distance), `/agent_<id>/status` (dropped-message counts),
`/agent_<id>/plan` (for the summary) and `/events` (to log and record them).

Modes:
- `lockstep` (default): the state of step k+1 is integrated and published only after every
  agent's u_i(k) arrived. The AgentState of step k carries `turns_completed`, the number of goal
  events the agents announced (ControlInput.event_turn) in their commands of steps < k; an agent
  computes u_i(k) only after applying that many events — the brief's contract. An agent that does
  not answer within `step_timeout` is named and the run stops (exit code 3): no silent hold.
- `realtime`: the simulator advances with the wall clock (`rate` sim seconds per wall second),
  holds each agent's latest u_i (zero before the first) for at most `held_age_max` [s] sim (then
  the agent's passive zero-force command, counted) and counts late and missing commands over the
  last seconds (`ltl_coord_core.sim.overload`); when agents miss more than 20% of the steps,
  `on_overload` = `slow` lowers the rate to what they answer (raised again once they keep up) and
  `stop` stops the run naming them (exit code 3); an agent that sends no command for
  `step_timeout` is named and the run stops (exit code 3).
  Holds are always the control period T (fixed_hold); lockstep uses the adaptive sample-and-hold
  of `ltl_coord_core.sim.sample_hold` (as the in-process run), every AgentState stamped with its t_k.

Agent restart (issue 8): a ControlInput with mode MODE_RESUME_REQUEST on `/agent_<id>/resume`
(sent by every agent node until its first answer) makes the simulator, once time runs, send that
agent its last accepted command on `/agent_<id>/restore` (MODE_FRESH_START when there is none: the
agent holds later steps until this answer in both modes), re-publish the run's goal events on
`/events` (a killed agent's transient-local history died with it) and re-send the current step's state and sensing if that
agent has not answered it (the step's timeout restarts).

Start: when `autostart` is true, as soon as every agent's topics are matched; otherwise on a call
of the `/simulator/start` service (std_srvs/Trigger; it fails, naming the agents, until they are).
At the end the run directory is written through `ltl_coord_core.sim.rundir` (same files and keys as
the in-process backend, `backend` = "ros", plus `mode`, `rate`, `real_time_factor`,
`late_commands`, `missing_commands`, `invalid_commands`, the overload keys (realtime:
`on_overload`, `rate_requested`, `rate_final`, `rate_min`, `rate_changes`, `slowdowns`,
`held_age_max`, `expired_commands`, `overloaded_agents`; `OverloadGuard.summary`), `handover_steps`,
`handover_overlap_steps`
and `longest_handover_overlap` [s] (realtime: samples with two active agents in the held commands,
`TeamStepper.advance`), `timed_out_agents` and
`dropped_messages` per agent) and the node exits: 0 = run fine, 1 = invariant broken, 3 = an agent did not
answer, 130 = interrupted, 2 = bad parameters.
"""

from __future__ import annotations

import math
import sys
import time as wallclock
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rclpy
from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import Point, Pose, PoseArray
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, ParameterType
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import ColorRGBA
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from ltl_coord_ros import cdr_wire, qos
from ltl_coord_core.control.hybrid import GoalEvent
from ltl_coord_core.scenario import load_scenario
from ltl_coord_ros.spinning import spin_until_done
from ltl_coord_msgs.msg import (AgentState, AgentStatus, ControlInput, GoalReached, MonitorStatus,
                                Plan, SensedNeighbors)
from ltl_coord_core.sim import overload
from ltl_coord_core.sim.stepper import TeamStepper

MODES = ("lockstep", "realtime")
EXIT_OK, EXIT_VIOLATION, EXIT_USAGE, EXIT_TIMEOUT, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
FINAL_WAIT = 3.0  # [s] wall: how long the last commands and events may take to arrive
# Control steps between two /clock messages: every node with use_sim_time pays a callback per
# /clock message, and no node keys anything on the clock (messages carry their step).
CLOCK_EVERY = 10


@dataclass(frozen=True)
class SimulatorParameters:
    scenario: Path
    mode: str
    duration: float  # [s] sim time; <= 0: the scenario's
    out_dir: str  # run directory ('' = do not write)
    step_timeout: float  # [s] wall: lockstep, one answer; realtime, between commands
    rate: float  # [1] sim seconds per wall second, realtime
    autostart: bool
    observer_period: float  # [s] sim time between /team/poses, /team/markers, /monitor
    on_overload: str = overload.DEFAULT_RESPONSE  # realtime: `slow` or `stop` (`ltl_coord_core.sim.overload`)
    held_age_max: float = overload.HELD_AGE_MAX  # [s] sim: realtime, a held command expires after this


def _float_param(node: Node, name: str, default: float, description: str, lo: float, hi: float) -> float:
    node.declare_parameter(name, default, ParameterDescriptor(
        type=ParameterType.PARAMETER_DOUBLE, read_only=True, description=description,
        floating_point_range=[FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]))
    return float(node.get_parameter(name).value)


def declare_parameters(node: Node) -> SimulatorParameters:
    node.declare_parameter("scenario", "", ParameterDescriptor(
        type=ParameterType.PARAMETER_STRING, read_only=True, description="Path of the scenario YAML file"))
    node.declare_parameter("mode", "lockstep", ParameterDescriptor(
        type=ParameterType.PARAMETER_STRING, read_only=True,
        description="lockstep: wait for every agent's command each step; realtime: follow the wall clock",
        additional_constraints="one of: lockstep, realtime"))
    node.declare_parameter("out_dir", "", ParameterDescriptor(
        type=ParameterType.PARAMETER_STRING, read_only=True,
        description="Run directory to write at the end ('' = none)"))
    node.declare_parameter("autostart", True, ParameterDescriptor(
        type=ParameterType.PARAMETER_BOOL, read_only=True,
        description="Start as soon as every agent is matched (false: wait for /simulator/start)"))
    node.declare_parameter("on_overload", overload.DEFAULT_RESPONSE, ParameterDescriptor(
        type=ParameterType.PARAMETER_STRING, read_only=True,
        description="Realtime, when agents miss more than 20% of the steps: slow = lower the rate until "
                    "the team keeps up, stop = stop the run naming them (exit code 3)",
        additional_constraints="one of: " + ", ".join(overload.OVERLOAD_RESPONSES)))
    return SimulatorParameters(
        scenario=Path(node.get_parameter("scenario").value),
        mode=node.get_parameter("mode").value,
        duration=_float_param(node, "duration", 0.0, "Simulated duration [s]; 0 = the scenario's", 0.0, 1e9),
        out_dir=node.get_parameter("out_dir").value,
        step_timeout=_float_param(node, "step_timeout", 10.0,
                                  "Wall time an agent may be silent [s]: lockstep, to answer one step; "
                                  "realtime, between two of its commands", 0.01, 3600.0),
        rate=_float_param(node, "rate", 1.0, "Realtime: sim seconds per wall second [1]", 1e-3, 1e3),
        autostart=bool(node.get_parameter("autostart").value),
        observer_period=_float_param(node, "observer_period", 0.1,
                                     "Sim time between observer messages (poses, markers, monitor) [s]",
                                     0.0, 1e6),
        on_overload=node.get_parameter("on_overload").value,
        held_age_max=_float_param(node, "held_age_max", overload.HELD_AGE_MAX,
                                  "Realtime: sim time a held command is applied after its step; older, "
                                  "the agent's passive zero-force command is applied (counted) [s]",
                                  0.0, 1e6),
    )


def _stamp(t: float) -> TimeMsg:
    ns = int(round(t * 1e9))
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _set_stamp(stamp: TimeMsg, t: float) -> None:
    """Write sim time `t` [s] into `stamp` in place."""
    ns = int(round(t * 1e9))
    stamp.sec, stamp.nanosec = divmod(ns, 1_000_000_000)


def _point(p) -> Point:
    return Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))


class SimulatorNode(Node):
    def __init__(self) -> None:
        # no parameter services: the parameters are read once at start (and 6 fewer entities in
        # every executor wake-up of the busiest node)
        super().__init__("simulator", start_parameter_services=False)
        self.params = p = declare_parameters(self)
        if p.mode not in MODES:
            raise ValueError(f"parameter mode: {p.mode!r} is not one of {', '.join(MODES)}")
        if p.on_overload not in overload.OVERLOAD_RESPONSES:
            raise ValueError(f"parameter on_overload: {p.on_overload!r} is not one of "
                             f"{', '.join(overload.OVERLOAD_RESPONSES)}")
        self.scenario = load_scenario(p.scenario)
        self.sim = TeamStepper(self.scenario, duration=p.duration if p.duration > 0 else None)
        sim = self.sim
        n = sim.n
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.lockstep = p.mode == "lockstep"
        # realtime: bounded held-command age, late/missing window, overload response (lockstep
        # applies only commands of the step itself)
        self.overload = None if self.lockstep else overload.OverloadGuard(
            sim.ids, sim.period, p.rate, p.on_overload, wallclock.perf_counter, held_age=p.held_age_max)
        self.observer_every = max(1, int(round(p.observer_period / sim.period))) if p.observer_period > 0 else 0

        self.u = np.zeros((n, 3))  # latest command per agent [N] (held in realtime mode)
        self.modes = np.zeros(n, dtype=np.int8)
        self.cmd_step = np.full(n, -1, dtype=np.int64)  # step of the latest command per agent
        self.cmd_event = np.zeros(n, dtype=bool)  # latest command announced an event
        self.cmd_wall = np.zeros(n)  # realtime: perf_counter of each agent's latest command [s]
        self.late_commands = 0
        self.missing_commands = 0
        self.invalid_commands = 0
        self.events_received = 0
        self.plans: dict[int, Plan] = {}
        self.dropped_by_agent: dict[int, int] = {}
        self.timed_out: list[int] = []
        self.started = False
        self.finishing_since: float | None = None
        self.done = Future()
        self.exit_code = EXIT_OK
        self.wall0 = 0.0
        self.step_wall = 0.0  # wall time the current step was published [s]
        self.last_log = 0.0

        self._radii = sim.radii.tolist()  # [m]
        self._d_con = sim.d_con.tolist()  # [m]
        self.state_msgs = []
        self.sensing_msgs = []
        for r, a in enumerate(sim.ids):
            m = AgentState(agent_id=a, radius=float(sim.radii[r]))
            m.header.frame_id = "world"
            self.state_msgs.append(m)
            sm = SensedNeighbors(agent_id=a, sensing_radius=float(sim.d_con[r]))
            sm.header.frame_id = "world"
            self.sensing_msgs.append(sm)
        self.point_pool = [[Point() for _ in range(n - 1)] for _ in range(n)]
        self.clock_msg = ClockMsg()
        self.clock_step = -CLOCK_EVERY  # step of the last /clock message
        self.clock_pub = self.create_publisher(ClockMsg, qos.CLOCK_TOPIC, qos.CLOCK,
                                               event_callbacks=qos.NO_PUB_EVENTS)
        self.state_pubs = [self.create_publisher(AgentState, qos.agent_topic(a, qos.STATE_TOPIC), qos.STATE,
                                                 event_callbacks=qos.NO_PUB_EVENTS)
                           for a in sim.ids]
        self.sensing_pubs = [self.create_publisher(SensedNeighbors, qos.agent_topic(a, qos.SENSING_TOPIC),
                                                   qos.STATE, event_callbacks=qos.NO_PUB_EVENTS)
                             for a in sim.ids]
        # restart of an agent process (issue 8): its last accepted command goes back to it on
        # `restore`; the events are re-published from here (see `_on_resume_request`)
        self.restore_pubs = [self.create_publisher(ControlInput, qos.agent_topic(a, qos.RESTORE_TOPIC),
                                                   qos.COMMAND, event_callbacks=qos.NO_PUB_EVENTS)
                             for a in sim.ids]
        self.last_cmd: list[ControlInput | cdr_wire.ControlInputWire | None] = [None] * n
        self.event_msgs: dict[int, GoalReached] = {}
        self.events_pub = None  # created at the first resume request
        self.events_republished = 0
        self.resume_subs = [self.create_subscription(
            ControlInput, qos.agent_topic(a, qos.RESUME_TOPIC), lambda m, r=r: self._on_resume(r, m),
            qos.COMMAND, event_callbacks=qos.NO_SUB_EVENTS) for r, a in enumerate(sim.ids)]
        self.control_subs = []
        raw = cdr_wire.SERIALIZED_IO  # commands taken serialized, decoded by cdr_wire
        self.status_subs = []
        self.plan_subs = {}
        for r, a in enumerate(sim.ids):
            self.control_subs.append(self.create_subscription(
                ControlInput, qos.agent_topic(a, qos.CONTROL_TOPIC),
                (lambda b, r=r: self._on_control_bytes(r, b)) if raw else (lambda m, r=r: self._on_control(r, m)),
                qos.COMMAND, event_callbacks=qos.NO_SUB_EVENTS, raw=raw))
            self.status_subs.append(self.create_subscription(
                AgentStatus, qos.agent_topic(a, qos.STATUS_TOPIC),
                lambda m, r=r: self._on_status(r, m), qos.STATUS, event_callbacks=qos.NO_SUB_EVENTS))
            self.plan_subs[a] = self.create_subscription(
                Plan, qos.agent_topic(a, qos.PLAN_TOPIC), lambda m, a=a: self._on_plan(a, m), qos.PLAN,
                event_callbacks=qos.NO_SUB_EVENTS)
        self.create_subscription(GoalReached, qos.EVENTS_TOPIC, self._on_event, qos.EVENTS,
                                 event_callbacks=qos.NO_SUB_EVENTS)
        self.poses_pub = self.create_publisher(PoseArray, qos.POSES_TOPIC, qos.OBSERVER,
                                               event_callbacks=qos.NO_PUB_EVENTS)
        self.markers_pub = self.create_publisher(MarkerArray, qos.MARKERS_TOPIC, qos.OBSERVER,
                                                 event_callbacks=qos.NO_PUB_EVENTS)
        self.monitor_pub = self.create_publisher(MonitorStatus, qos.MONITOR_TOPIC, qos.OBSERVER,
                                                 event_callbacks=qos.NO_PUB_EVENTS)
        self.create_service(Trigger, qos.START_SERVICE, self._on_start)
        self.housekeeping = self.create_timer(0.05, self._housekeeping, clock=self.steady)
        self.realtime_timer = None
        self.get_logger().info(
            f"scenario {p.scenario} ({n} agents), mode {p.mode}, {sim.steps} steps of {sim.period} s "
            f"({sim.steps * sim.period:g} s sim), {'autostart' if p.autostart else 'waiting for ' + qos.START_SERVICE}")

    # -- start -------------------------------------------------------------------------------

    def unmatched_agents(self) -> list[int]:
        """Agents whose state, sensing, control or status topic is not matched yet."""
        out = []
        for r, a in enumerate(self.sim.ids):
            if (self.state_pubs[r].get_subscription_count() < 1
                    or self.sensing_pubs[r].get_subscription_count() < 1
                    or self.control_subs[r].get_publisher_count() < 1
                    or self.status_subs[r].get_publisher_count() < 1):
                out.append(a)
        return out

    def _on_start(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self.started:
            response.success, response.message = True, "already running"
            return response
        missing = self.unmatched_agents()
        if missing:
            response.success = False
            response.message = f"waiting for agents {', '.join(map(str, missing))}"
            return response
        self._start()
        response.success, response.message = True, "started"
        return response

    def _start(self) -> None:
        self.started = True
        self.wall0 = wallclock.perf_counter()
        self.cmd_wall[:] = self.wall0  # realtime: silence counts from the start
        self.get_logger().info("every agent is matched: time starts")
        self._publish_step()
        if self.overload is not None:
            self.overload.start()
            self._start_realtime_timer()

    def _start_realtime_timer(self) -> None:
        """(Re)start the realtime tick at the current rate: a quarter period, so a step is
        integrated at most T/4 late and an agent has at least 3/4 of a period to answer."""
        if self.realtime_timer is not None:
            self.destroy_timer(self.realtime_timer)
        rate = self.overload.pace.rate
        self.realtime_timer = self.create_timer(self.sim.period / rate / 4.0, self._realtime_tick,
                                                clock=self.steady)

    # -- publishing --------------------------------------------------------------------------

    def _publish_step(self) -> None:
        sim = self.sim
        k = sim.k
        t = sim.time
        # t_k from the stepper's integer ns (the adaptive hold: t_k = k T only on the regular grid)
        sec, nanosec = divmod(sim.t_ns, 1_000_000_000)
        stamp = TimeMsg(sec=sec, nanosec=nanosec)
        if k - self.clock_step >= CLOCK_EVERY or sim.finished:  # realtime batches skip steps
            self.clock_step = k
            _set_stamp(self.clock_msg.clock, t)
            self.clock_pub.publish(self.clock_msg)
        x, v = sim.state[0].tolist(), sim.state[1].tolist()
        for r, s in enumerate(sim.sensed_all()):
            self._send_state(r, x[r], v[r], s, stamp)
        self.step_wall = wallclock.perf_counter()
        if self.observer_every and (k % self.observer_every == 0 or sim.finished):
            self._publish_observers(stamp)

    def _send_state(self, r: int, x: list[float], v: list[float], s, stamp: TimeMsg) -> None:
        """Row r's AgentState and SensedNeighbors of the current step (`x`, `v` [m], [m/s] and
        what it senses `s`): serialized straight from the numbers (`cdr_wire`, no message objects
        on the hot path) or, with LTL_COORD_MESSAGES=objects, through the reused message objects."""
        sim = self.sim
        k = sim.k
        turns = self.events_received if not self.lockstep else sim.events_emitted
        if cdr_wire.SERIALIZED_IO:
            aid = sim.ids[r]
            self.state_pubs[r].publish(cdr_wire.encode_agent_state(
                stamp.sec, stamp.nanosec, b"world", aid, k, x, v, self._radii[r], turns))
            self.sensing_pubs[r].publish(cdr_wire.encode_sensed_neighbors(
                stamp.sec, stamp.nanosec, b"world", aid, k, self._d_con[r], s.ids,
                s.positions.ravel().tolist(), s.radii.tolist(), s.d_con.tolist()))
            return
        # messages are reused (filled in place): constructing them was a measurable share of a step
        m = self.state_msgs[r]
        m.step = k
        m.turns_completed = turns
        m.header.stamp = stamp
        pos, vel = m.position, m.velocity
        pos.x, pos.y, pos.z = x
        vel.x, vel.y, vel.z = v
        self.state_pubs[r].publish(m)
        sm = self.sensing_msgs[r]
        sm.step = k
        sm.header.stamp = stamp
        points = self.point_pool[r][:len(s.ids)]
        for point, q in zip(points, s.positions.tolist()):
            point.x, point.y, point.z = q
        sm.neighbor_ids = s.ids
        sm.positions = points
        sm.radii = s.radii.tolist()
        sm.sensing_radii = s.d_con.tolist()
        self.sensing_pubs[r].publish(sm)

    def _publish_observers(self, stamp: TimeMsg) -> None:
        sim = self.sim
        mon = sim.monitor
        x = sim.state[0]
        poses = PoseArray()
        poses.header.stamp = stamp
        poses.header.frame_id = "world"
        for r in range(sim.n):
            pose = Pose()
            pose.position = _point(x[r])
            pose.orientation.w = 1.0
            poses.poses.append(pose)
        self.poses_pub.publish(poses)
        m = MonitorStatus(step=sim.k, min_clearance=float(mon.min_clearance),
                          max_edge_ratio=float(mon.max_edge_ratio) if math.isfinite(mon.max_edge_ratio) else 0.0,
                          collisions=len(mon.collisions), connectivity_breaks=len(mon.connectivity_breaks),
                          nonfinite=len(mon.non_finite), late_commands=self.late_commands,
                          missing_commands=self.missing_commands)
        if self.overload is not None:
            self._fill_overload_status(m)
        m.header.stamp = stamp
        if mon.min_clearance_pair:
            m.min_clearance_pair = list(mon.min_clearance_pair)
        if mon.max_edge_ratio_edge:
            m.max_edge_pair = list(mon.max_edge_ratio_edge)
        self.monitor_pub.publish(m)
        if self.markers_pub.get_subscription_count():
            self.markers_pub.publish(self._markers(stamp))

    def _fill_overload_status(self, m: MonitorStatus) -> None:
        """Realtime: the late/missing shares of the last seconds, the rate, expired commands."""
        guard = self.overload
        w = guard.shares()
        m.missing_share, m.late_share, m.share_window = w.missing_share, w.late_share, w.span
        m.slow_agents = list(guard.slow_agents(w, overload.SHARE_THRESHOLD))
        m.expired_commands = guard.expired_commands
        m.rate = guard.pace.rate

    def _markers(self, stamp: TimeMsg) -> MarkerArray:
        """Agent spheres (green = active), points of interest with labels, initial edges coloured
        by margin (green far inside d_con, red at the limit)."""
        sim = self.sim
        x = sim.state[0]
        out = MarkerArray()

        def marker(ns: str, mid: int, kind: int) -> Marker:
            mk = Marker(ns=ns, id=mid, type=kind, action=Marker.ADD)
            mk.header.stamp = stamp
            mk.header.frame_id = "world"
            mk.pose.orientation.w = 1.0
            return mk

        for r, a in enumerate(sim.ids):
            mk = marker("agents", a, Marker.SPHERE)
            mk.pose.position = _point(x[r])
            mk.scale.x = mk.scale.y = mk.scale.z = 2.0 * float(sim.radii[r])
            active = bool(self.modes[r])
            mk.color = ColorRGBA(r=0.1, g=0.8 if active else 0.4, b=0.1 if active else 0.9, a=0.8)
            out.markers.append(mk)
        labels = {}
        for agent in self.scenario.agents:
            for point, services in agent.labels.items():
                labels.setdefault(point, set()).update(services)
        for i, (name, pos) in enumerate(self.scenario.points.items()):
            mk = marker("points", i, Marker.CUBE)
            mk.pose.position = _point(pos)
            mk.scale.x = mk.scale.y = mk.scale.z = 0.5
            mk.color = ColorRGBA(r=1.0, g=0.8, b=0.0, a=1.0)
            out.markers.append(mk)
            text = marker("point_labels", i, Marker.TEXT_VIEW_FACING)
            text.pose.position = _point(np.asarray(pos) + np.array([0.0, 0.0, 0.8]))
            text.scale.z = 0.5
            text.color = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
            text.text = f"{name} {{{', '.join(sorted(labels.get(name, ())))}}}"
            out.markers.append(text)
        for e, (i, j) in enumerate(sim.initial_edges):
            mk = marker("initial_edges", e, Marker.LINE_LIST)
            mk.points = [_point(x[i]), _point(x[j])]
            mk.scale.x = 0.05
            ratio = float(np.linalg.norm(x[i] - x[j]) / min(sim.d_con[i], sim.d_con[j]))
            margin = min(max(1.0 - ratio, 0.0), 1.0)
            mk.color = ColorRGBA(r=1.0 - margin, g=margin, b=0.0, a=1.0)
            out.markers.append(mk)
        return out

    # -- incoming ----------------------------------------------------------------------------

    def _on_control_bytes(self, r: int, raw: bytes) -> None:
        """A serialized ControlInput (raw subscription: `ltl_coord_ros.cdr_wire`)."""
        try:
            m = cdr_wire.decode_control_input(raw)
        except cdr_wire.WireError as exc:
            self.invalid_commands += 1
            self.get_logger().warn(f"malformed command on agent {self.sim.ids[r]}'s topic: {exc}",
                                   throttle_duration_sec=5.0)
            return
        self._on_control(r, m)

    def _on_control(self, r: int, m: ControlInput | cdr_wire.ControlInputWire) -> None:
        sim = self.sim
        if m.agent_id != sim.ids[r]:
            self.invalid_commands += 1
            self.get_logger().warn(f"command on agent {sim.ids[r]}'s topic claims agent {m.agent_id}: dropped",
                                   throttle_duration_sec=5.0)
            return
        if not self.started:
            return
        if m.mode not in (ControlInput.MODE_PASSIVE, ControlInput.MODE_ACTIVE):
            self.invalid_commands += 1
            self.get_logger().warn(f"command of agent {m.agent_id} with mode {m.mode}: dropped",
                                   throttle_duration_sec=5.0)
            return
        if math.isfinite(m.a_hat) and m.step <= sim.k:
            sim.record_status(r, m.step, m.mode, m.a_hat, m.kappa, m.plan_index, m.goal_distance)
        if self.finishing_since is not None:
            return
        f = m.force
        if self.lockstep:
            if m.step != sim.k:
                if m.step < sim.k:
                    self.late_commands += 1
                else:
                    self.invalid_commands += 1
                return
            self.u[r] = (f.x, f.y, f.z)
            self.modes[r] = m.mode
            self.cmd_step[r] = m.step
            self.cmd_event[r] = m.event_turn != ControlInput.NO_EVENT
            self.last_cmd[r] = m
            if np.all(self.cmd_step == sim.k):
                self._lockstep_advance()
            return
        if m.step < sim.k:
            self.late_commands += 1
        if m.step <= sim.k:
            self.overload.on_command(r, late=m.step < sim.k)
        if m.step > self.cmd_step[r] and m.step <= sim.k:
            u = np.array((f.x, f.y, f.z))
            if not np.isfinite(u).all():
                self.invalid_commands += 1
                return
            self.u[r] = u
            self.modes[r] = m.mode
            self.cmd_step[r] = m.step
            self.cmd_wall[r] = wallclock.perf_counter()
            self.last_cmd[r] = m

    def _on_resume(self, r: int, m: ControlInput) -> None:
        """A message on `/agent_<id>/resume`: a resume request of that agent, once time runs."""
        if (m.agent_id != self.sim.ids[r] or m.mode != ControlInput.MODE_RESUME_REQUEST
                or not self.started):
            return
        self._on_resume_request(r)

    def _on_resume_request(self, r: int) -> None:
        """A (re)started agent process asks to resume (issue 8): it gets its last accepted command
        (step, a_hat_next) on `restore` (MODE_FRESH_START if there is none), the events of the
        run re-published from here (a killed agent's transient-local event history died with its
        process), and the current step's
        state and sensing again if it has not answered that step. Idempotent: the agent repeats
        the request until it answers a step."""
        if self.finishing_since is not None:
            return
        sim = self.sim
        if self.event_msgs:
            if self.events_pub is None:
                self.events_pub = self.create_publisher(GoalReached, qos.EVENTS_TOPIC, qos.EVENTS,
                                                        event_callbacks=qos.NO_PUB_EVENTS)
            for turn in sorted(self.event_msgs)[self.events_republished:]:
                self.events_pub.publish(self.event_msgs[turn])
            self.events_republished = len(self.event_msgs)
        last = self.last_cmd[r]
        if last is not None:  # a ControlInput or its cdr_wire decoding: published serialized
            self.restore_pubs[r].publish(cdr_wire.control_input_bytes(last))
        else:  # nothing to resume: the agent starts fresh (and need not wait for step 0's state)
            self.restore_pubs[r].publish(ControlInput(agent_id=int(sim.ids[r]),
                                                      mode=ControlInput.MODE_FRESH_START,
                                                      event_turn=ControlInput.NO_EVENT))
        if self.cmd_step[r] != sim.k:
            sec, nanosec = divmod(sim.t_ns, 1_000_000_000)
            self._send_state(r, sim.state[0][r].tolist(), sim.state[1][r].tolist(), sim.sensed(r),
                             TimeMsg(sec=sec, nanosec=nanosec))
            if self.lockstep:
                self.step_wall = wallclock.perf_counter()  # the step is published again: its timeout restarts
        if last is not None or sim.k > 0:  # not a fresh agent's request that crossed the start
            self.get_logger().info(
                f"agent_{sim.ids[r]} asked to resume at step {sim.k} (t = {sim.time:.2f} s; last "
                f"command " + (f"step {last.step}" if last is not None else "none") + ")",
                throttle_duration_sec=1.0)

    def _on_plan(self, agent_id: int, m: Plan) -> None:
        """Keep the plan for the summary; the subscription is not needed any more (smaller wait set)."""
        self.plans[agent_id] = m
        sub = self.plan_subs.pop(agent_id, None)
        if sub is not None:
            self.destroy_subscription(sub)

    def _on_status(self, r: int, m: AgentStatus) -> None:
        if m.agent_id != self.sim.ids[r]:
            return
        self.dropped_by_agent[m.agent_id] = m.dropped_messages

    def _on_event(self, m: GoalReached) -> None:
        q = m.position
        stamp = m.header.stamp  # t_k of the emitting step (the record keeps the step's own t_k)
        event = GoalEvent(turn=m.turn, time=(stamp.sec * 1_000_000_000 + stamp.nanosec) / 1e9,
                          agent=m.agent_id, point=m.point, services=frozenset(m.services),
                          plan_index=m.plan_index, position=(q.x, q.y, q.z))
        self.event_msgs.setdefault(m.turn, m)
        if m.turn < self.events_received:
            return
        self.events_received = max(self.events_received, m.turn + 1)
        if self.sim.record_event(event, m.step):
            self.get_logger().info(
                f"event turn {m.turn}: t = {event.time:.2f} s agent {m.agent_id} reached {m.point}, "
                f"services {{{', '.join(sorted(m.services))}}}")

    # -- stepping ----------------------------------------------------------------------------

    def _lockstep_advance(self) -> None:
        sim = self.sim
        if sim.finished:
            self._begin_finish()
            return
        k = sim.k
        sim.advance(self.u.copy(), self.modes.copy(), int(np.sum(self.cmd_event)))
        if sim.k == k:  # stopped before integrating (no single active agent, non-finite input)
            self._begin_finish()
            return
        # also after a violation: the agents' answers to the last state complete its record row
        self._publish_step()
        self._maybe_log()

    def _realtime_tick(self) -> None:
        sim = self.sim
        if self.finishing_since is not None:
            return
        guard = self.overload
        target = guard.target_step()
        advanced = False
        for _ in range(10):
            if sim.k >= target or sim.finished:
                break
            missing = int(np.sum(self.cmd_step != sim.k))
            self.missing_commands += missing
            # held commands, the expired ones replaced by the passive zero command (counted)
            u, modes = guard.on_step(sim.k, self.u, self.modes, self.cmd_step)
            # realtime: the fixed period T (the wall clock sets the pace; no adaptive hold)
            sim.advance(u, modes, 0, allow_handover=True, fixed_hold=True)
            advanced = True
        if advanced:
            self._publish_step()
            self._maybe_log()
            self._respond_to_overload(guard.check(sim.k))
        if sim.finished:
            self._begin_finish()

    def _respond_to_overload(self, action: overload.OverloadAction | None) -> None:
        """Realtime: log a rate change and restart the tick at the new rate, or stop the run
        (exit code 3) naming the agents that fell behind."""
        if action is None:
            return
        log = self.get_logger()
        if isinstance(action, overload.Stop):
            who = ", ".join(f"agent_{a}" for a in action.agents)
            log.error(f"{who} fell behind: {action.reason}; stopping the run (on_overload "
                      f"{self.params.on_overload})")
            self.sim.stop(f"{who} fell behind: {action.reason}")
            self.exit_code = EXIT_TIMEOUT
            self._begin_finish()
            return
        if isinstance(action, overload.Slowed):
            who = ", ".join(f"agent_{a}" for a in action.agents)
            log.warn(f"{who} behind ({action.missing_share:.0%} of the team's commands missing): rate "
                     f"lowered from {action.old:.3g} to {action.new:.3g} at t = {self.sim.time:.2f} s")
        else:
            log.info(f"the team kept up: rate raised from {action.old:.3g} to {action.new:.3g} at t = "
                     f"{self.sim.time:.2f} s")
        self._start_realtime_timer()

    def _maybe_log(self) -> None:
        now = wallclock.perf_counter()
        if now - self.last_log >= 10.0:
            self.last_log = now
            sim = self.sim
            elapsed = now - self.wall0
            shares = ""
            if self.overload is not None:
                w = self.overload.shares()
                shares = (f", rate {self.overload.pace.rate:.3g}, last {w.span:.1f} s: "
                          f"{w.missing_share:.1%} missing, {w.late_share:.1%} late")
            self.get_logger().info(f"t = {sim.time:.2f} s sim, {elapsed:.1f} s wall "
                                   f"(x{sim.time / elapsed if elapsed > 0 else 0.0:.2f}), "
                                   f"{len(sim.events)} goals{shares}")

    def _housekeeping(self) -> None:
        sim = self.sim
        if not self.started:
            if self.params.autostart and not self.unmatched_agents():
                self._start()
            return
        now = wallclock.perf_counter()
        if self.finishing_since is not None:
            expected = sim.events_emitted if self.lockstep else 0
            complete = (len(sim.events) >= expected
                        and np.isfinite(sim.rec_a[sim.recorded - 1]).all())
            if complete or now - self.finishing_since > FINAL_WAIT:
                self._finish()
            return
        if self.lockstep and sim.stop_reason:
            if now - self.step_wall > FINAL_WAIT:
                self._begin_finish()
            return
        if self.lockstep and now - self.step_wall > self.params.step_timeout:
            self.timed_out = [a for r, a in enumerate(sim.ids) if self.cmd_step[r] != sim.k]
            who = ", ".join(f"agent_{a}" for a in self.timed_out)
            self.get_logger().error(f"{who} did not answer step {sim.k} (t = {sim.time:.2f} s) within "
                                    f"{self.params.step_timeout:g} s: stopping the run")
            sim.stop(f"{who} did not answer step {sim.k} within {self.params.step_timeout:g} s")
            self.exit_code = EXIT_TIMEOUT
            self._begin_finish()
        if not self.lockstep and np.any(now - self.cmd_wall > self.params.step_timeout):
            self._stop_silent_agents(now)

    def _stop_silent_agents(self, now: float) -> None:
        """Realtime: an agent that sent no command for `step_timeout` [s] wall is named and the run
        stops (exit code 3), as in lockstep; until then its latest command is held."""
        sim = self.sim
        silent = np.flatnonzero(now - self.cmd_wall > self.params.step_timeout)
        self.timed_out = [int(sim.ids[r]) for r in silent]
        who = ", ".join(f"agent_{a}" for a in self.timed_out)
        last = ", ".join(f"step {self.cmd_step[r]}" if self.cmd_step[r] >= 0 else "none" for r in silent)
        self.get_logger().error(f"{who} sent no command for {self.params.step_timeout:g} s (last: {last}; "
                                f"t = {sim.time:.2f} s): stopping the run")
        sim.stop(f"{who} sent no command for {self.params.step_timeout:g} s")
        self.exit_code = EXIT_TIMEOUT
        self._begin_finish()

    def _begin_finish(self) -> None:
        if self.finishing_since is None:
            self.finishing_since = wallclock.perf_counter()

    def interrupt(self) -> None:
        self.sim.stop("interrupted")
        self.exit_code = EXIT_INTERRUPTED
        self._finish()

    def _finish(self) -> None:
        if self.done.done():
            return
        sim = self.sim
        wall = wallclock.perf_counter() - self.wall0 if self.started else 0.0
        extra = {
            "mode": self.params.mode,
            "rate": self.params.rate if not self.lockstep else None,
            "late_commands": self.late_commands,
            "missing_commands": self.missing_commands,
            "invalid_commands": self.invalid_commands,
            "handover_steps": sim.handover_steps,
            "handover_overlap_steps": sim.overlap_steps,
            "longest_handover_overlap": sim.longest_overlap,
            "timed_out_agents": self.timed_out,
            "dropped_messages": {str(a): c for a, c in sorted(self.dropped_by_agent.items())},
            "real_time_factor": sim.time / wall if wall > 0 else None,
        }
        if self.overload is not None:
            extra.update(self.overload.summary())
        plans = {a: _PlanView(m) for a, m in self.plans.items()}
        summary = sim.summary(wall, plans, extra)
        if self.params.out_dir:
            summary = sim.write(self.params.out_dir, wall, plans, extra)
            self.get_logger().info(f"run directory written: {self.params.out_dir}")
        if self.exit_code == EXIT_OK and not summary["ok"]:
            self.exit_code = EXIT_VIOLATION
        self.get_logger().info(
            f"finished at t = {summary['sim_time']:.2f} s sim after {wall:.1f} s wall: "
            f"{summary['goals_reached']} goals, min clearance {summary['min_clearance']:.4f} m, "
            f"max edge ratio {summary['max_edge_ratio']:.4f}"
            + (f"; stopped: {summary['stop_reason']}" if summary["stop_reason"] else ""))
        self.done.set_result(self.exit_code)


class _PlanView:
    """Plan message as the summary reads it (`prefix`/`suffix` steps with `point`, `services`)."""

    def __init__(self, m: Plan) -> None:
        self.prefix = [_StepView(s.point, frozenset(s.services)) for s in m.prefix]
        self.suffix = [_StepView(s.point, frozenset(s.services)) for s in m.suffix]


@dataclass(frozen=True)
class _StepView:
    point: str
    services: frozenset[str]


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    node = None
    code = EXIT_OK
    try:
        node = SimulatorNode()
        spin_until_done(node, node.done)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, OSError) as exc:
        print(f"simulator_node: error: {exc}", file=sys.stderr)
        code = EXIT_USAGE
    finally:
        if node is not None:
            if not node.done.done():  # SIGINT/SIGTERM (rclpy shut the context down): keep the record
                node.interrupt()
            code = node.exit_code
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
