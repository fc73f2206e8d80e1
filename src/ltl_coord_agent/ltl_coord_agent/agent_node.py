"""Agent node: one robot of the team, in its own process and namespace `/agent_<id>`.

Thin: messages -> samples (`ltl_coord_ros.conversions`) -> :class:`ltl_coord_core.agent_session.
AgentSession` (AgentCore plus the restart gate, a_hat_next, status cadence, event conflicts and the
watchdog) -> the messages of its `AgentReply`. Topics (relative names, resolved in the namespace):

- subscribes ONLY to `observation` (Observation: its state and what it senses at step k, one
  message per step), `/events` (GoalReached) and, until its first answer, `restore` (Restore); no
  `/clock` (the orchestrator does not set use_sim_time: every message carries its step and t_k);
- publishes `control` (ControlInput, stamped with the step it answers, mode, event_turn and the
  controller state the simulator records: a_hat, kappa, plan index, goal distance, a_hat_next),
  `status` (AgentStatus, every `STATUS_EVERY` steps, at every change of mode, goal or turn and at
  every event conflict), `plan` (Plan, transient-local, once at start), `resume` (ResumeRequest,
  until its first answer) and, when active and at its goal, one GoalReached on `/events`.

With `team_key_file` every message it publishes is signed, and an observation, event or restore
without the team's tag (an observation of an older step than one accepted, a restore that does not
answer this process's own request: replays) has no effect; refusals are counted per topic and
reason and reported in `status` (`ltl_coord_ros.team_auth`).

Restart and watchdog: see `ltl_coord_core.agent_session`. The watchdog's zero command is sent,
then the node exits with code 3 (`ExitCode.FAULT`).

Run by hand (the simulator publishes the observations this node answers):

    install/ltl_coord_agent/lib/ltl_coord_agent/agent_node --ros-args -r __ns:=/agent_1 \
        -p agent_id:=1 -p scenario:=scenarios/paper.yaml
"""

from __future__ import annotations

import secrets
import sys
import time
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.task import Future

from ltl_coord_agent.event_link import FaultyEventLink
from ltl_coord_agent.parameters import declare_parameters
from ltl_coord_core.agent_core import InvalidInput
from ltl_coord_core.agent_session import AgentReply, AgentSession
from ltl_coord_core.auth import tags
from ltl_coord_core.clock import SteadyClock
from ltl_coord_core.exit_codes import ExitCode
from ltl_coord_core.ltl.planner import NoPlanError
from ltl_coord_core.planning import agent_spec, plan_agent
from ltl_coord_core.scenario import load_scenario
from ltl_coord_core.stuck_discovery import Patience, team_wait
from ltl_coord_msgs.msg import AgentStatus, ControlInput, GoalReached, Observation, Plan, ResumeRequest
from ltl_coord_msgs.msg import Restore as RestoreMsg
from ltl_coord_ros import cdr_wire, conversions, qos
from ltl_coord_ros.spinning import spin_until_done
from ltl_coord_ros.team_auth import TeamAuth

WARN_THROTTLE = 5.0  # [s] of wall time between two warnings of the same kind
# [s] wall between two resume requests before the first answer: the simulator starts time on the
# team's first requests, so this is part of every run's start-up
RESUME_REQUEST_PERIOD = 0.1
# [s] wall without the simulator's endpoints matched before the log names those missing (and
# again every this long)
UNMATCHED_NOTE = 5.0
ENDPOINTS = 4  # the simulator's endpoints an agent matches before its first request (`_unmatched`)
WATCHDOG_PERIOD = 0.1  # [s] wall between two watchdog checks: detection within state_timeout + this
ZERO_COMMAND_ACK = 0.5  # [s] wall the watchdog's zero command may take to be acknowledged before exit


def _plan_word(steps: Any) -> str:
    """`c2{b1} c1{r1}`: the points of a plan part with the services provided there."""
    return " ".join(f"{s.point}{{{','.join(sorted(s.services))}}}" for s in steps)


