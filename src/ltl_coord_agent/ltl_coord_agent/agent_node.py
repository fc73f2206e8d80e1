"""Agent node: one robot of the team, in its own process and namespace `/agent_<id>`.

Thin: messages <-> numpy, then :class:`ltl_coord_core.agent_core.AgentCore` (the control-core
functions). Topics (relative names, resolved in the namespace):

- subscribes ONLY to `state` (AgentState), `sensing` (SensedNeighbors), `/events` (GoalReached),
  `/clock` (rclpy's TimeSource, use_sim_time) and, until its first answer, `restore` (ControlInput);
- publishes `control` (ControlInput, stamped with the step it answers, mode, event_turn and the
  controller state the simulator records: a_hat, kappa, plan index, goal distance), `status`
  (AgentStatus, every `STATUS_EVERY` steps and at every change of mode, goal or turn), `plan`
  (Plan, transient-local, once at start) and, when active and at its goal, one GoalReached on
  `/events`.

Restart and watchdog (issue 8): until it answers a step the node sends resume requests (ControlInput
with MODE_RESUME_REQUEST on `resume`, ignored by the simulator before time starts); a restarted
process gets back its last accepted command on `restore` (step, stamp, a_hat_next), holds the
state of later steps until then (lockstep and realtime; realtime keeps the newest only), and
rebuilds kappa_i, s_i from the event history (`AgentCore.restore`). A process whose first state
is not step 0 and that has nothing to resume gets MODE_FRESH_START there
(`AgentCore.fresh_start`). After the first state, no state/sensing for `state_timeout` seconds
means the simulator is gone: zero-force passive command for the next step, error log, exit code 3.

Run by hand (the simulator publishes the state this node answers):

    install/ltl_coord_agent/lib/ltl_coord_agent/agent_node --ros-args -r __ns:=/agent_1 \
        -p agent_id:=1 -p scenario:=scenarios/paper.yaml -p use_sim_time:=true
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rclpy
from builtin_interfaces.msg import Time as TimeMsg
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.task import Future

from ltl_coord_ros import cdr_wire, qos
from ltl_coord_core.agent_core import (AgentCore, InvalidInput, SensingSample, StateSample, StepOutput,
                                        scenario_initial_neighbours)
from ltl_coord_core.control.hybrid import GoalEvent
from ltl_coord_core.event_faults import EventFaults, EventInjector, Republisher, parse_event_faults
from ltl_coord_core.ltl.planner import NoPlanError, plan_for_formula
from ltl_coord_core.scenario import load_scenario
from ltl_coord_ros.spinning import spin_until_done
from ltl_coord_msgs.msg import (AgentState, AgentStatus, ControlInput, GoalReached, Plan,
                                PlanStep, SensedNeighbors)

MODES = ("lockstep", "realtime")
WARN_THROTTLE = 5.0  # [s] of wall time between two warnings of the same kind
# Steps between two status messages when nothing changes (a status is also sent at every change of
# mode, kappa, plan index or turns applied): the simulator records every step from ControlInput,
# and a status per agent per step was a measurable share of a lockstep step.
STATUS_EVERY = 10
FAULT_TICK = 0.005  # [s] steady time between two looks at the injected-fault queues (only while busy)
EXIT_SIMULATOR_GONE = 3  # exit code when the watchdog fires (brief: 3 = process died / fault)
RESUME_REQUEST_PERIOD = 0.5  # [s] wall between two resume requests before the first answer
WATCHDOG_PERIOD = 0.1  # [s] wall between two watchdog checks: detection within state_timeout + this
ZERO_COMMAND_ACK = 0.5  # [s] wall the watchdog's zero command may take to be acknowledged before exit
# Default state_timeout 15 s: in lockstep the simulator legitimately holds a step for up to its
# step_timeout (10 s by default: a slow or restarting agent) before it stops the run itself, and
# after the last step it needs a few seconds (FINAL_WAIT 3 s + writing the run directory) before
# the orchestrator stops the agents; a shorter watchdog would turn those into a team-wide stop.
DEFAULT_STATE_TIMEOUT = 15.0  # [s]


@dataclass(frozen=True)
class AgentParameters:
    """The node's parameters, read once at start."""

    agent_id: int
    scenario: Path
    mode: str  # "lockstep": answer every step in order; "realtime": answer the newest step
    state_timeout: float = DEFAULT_STATE_TIMEOUT  # [s] wall without state/sensing: simulator gone
    event_faults: EventFaults = EventFaults()  # injected on the /events subscription (none by default)


