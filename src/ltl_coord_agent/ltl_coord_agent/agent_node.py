"""Agent node: one robot of the team, in its own process and namespace `/agent_<id>`.

Thin: messages <-> numpy, then :class:`ltl_coord_agent.agent_core.AgentCore` (the control-core
functions). Topics (relative names, resolved in the namespace):

- subscribes ONLY to `state` (AgentState), `sensing` (SensedNeighbors), `/events` (GoalReached) and
  `/clock` (rclpy's TimeSource, use_sim_time);
- publishes `control` (ControlInput, stamped with the step it answers, mode, event_turn and the
  controller state the simulator records: a_hat, kappa, plan index, goal distance), `status`
  (AgentStatus, every `STATUS_EVERY` steps and at every change of mode, goal or turn), `plan`
  (Plan, transient-local, once at start) and, when active and at its goal, one GoalReached on
  `/events`.

Run by hand (the simulator publishes the state this node answers):

    install/ltl_coord_agent/lib/ltl_coord_agent/agent_node --ros-args -r __ns:=/agent_1 \
        -p agent_id:=1 -p scenario:=scenarios/paper.yaml -p use_sim_time:=true
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rclpy
from builtin_interfaces.msg import Time as TimeMsg
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor, ParameterType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from ltl_coord_agent import qos
from ltl_coord_agent.agent_core import AgentCore, InvalidInput, SensingSample, StateSample, StepOutput
from ltl_coord_agent.control.hybrid import GoalEvent
from ltl_coord_agent.ltl.planner import NoPlanError, plan_for_formula
from ltl_coord_agent.scenario import load_scenario
from ltl_coord_agent.spinning import spin_until_done
from ltl_coord_msgs.msg import (AgentState, AgentStatus, ControlInput, GoalReached, Plan,
                                PlanStep, SensedNeighbors)

MODES = ("lockstep", "realtime")
WARN_THROTTLE = 5.0  # [s] of wall time between two warnings of the same kind
# Steps between two status messages when nothing changes (a status is also sent at every change of
# mode, kappa, plan index or turns applied): the simulator records every step from ControlInput,
# and a status per agent per step was a measurable share of a lockstep step.
STATUS_EVERY = 10


@dataclass(frozen=True)
class AgentParameters:
    """The node's parameters, read once at start."""

    agent_id: int
    scenario: Path
    mode: str  # "lockstep": answer every step in order; "realtime": answer the newest step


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
    return AgentParameters(agent_id=node.get_parameter("agent_id").value,
                           scenario=Path(node.get_parameter("scenario").value),
                           mode=node.get_parameter("mode").value)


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
        self.create_subscription(AgentState, qos.STATE_TOPIC, self._on_state, qos.STATE,
                                 event_callbacks=sub_events)
        self.create_subscription(SensedNeighbors, qos.SENSING_TOPIC, self._on_sensing, qos.STATE,
                                 event_callbacks=sub_events)
        self.create_subscription(GoalReached, qos.EVENTS_TOPIC, self._on_event, qos.EVENTS,
                                 event_callbacks=sub_events)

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

    def _on_state(self, m: AgentState) -> None:
        try:
            p, v = m.position, m.velocity
            sample = StateSample(agent_id=m.agent_id, step=m.step, x=np.array((p.x, p.y, p.z)),
                                 v=np.array((v.x, v.y, v.z)), turns_completed=m.turns_completed)
            outputs = self.core.offer_state(sample)
        except InvalidInput as exc:
            self._drop(exc)
            return
        self._publish(outputs)

    def _on_sensing(self, m: SensedNeighbors) -> None:
        try:
            sample = SensingSample(
                agent_id=m.agent_id, step=m.step, ids=tuple(int(i) for i in m.neighbor_ids),
                positions=np.array([(q.x, q.y, q.z) for q in m.positions], dtype=float).reshape(-1, 3),
                radii=np.array(m.radii, dtype=float), d_con=np.array(m.sensing_radii, dtype=float))
            outputs = self.core.offer_sensing(sample)
        except InvalidInput as exc:
            self._drop(exc)
            return
        self._publish(outputs)

    def _on_event(self, m: GoalReached) -> None:
        q = m.position
        # GoalReached.position is the point's position; time is t_k = step * T exactly
        event = GoalEvent(turn=m.turn, time=m.step * self.period, agent=m.agent_id, point=m.point,
                          services=frozenset(m.services), plan_index=m.plan_index,
                          position=(q.x, q.y, q.z))
        try:
            outputs = self.core.offer_event(event, m.step)
        except InvalidInput as exc:
            self._drop(exc)
            return
        self._publish(outputs)

    # -- outputs -----------------------------------------------------------------------------

    def _publish(self, outputs: list[StepOutput]) -> None:
        aid = self.params.agent_id
        while self.conflicts_logged < len(self.core.conflicts):
            self.get_logger().error(f"event conflict: {self.core.conflicts[self.conflicts_logged]}")
            self.conflicts_logged += 1
        for out in outputs:
            mode = ControlInput.MODE_ACTIVE if out.active else ControlInput.MODE_PASSIVE
            if out.event is not None:
                ev = out.event
                msg = GoalReached(agent_id=aid, turn=ev.turn, step=out.step, plan_index=ev.plan_index,
                                  point=ev.point, services=sorted(ev.services))
                _set_stamp(msg.header.stamp, out.time)
                msg.header.frame_id = "world"
                msg.position.x, msg.position.y, msg.position.z = out.goal_position
                self.events_pub.publish(msg)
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
            cmd = self.cmd
            cmd.step = out.step
            cmd.mode = mode
            cmd.event_turn = out.event.turn if out.event is not None else ControlInput.NO_EVENT
            _set_stamp(cmd.header.stamp, out.time)
            u = out.u.tolist()
            cmd.force.x, cmd.force.y, cmd.force.z = u[0], u[1], u[2]
            cmd.a_hat = out.a_hat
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
        spin_until_done(node)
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