class AgentNode(Node):
    def __init__(self, patience: Patience | None = None) -> None:
        # No parameter services: the parameters are read-only and read once at start; without
        # the 6 services every executor wake-up (3 per control step) has less to look at.
        super().__init__("agent", start_parameter_services=False)
        self.params = p = declare_parameters(self)
        if self.get_namespace() != qos.agent_namespace(p.agent_id):
            raise ValueError(
                f"start with `--ros-args -r __ns:=/agent_<id> -p agent_id:=<id>` "
                f"(got namespace {self.get_namespace()!r}, agent_id {p.agent_id})"
            )
        scenario = load_scenario(p.scenario)
        spec = agent_spec(scenario, p.agent_id)
        plan = plan_agent(scenario, p.agent_id, budget=p.budget)
        self.session = AgentSession.from_scenario(
            scenario,
            p.agent_id,
            plan,
            SteadyClock(),
            latest_only=p.mode == "realtime",
            state_timeout=p.state_timeout,
            held_age_max=p.held_age_max,
        )
        self.done: Future = Future()
        self.exit_code = ExitCode.OK
        self.cmd = ControlInput(agent_id=p.agent_id)  # reused (objects mode)
        self.status = AgentStatus(agent_id=p.agent_id, priority=spec.priority)  # reused
        self.team = TeamAuth(self, p.team_key)
        self.request_id = secrets.randbits(64)  # this process's resume requests; echoed by the restore
        self.started_at = time.monotonic()  # [s]
        # part of the simulator's endpoints matched and no further one for `team_wait` [s]: this
        # process joins again with a new participant (the agents, the simulator, the observer)
        self.patience = patience if patience is not None else Patience(team_wait(len(scenario.agents) + 2))
        self.last_unmatched: list[str] = []
        self.renew = False  # set with `done`: main() joins again with a new participant
        ns = self.get_namespace()
        self.observation_topic, self.restore_topic = (
            f"{ns}/{qos.OBSERVATION_TOPIC}",
            f"{ns}/{qos.RESTORE_TOPIC}",
        )

        def pub(msg_type: Any, topic: str, profile: Any) -> Any:
            return self.create_publisher(msg_type, topic, profile, event_callbacks=qos.NO_PUB_EVENTS)

        observation_qos, command_qos = qos.per_step(p.mode)
        self.control_pub = pub(ControlInput, qos.CONTROL_TOPIC, command_qos)
        self.status_pub = pub(AgentStatus, qos.STATUS_TOPIC, qos.STATUS)
        self.events_pub = pub(GoalReached, qos.EVENTS_TOPIC, qos.EVENTS)
        self.plan_pub = pub(Plan, qos.PLAN_TOPIC, qos.PLAN)
        self.resume_pub = pub(ResumeRequest, qos.RESUME_TOPIC, qos.RESUME)

        def sub(msg_type: Any, topic: str, callback: Any, profile: Any, raw: bool = True) -> Any:
            """Raw: every protected message's tag is checked on the bytes received."""
            return self.create_subscription(
                msg_type, topic, callback, profile, event_callbacks=qos.NO_SUB_EVENTS, raw=raw
            )

        # the observation (state and sensing of one step) arrives serialized and is decoded by
        # `cdr_wire` (same fields, a fraction of rclpy's conversion cost per step)
        raw_observation = cdr_wire.SERIALIZED_IO or self.team.enabled
        self.observation_sub = sub(
            Observation, qos.OBSERVATION_TOPIC, self._on_observation, observation_qos, raw=raw_observation
        )
        sub(GoalReached, qos.EVENTS_TOPIC, self._on_event, qos.EVENTS)
        self.restore_sub = sub(RestoreMsg, qos.RESTORE_TOPIC, self._on_restore, qos.RESUME)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.resume_timer = self.create_timer(RESUME_REQUEST_PERIOD, self._request_resume, clock=steady)
        self.create_timer(WATCHDOG_PERIOD, self._check_watchdog, clock=steady)
        self.fault_link = (
            FaultyEventLink(
                self,
                p.event_faults,
                p.agent_id,
                steady,
                lambda m: self.team.publish(tags.EVENT, self.events_pub, m),
                self._offer_event,
            )
            if p.event_faults.active
            else None
        )
        self._request_resume()
        msg = conversions.plan_msg(p.agent_id, spec.formula, plan, scenario.gains.beta)
        msg.header.stamp = self.get_clock().now().to_msg()
        self.plan_pub.publish(msg)  # for the record and the viewers: it changes nobody's behaviour
        self.get_logger().info(
            f"agent {p.agent_id} (priority {spec.priority}) task {spec.formula!r}: plan "
            f"prefix [{_plan_word(plan.prefix)}] suffix [{_plan_word(plan.suffix)}] cost "
            f"{plan.total_cost:.3f} m; mode {p.mode}"
        )

    def _on_observation(self, m: Any) -> None:
        """Observation (or its bytes, decoded) -> the step's state and sensing samples -> session ->
        published replies. The state goes first: the core answers step k once it has both, so the
        step's command comes with the sensing's reply."""
        if isinstance(m, bytes) and not self.team.accept(tags.OBSERVATION, self.observation_topic, m):
            return
        try:
            state, sensing = (
                conversions.observation_samples_of_bytes(m)
                if isinstance(m, bytes)
                else conversions.observation_samples(m)
            )
        except cdr_wire.WireError as exc:
            self._publish(self.session.drop(InvalidInput("malformed", f"{qos.OBSERVATION_TOPIC}: {exc}")))
            return
        except InvalidInput as exc:
            self._publish(self.session.drop(exc))
            return
        if not self.team.fresh(tags.OBSERVATION, self.observation_topic, 0, state.step):
            return
        t0 = time.monotonic()
        replies = (self.session.offer_state(state), self.session.offer_sensing(sensing))
        if self.params.min_step_time > 0:  # a `slow-agent` fault: the step's answer comes this late
            time.sleep(max(self.params.min_step_time - (time.monotonic() - t0), 0.0))
        for reply in replies:
            self._publish(reply)

    # -- events, restart and watchdog --------------------------------------------------------

    def _on_event(self, raw: bytes) -> None:
        m = self.team.decode(tags.EVENT, qos.EVENTS_TOPIC, raw, GoalReached)
        if m is None:
            return
        if self.fault_link is not None:
            self.fault_link.received(m)
        else:
            self._offer_event(m)

    def _offer_event(self, m: GoalReached) -> None:
        self._publish(self.session.offer_event(conversions.goal_event(m), m.step))

    def _on_restore(self, raw: bytes) -> None:
        m = self.team.decode(tags.RESTORE, self.restore_topic, raw, RestoreMsg)
        if m is None:
            return
        if self.team.enabled and m.request_id != self.request_id:  # another process's restore
            self.team.refuse(self.restore_topic, tags.REPLAY)
            return
        self._publish(self.session.offer_restore(conversions.restore_of_msg(m)))

    def _request_resume(self) -> None:
        if not self.session.wants_resume:
            return
        unmatched = self._unmatched()
        if not unmatched:
            request = ResumeRequest(agent_id=self.params.agent_id, request_id=self.request_id)
            self.team.publish(tags.RESUME, self.resume_pub, request)
            return
        now = time.monotonic()
        if now - self.started_at >= UNMATCHED_NOTE:
            self.get_logger().warn(
                f"not matched yet from this side: {', '.join(unmatched)}",
                throttle_duration_sec=UNMATCHED_NOTE,
            )
        # part of the simulator's endpoints matched, the rest not and none more since the last look:
        # this participant's discovery is stuck (none matched: the simulator is not up yet)
        stuck = len(unmatched) < ENDPOINTS and unmatched == self.last_unmatched
        self.last_unmatched = unmatched
        waited = self.patience.wait
        if self.patience.due(now, stuck) and not self.done.done():
            self.get_logger().warn(
                f"{', '.join(unmatched)} still not matched, and nothing more for {waited:g} s: "
                f"joining again with a new participant (renewal {self.patience.renewals})"
            )
            self.renew = True
            self.done.set_result(ExitCode.OK)

    def _unmatched(self) -> list[str]:
        """The per-step endpoints not matched from this side. A request is sent only once there is
        none: the answer it brings (restore, the step again) is answered at once, and a reliable
        command published before this process knows the simulator's reader would be lost, leaving
        the step unanswered with no further request to bring it again."""
        return [
            name
            for name, count in (
                ("resume reader", self.resume_pub.get_subscription_count()),
                ("control reader", self.control_pub.get_subscription_count()),
                ("restore writer", self.restore_sub.get_publisher_count()),
                ("observation writer", self.observation_sub.get_publisher_count()),
            )
            if count < 1
        ]

    def _check_watchdog(self) -> None:
        cmd = self.session.check_watchdog() if not self.done.done() else None
        if cmd is None:
            return
        self.team.publish(tags.CONTROL, self.control_pub, conversions.fill_control_input(self.cmd, cmd))
        # delivered before the process exits (the dead simulator's reader never acknowledges: bounded wait)
        self.control_pub.wait_for_all_acked(Duration(nanoseconds=int(ZERO_COMMAND_ACK * 1e9)))
        core = self.session.core
        self.get_logger().error(
            f"no observation for {self.session.silence():.2f} s (state_timeout "
            f"{self.params.state_timeout:g} s) after step {core.last_step} "
            f"(t = {core.last_time_ns / 1e9:.2f} s): the simulator is gone; commanded zero force, exiting"
        )
        self.exit_code = ExitCode.FAULT
        self.done.set_result(self.exit_code)

    # -- outputs -----------------------------------------------------------------------------

    def _publish(self, reply: AgentReply) -> None:
        log = self.get_logger()
        if reply.dropped is not None:
            log.warn(
                f"dropped input ({reply.dropped.kind}, {self.session.dropped_total} so far): {reply.dropped}",
                throttle_duration_sec=WARN_THROTTLE,
            )
        for note in reply.notes:
            log.info(note)
        for conflict in reply.conflicts:
            log.error(f"event conflict: turn {conflict.turn}: {conflict.reason}")
        if reply.first_answer:
            self.resume_timer.cancel()
            self.destroy_timer(self.resume_timer)
            self.destroy_subscription(self.restore_sub)
        statuses = iter(reply.statuses)
        status = next(statuses, None)
        for cmd, out in zip(reply.commands, reply.outputs):
            if out.event is not None:
                msg = conversions.goal_reached(out.event, out.step, out.goal_position)
                self.team.publish(tags.EVENT, self.events_pub, msg)
                if self.fault_link is not None:
                    self.fault_link.published(msg)
                ev = out.event
                log.info(
                    f"t = {out.time:.2f} s: reached {ev.point} (plan step {ev.plan_index}), provided "
                    f"services {{{', '.join(sorted(ev.services))}}}, turn {ev.turn}"
                )
            while status is not None and status.output is out:
                self._publish_status(status)
                status = next(statuses, None)
            if out.missing_initial:
                log.warn(
                    f"initial neighbours {sorted(out.missing_initial)} not sensed at t = {out.time:.2f} s",
                    throttle_duration_sec=WARN_THROTTLE,
                )
            # serialized straight from the numbers (cdr_wire): no message object per step
            if cdr_wire.SERIALIZED_IO:
                self.team.publish_bytes(tags.CONTROL, self.control_pub, conversions.command_bytes(cmd))
            else:
                self.team.publish(
                    tags.CONTROL, self.control_pub, conversions.fill_control_input(self.cmd, cmd)
                )
        for rest in ([status] if status is not None else []) + list(statuses):
            self._publish_status(rest)

    def _publish_status(self, report: Any) -> None:
        msg = conversions.fill_rejections(conversions.fill_status(self.status, report), self.team.rejections)
        self.team.publish(tags.STATUS, self.status_pub, msg)


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    node = None
    code = ExitCode.OK
    try:
        node = AgentNode()
        spin_until_done(node, node.done)
        while node.renew:  # the same process, a new participant: nothing was answered yet
            patience = node.patience
            node.destroy_node()
            node = None
            rclpy.try_shutdown()
            rclpy.init(args=args)
            node = AgentNode(patience)
            spin_until_done(node, node.done)
        code = node.exit_code
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, OSError, NoPlanError) as exc:
        print(f"agent_node: error: {exc}", file=sys.stderr)
        code = ExitCode.USAGE
    finally:
        if node is not None:
            if node.session.dropped:
                node.get_logger().info(f"dropped inputs: {node.session.dropped}")
            node.destroy_node()
        rclpy.try_shutdown()
    return int(code)


if __name__ == "__main__":
    sys.exit(main())