def declare_parameters(node: Node) -> AgentParameters:
    node.declare_parameter("agent_id", 0, ParameterDescriptor(
        type=ParameterType.PARAMETER_INTEGER, read_only=True,
        description="Id of this agent in the scenario file [1]; the namespace must be /agent_<id>",
        integer_range=[IntegerRange(from_value=0, to_value=2**31 - 1, step=1)]))
    node.declare_parameter("scenario", "", ParameterDescriptor(
        type=ParameterType.PARAMETER_STRING, read_only=True,
        description="Path of the scenario YAML file (the same file the simulator loads)"))
    node.declare_parameter("mode", "lockstep", ParameterDescriptor(
        type=ParameterType.PARAMETER_STRING, read_only=True,
        description="lockstep: answer every step in order; realtime: answer only the newest step",
        additional_constraints="one of: lockstep, realtime"))
    node.declare_parameter("state_timeout", DEFAULT_STATE_TIMEOUT, ParameterDescriptor(
        type=ParameterType.PARAMETER_DOUBLE, read_only=True,
        description="Wall time without state or sensing, once the first state arrived, after which "
                    "the agent commands zero force and exits with code 3 (simulator gone) [s]",
        floating_point_range=[FloatingPointRange(from_value=0.1, to_value=3600.0, step=0.0)]))
    node.declare_parameter("event_faults", "", ParameterDescriptor(
        type=ParameterType.PARAMETER_STRING, read_only=True,
        description="Faults injected on the goal events this agent receives, e.g. "
                    "'delay=0.05,drop=0.2,dup=0.1,reorder=0.1,seed=3' ('' = none; "
                    "ltl_coord_core.event_faults)",
        additional_constraints="keys delay (0..1 s), drop [0, 1), dup, reorder (0..1), seed"))
    try:
        event_faults = parse_event_faults(node.get_parameter("event_faults").value)
    except ValueError as exc:
        raise ValueError(f"parameter event_faults: {exc}") from None
    return AgentParameters(agent_id=node.get_parameter("agent_id").value,
                           scenario=Path(node.get_parameter("scenario").value),
                           mode=node.get_parameter("mode").value,
                           state_timeout=float(node.get_parameter("state_timeout").value), event_faults=event_faults)


def _set_stamp(stamp: TimeMsg, t: float) -> None:
    """Write sim time `t` [s] into `stamp` in place."""
    ns = int(round(t * 1e9))
    stamp.sec, stamp.nanosec = divmod(ns, 1_000_000_000)


def _plan_steps(steps) -> list[PlanStep]:
    out = []
    for s in steps:
        m = PlanStep(point=s.point, services=sorted(s.services))
        m.position.x, m.position.y, m.position.z = (float(c) for c in s.position)
        out.append(m)
    return out


def _plan_word(steps) -> str:
    """`c2{b1} c1{r1}`: the points of a plan part with the services provided there."""
    return " ".join(f"{s.point}{{{','.join(sorted(s.services))}}}" for s in steps)


class AgentNode(Node):
    def __init__(self) -> None:
        # No parameter services: the parameters are read-only and read once at start; without
        # the 6 services every executor wake-up (3 per control step) has less to look at.
        super().__init__("agent", start_parameter_services=False)
        self.params = declare_parameters(self)
        p = self.params
        expected_ns = qos.agent_namespace(p.agent_id)
        if p.agent_id <= 0 or self.get_namespace() != expected_ns:
            raise ValueError(f"start with `--ros-args -r __ns:=/agent_<id> -p agent_id:=<id>` "
                             f"(got namespace {self.get_namespace()!r}, agent_id {p.agent_id})")
        if p.mode not in MODES:
            raise ValueError(f"parameter mode: {p.mode!r} is not one of {', '.join(MODES)}")
        scenario = load_scenario(p.scenario)
        spec = next((a for a in scenario.agents if a.id == p.agent_id), None)
        if spec is None:
            raise ValueError(f"agent id {p.agent_id} is not in {p.scenario} "
                             f"(ids: {', '.join(str(a.id) for a in scenario.agents)})")
        points = {name: (float(c[0]), float(c[1]), float(c[2])) for name, c in scenario.points.items()}
        start = tuple(float(c) for c in spec.initial_position)
        plan = plan_for_formula(spec.formula, points, spec.labels, start, beta=scenario.gains.beta,
                                services=spec.services, agent_id=spec.id)
        self.core = AgentCore.from_scenario(scenario, p.agent_id, plan, latest_only=p.mode == "realtime")
        self.scenario = scenario
        self.priority = spec.priority
        self.period = scenario.simulation.control_period
        self.dropped: dict[str, int] = {}
        self.dropped_total = 0
        self.conflicts_logged = 0
        # messages reused every step (filled in place; publish serialises them at once)
        self.cmd = ControlInput(agent_id=p.agent_id)
        self.status = AgentStatus(agent_id=p.agent_id, priority=spec.priority)
        self.last_status_key: tuple | None = None

        pub_events, sub_events = qos.NO_PUB_EVENTS, qos.NO_SUB_EVENTS
        self.control_pub = self.create_publisher(ControlInput, qos.CONTROL_TOPIC, qos.COMMAND,
                                                 event_callbacks=pub_events)
        self.status_pub = self.create_publisher(AgentStatus, qos.STATUS_TOPIC, qos.STATUS,
                                                event_callbacks=pub_events)
        self.events_pub = self.create_publisher(GoalReached, qos.EVENTS_TOPIC, qos.EVENTS,
                                                event_callbacks=pub_events)
        self.plan_pub = self.create_publisher(Plan, qos.PLAN_TOPIC, qos.PLAN, event_callbacks=pub_events)
        # state and sensing arrive serialized and are decoded by `cdr_wire` (same fields, a
        # fraction of rclpy's conversion cost per step)
        raw = cdr_wire.SERIALIZED_IO
        self.create_subscription(AgentState, qos.STATE_TOPIC, self._on_state_bytes if raw else self._on_state,
                                 qos.STATE, event_callbacks=sub_events, raw=raw)
        self.create_subscription(SensedNeighbors, qos.SENSING_TOPIC,
                                 self._on_sensing_bytes if raw else self._on_sensing, qos.STATE,
                                 event_callbacks=sub_events, raw=raw)
        self.create_subscription(GoalReached, qos.EVENTS_TOPIC, self._on_event, qos.EVENTS,
                                 event_callbacks=sub_events)
        self._init_restart_and_watchdog(sub_events)
        self._init_event_faults()

        msg = Plan(agent_id=p.agent_id, formula=spec.formula, prefix=_plan_steps(plan.prefix),
                   suffix=_plan_steps(plan.suffix), prefix_cost=float(plan.prefix_cost),
                   suffix_cost=float(plan.suffix_cost), total_cost=float(plan.total_cost),
                   beta=float(scenario.gains.beta))
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = "world"
        self.plan_pub.publish(msg)
        self.get_logger().info(
            f"agent {p.agent_id} (priority {spec.priority}) task {spec.formula!r}: plan "
            f"prefix [{_plan_word(plan.prefix)}] suffix [{_plan_word(plan.suffix)}] cost "
            f"{plan.total_cost:.3f} m; mode {p.mode}")

    # -- callbacks ---------------------------------------------------------------------------

    def _drop(self, exc: InvalidInput) -> None:
        self.dropped[exc.kind] = self.dropped.get(exc.kind, 0) + 1
        self.dropped_total += 1
        self.get_logger().warn(f"dropped input ({exc.kind}, {self.dropped_total} so far): {exc}",
                               throttle_duration_sec=WARN_THROTTLE)

    def _on_state_bytes(self, raw: bytes) -> None:
        m = self._decoded(raw, cdr_wire.decode_agent_state, "state")
        if m is not None:
            self._on_state(m)

    def _on_sensing_bytes(self, raw: bytes) -> None:
        m = self._decoded(raw, cdr_wire.decode_sensed_neighbors, "sensing")
        if m is not None:
            self._on_sensing(m)

    def _decoded(self, raw: bytes, decode, what: str):
        """`decode(raw)`, or None after counting a malformed message as dropped."""
        try:
            return decode(raw)
        except cdr_wire.WireError as exc:
            self._drop(InvalidInput("malformed", f"{what}: {exc}"))
            return None

    def _on_state(self, m: AgentState | cdr_wire.AgentStateWire) -> None:
        if self._hold_for_restore("state", m):
            return
        try:
            p, v = m.position, m.velocity
            stamp = m.header.stamp
            # t_k [ns] from the stamp: the simulator's adaptive hold makes it k T only on the regular grid
            sample = StateSample(agent_id=m.agent_id, step=m.step, x=np.array((p.x, p.y, p.z)),
                                 v=np.array((v.x, v.y, v.z)), turns_completed=m.turns_completed,
                                 time_ns=stamp.sec * 1_000_000_000 + stamp.nanosec)
            outputs = self.core.offer_state(sample)
        except InvalidInput as exc:
            self._drop(exc)
            return
        self._publish(outputs)

    def _on_sensing(self, m: SensedNeighbors | cdr_wire.SensedNeighborsWire) -> None:
        if self._hold_for_restore("sensing", m):
            return
        try:
            sample = SensingSample(
                agent_id=m.agent_id, step=m.step, ids=tuple(int(i) for i in m.neighbor_ids),
                positions=(np.array(m.positions_flat, dtype=float) if isinstance(m, cdr_wire.SensedNeighborsWire)
                           else np.array([(q.x, q.y, q.z) for q in m.positions], dtype=float)).reshape(-1, 3),
                radii=np.array(m.radii, dtype=float), d_con=np.array(m.sensing_radii, dtype=float))
            outputs = self.core.offer_sensing(sample)
        except InvalidInput as exc:
            self._drop(exc)
            return
        self._publish(outputs)

    def _init_event_faults(self) -> None:
        """Injected event faults (parameter `event_faults`): every GoalReached received passes
        through this agent's own `EventInjector` (seeded by the fault seed and the agent id) and
        is offered to the core when due, from a steady-clock timer that runs only while something
        is queued. When losses are injected the agent re-publishes each of its own events
        (`Republisher`: a bounded number of copies), so every agent still receives every event."""
        faults = self.params.event_faults
        self.fault_link: EventInjector[GoalReached] | None = None
        self.republisher: Republisher[GoalReached] | None = None
        self.fault_timer = None
        if not faults.active:
            return
        self.fault_link = EventInjector(faults, stream=self.params.agent_id)
        if faults.drop > 0:
            self.republisher = Republisher()
        self.fault_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self.fault_timer = self.create_timer(FAULT_TICK, self._on_fault_tick, clock=self.fault_clock)
        self.fault_timer.cancel()
        self.get_logger().info(f"injecting event faults {faults.to_text()}"
                               + ("; re-publishing own events" if self.republisher else ""))

    def _fault_now(self) -> float:
        return self.fault_clock.now().nanoseconds * 1e-9  # [s] steady

    def _arm_fault_timer(self) -> None:
        """Run the fault timer while a delivery or a re-publication is queued, else stop it."""
        busy = len(self.fault_link) or (self.republisher is not None and len(self.republisher))
        if not busy:
            self.fault_timer.cancel()
        elif self.fault_timer.is_canceled():
            self.fault_timer.reset()

    def _on_fault_tick(self) -> None:
        """Re-publish what is due and offer the deliveries that are due."""
        now = self._fault_now()
        if self.republisher is not None:
            for msg in self.republisher.due(now):
                self.events_pub.publish(msg)
        for msg in self.fault_link.due(now):
            self._offer_event(msg)
        self._arm_fault_timer()

    def _on_event(self, m: GoalReached) -> None:
        link = self.fault_link
        if link is not None:
            stats = link.stats
            before = (stats.dropped, stats.duplicated, stats.held)
            link.push(self._fault_now(), m, key=(m.turn, m.agent_id, m.step))
            what = [name for name, b, a in zip(("dropped", "duplicated", "held back"), before,
                                              (stats.dropped, stats.duplicated, stats.held)) if a > b]
            if what:
                self.get_logger().info(
                    f"event fault: {' and '.join(what)} a delivery of turn {m.turn} (so far "
                    f"{stats.dropped} dropped, {stats.duplicated} duplicated, {stats.held} held back "
                    f"of {stats.received} received)")
            self._on_fault_tick()
            return
        self._offer_event(m)

    def _offer_event(self, m: GoalReached) -> None:
        q = m.position
        # GoalReached.position is the point's position; time is t_k, the stamp (ns / 1e9, as the core)
        stamp = m.header.stamp
        event = GoalEvent(turn=m.turn, time=(stamp.sec * 1_000_000_000 + stamp.nanosec) / 1e9,
                          agent=m.agent_id, point=m.point,
                          services=frozenset(m.services), plan_index=m.plan_index,
                          position=(q.x, q.y, q.z))
        try:
            outputs = self.core.offer_event(event, m.step)
        except InvalidInput as exc:
            self._drop(exc)
            return
        self._publish(outputs)

    # -- restart and watchdog (issue 8) --------------------------------------------------------

    def _init_restart_and_watchdog(self, sub_events) -> None:
        """Until its first answer the node asks the simulator to resume (ignored before the run
        starts): a restarted process gets its last accepted command on `restore` and the current
        step again. After the first state a steady-clock watchdog checks that state and sensing
        keep coming (`state_timeout`)."""
        self.done = Future()
        self.exit_code = 0
        self.first_answer: int | None = None
        self.restored = False
        self.held: list[tuple[str, object]] = []  # state/sensing of steps > 0 before the restore
        self.last_input: float | None = None  # time.monotonic() of the latest state or sensing [s]
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.restore_sub = self.create_subscription(ControlInput, qos.RESTORE_TOPIC, self._on_restore,
                                                    qos.COMMAND, event_callbacks=sub_events)
        # requests on their own topic: the control topic carries commands only
        self.resume_pub = self.create_publisher(ControlInput, qos.RESUME_TOPIC, qos.COMMAND,
                                                event_callbacks=qos.NO_PUB_EVENTS)
        self.resume_timer = self.create_timer(RESUME_REQUEST_PERIOD, self._request_resume, clock=steady)
        self.watchdog = self.create_timer(WATCHDOG_PERIOD, self._check_watchdog, clock=steady)
        self._request_resume()

    def _request_resume(self) -> None:
        # matched from this side: a reliable sample published now reaches the simulator
        if self.first_answer is None and self.resume_pub.get_subscription_count() > 0:
            self.resume_pub.publish(ControlInput(agent_id=self.params.agent_id,
                                                  mode=ControlInput.MODE_RESUME_REQUEST,
                                                  event_turn=ControlInput.NO_EVENT))

    def _hold_for_restore(self, kind: str, m) -> bool:
        """True when message `m` is not for the core now: a state/sensing of step > 0 before the
        first answer and before the simulator's answer to the resume request (held; realtime
        keeps only the newest of each kind), or a repeat of the first step answered (the
        simulator re-sends it for each resume request)."""
        self.last_input = time.monotonic()
        if self.first_answer is not None:
            return m.step == self.first_answer == self.core.last_step
        if m.step > 0 and not self.restored:
            if self.core.latest_only:
                self.held = [(k, h) for k, h in self.held if k != kind]
            self.held.append((kind, m))
            return True
        return False

    def _on_restore(self, m: ControlInput) -> None:
        """The simulator's answer to a resume request. Either this agent's last command it
        accepted (a previous process of this agent): resume after its step with its a_hat_next;
        kappa_i and s_i come from the event history. Or MODE_FRESH_START: no command of this
        agent was accepted, start from the scenario's initial values."""
        if self.restored or self.first_answer is not None or m.agent_id != self.params.agent_id:
            return
        self.restored = True
        # N0(i): what this agent sensed at t0, from the scenario's initial positions
        n0 = scenario_initial_neighbours(self.scenario, self.params.agent_id)
        if m.mode == ControlInput.MODE_FRESH_START:
            self.core.fresh_start(n0)
            self.get_logger().info("time runs and no command of this agent was accepted yet: fresh start")
            outputs = []
        else:
            stamp_ns = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec  # t of that step [ns]
            outputs = self.core.restore(m.step, m.a_hat_next, n0, stamp_ns)
            self.get_logger().info(
                f"restarted: resuming after step {m.step} (a_hat {m.a_hat_next:.6g}, kappa {m.kappa}, "
                f"plan index {m.plan_index} at that step)")
        self._publish(outputs)
        held, self.held = self.held, []
        for kind, msg in held:
            if msg.step > self.core.last_step:
                (self._on_state if kind == "state" else self._on_sensing)(msg)

    def _first_answer(self, step: int) -> None:
        self.first_answer = step
        self.held = []
        self.resume_timer.cancel()
        self.destroy_timer(self.resume_timer)
        self.destroy_subscription(self.restore_sub)

    def _check_watchdog(self) -> None:
        """Simulator gone: no state/sensing for `state_timeout` [s] after the first state. Command
        zero force (passive) for the next step, report the last step answered, exit 3."""
        if self.last_input is None or self.done.done():
            return
        silent = time.monotonic() - self.last_input
        if silent <= self.params.state_timeout:
            return
        last = self.core.last_step
        cmd = ControlInput(agent_id=self.params.agent_id, step=last + 1, mode=ControlInput.MODE_PASSIVE,
                           event_turn=ControlInput.NO_EVENT, a_hat=self.core.a_hat,
                           a_hat_next=self.core.a_hat, kappa=self.core.hybrid.kappa,
                           plan_index=self.core.hybrid.s, goal_distance=float("nan"))
        _set_stamp(cmd.header.stamp, (last + 1) * self.period)
        self.control_pub.publish(cmd)
        # delivered before the process exits (the dead simulator's reader never acknowledges:
        # bounded wait)
        self.control_pub.wait_for_all_acked(Duration(nanoseconds=int(ZERO_COMMAND_ACK * 1e9)))
        self.get_logger().error(
            f"no state or sensing for {silent:.2f} s (state_timeout {self.params.state_timeout:g} s) "
            f"after step {last} (t = {self.core.last_time_ns / 1e9:.2f} s): the simulator is gone; "
            f"commanded zero force, exiting")
        self.exit_code = EXIT_SIMULATOR_GONE
        self.done.set_result(self.exit_code)

    # -- outputs -----------------------------------------------------------------------------

    def _publish(self, outputs: list[StepOutput]) -> None:
        aid = self.params.agent_id
        while self.conflicts_logged < len(self.core.conflicts):
            self.get_logger().error(f"event conflict: {self.core.conflicts[self.conflicts_logged]}")
            self.conflicts_logged += 1
        if outputs and self.first_answer is None:
            self._first_answer(outputs[0].step)
        for n_out, out in enumerate(outputs):
            mode = ControlInput.MODE_ACTIVE if out.active else ControlInput.MODE_PASSIVE
            if out.event is not None:
                ev = out.event
                msg = GoalReached(agent_id=aid, turn=ev.turn, step=out.step, plan_index=ev.plan_index,
                                  point=ev.point, services=sorted(ev.services))
                _set_stamp(msg.header.stamp, out.time)
                msg.header.frame_id = "world"
                msg.position.x, msg.position.y, msg.position.z = out.goal_position
                self.events_pub.publish(msg)
                if self.republisher is not None:
                    self.republisher.add(self._fault_now(), msg)
                    self._arm_fault_timer()
                self.get_logger().info(
                    f"t = {out.time:.2f} s: reached {ev.point} (plan step {ev.plan_index}), provided "
                    f"services {{{', '.join(sorted(ev.services))}}}, turn {ev.turn}")
            key = (mode, out.kappa, out.plan_index, out.turns_applied, self.dropped_total)
            if out.step % STATUS_EVERY == 0 or key != self.last_status_key or out.event is not None:
                self.last_status_key = key
                self._publish_status(out, mode)
            if out.missing_initial:
                self.get_logger().warn(
                    f"initial neighbours {sorted(out.missing_initial)} not sensed at t = {out.time:.2f} s",
                    throttle_duration_sec=WARN_THROTTLE)
            event_turn = out.event.turn if out.event is not None else ControlInput.NO_EVENT
            # a_hat_i(t_{k+1}): what the core holds after this step (eq. (4))
            a_hat_next = outputs[n_out + 1].a_hat if n_out + 1 < len(outputs) else self.core.a_hat
            u = out.u.tolist()
            if cdr_wire.SERIALIZED_IO:
                # serialized straight from the numbers (cdr_wire): no message object per step
                sec, nanosec = divmod(int(round(out.time * 1e9)), 1_000_000_000)
                self.control_pub.publish(cdr_wire.encode_control_input(
                    sec, nanosec, b"", aid, out.step, u, mode, event_turn, out.a_hat, out.kappa,
                    out.plan_index, out.goal_distance, a_hat_next))
                continue
            cmd = self.cmd
            cmd.step = out.step
            cmd.mode = mode
            cmd.event_turn = event_turn
            _set_stamp(cmd.header.stamp, out.time)
            cmd.force.x, cmd.force.y, cmd.force.z = u[0], u[1], u[2]
            cmd.a_hat = out.a_hat
            cmd.a_hat_next = a_hat_next
            cmd.kappa = out.kappa
            cmd.plan_index = out.plan_index
            cmd.goal_distance = out.goal_distance
            self.control_pub.publish(cmd)

    def _publish_status(self, out: StepOutput, mode: int) -> None:
        status = self.status
        status.step = out.step
        status.kappa = out.kappa
        status.plan_index = out.plan_index
        status.turns_applied = out.turns_applied
        status.mode = mode
        status.goal_point = out.goal_point
        status.goal_distance = out.goal_distance
        status.a_hat = out.a_hat
        status.min_beta_col = out.min_beta_col
        status.min_beta_con = out.min_beta_con
        status.dropped_messages = min(self.dropped_total, 2**32 - 1)
        _set_stamp(status.header.stamp, out.time)
        status.goal_position.x, status.goal_position.y, status.goal_position.z = out.goal_position
        self.status_pub.publish(status)


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = AgentNode()
        spin_until_done(node, node.done)
        code = node.exit_code
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, OSError, NoPlanError) as exc:
        print(f"agent_node: error: {exc}", file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            if node.dropped:
                node.get_logger().info(f"dropped inputs: {node.dropped}")
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
