"""Simulator node: owns time and the true state of the team; integrates eq. (1) with each agent's
u_i held over the control period (`ltl_coord_core.sim.stepper.TeamStepper`) under the run policy of
`ltl_coord_core.sim.team_session.TeamSession` (lockstep barrier or realtime hold, timeouts,
resume/restore, event relay, hybrid conflicts, outcome). It only turns messages into samples,
calls the session and publishes what it returns (`team_publishers`).

Publishes per step exactly one `/agent_<id>/observation` per agent it is for (Observation: its
state and the agents within its d_con; lockstep every agent, realtime the agents whose requested
sample time came, `TeamSession.due`) and nothing else; on a resume `/agent_<id>/restore`
(Restore); for people and tools, best-effort, every `observer_period` of sim time and at every goal
event: `/clock`, every `/agent_<id>/state` (AgentState), `/team/poses`, `/team/markers` and
`/monitor` (no node keys anything on the clock: messages carry their step and stamp). Subscribes to every
`/agent_<id>/control`, `/agent_<id>/status` (dropped counts, event conflicts), `/agent_<id>/plan`
(for the summary), `/agent_<id>/resume` (ResumeRequest) and `/events`. Lockstep holds the smallest
hold the commands request (`ltl_coord_core.control.sample_time`), as in-process; realtime serves
each agent at the sample times its commands request (`TeamSession.tick_realtime`).

Start: with `autostart`, as soon as every agent's topics are matched from both sides (this node's
subscription and publisher counts, and the agent's first resume request, which it sends once its
own endpoints are matched); else on `/simulator/start` (ltl_coord_msgs/Start, signed with the team
key like the messages: an unsigned or forged request is refused and counted; it fails, naming the
agents, until they are). At the end the run directory is
written (`TeamSession.finish`, `backend` = "ros") and the node exits with an `ExitCode`:
0 = run fine, 1 = invariant broken, 3 = an agent did not answer or (realtime, `on_overload` = `stop`)
fell behind, 130 = interrupted, 2 = bad parameters. Realtime: the session's overload rules set the
pace; the node restarts its tick timer when they change the rate or the next hold changes the
tick period (`TeamSession.tick_period`: one period on the regular grid, the timer started at the
pace's anchor so that it fires at the due times).

With `team_key_file` every observation, restore and re-published event is signed, and a command,
resume request or event without the team's tag (or a command of an older step than one accepted
from its agent: a replay) has no effect; refusals are counted per topic and reason
(`rejected_messages` in the summary, with the counts the agents report in their status) and,
with `strict`, the first one stops the run (exit 1). Status messages are checked too (their
event conflicts stop a run).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.task import Future
from rclpy.timer import Timer

from ltl_coord_core.auth import tags
from ltl_coord_core.clock import SteadyClock
from ltl_coord_core.exit_codes import ExitCode
from ltl_coord_core.scenario import load_scenario
from ltl_coord_core.sim.stepper import TeamStepper
from ltl_coord_core.sim.team_session import SessionConfig, TeamSession
from ltl_coord_msgs.msg import AgentStatus, ControlInput, GoalReached, Plan, ResumeRequest
from ltl_coord_msgs.srv import Start
from ltl_coord_ros import cdr_wire, conversions, qos
from ltl_coord_ros.spinning import spin_until_done
from ltl_coord_ros.team_auth import TeamAuth, signed_message
from ltl_coord_sim import observers
from ltl_coord_sim.parameters import declare_parameters
from ltl_coord_sim.team_publishers import TeamPublishers

PROGRESS_EVERY = 10.0  # [s] wall between two progress lines
LOG_THROTTLE = 5.0  # [s] wall between two warnings of the same kind


class SimulatorNode(Node):
    def __init__(self) -> None:
        # no parameter services: the parameters are read once at start (and 6 fewer entities in
        # every executor wake-up of the busiest node)
        super().__init__("simulator", start_parameter_services=False)
        self.params = p = declare_parameters(self)
        self.scenario = load_scenario(p.scenario)
        self.sim = sim = TeamStepper(self.scenario, duration=p.duration if p.duration > 0 else None)
        if p.out_dir:
            # the record goes to disk in chunks, under its size bound: bounded memory and disk
            sim.stream_to(p.out_dir, max_bytes=p.record_bytes or None)
        config = SessionConfig(
            "ros",
            p.mode,
            p.step_timeout,
            p.rate,
            on_overload=p.on_overload,
            held_age_max=p.held_age_max,
            failsafe=p.failsafe,
        )
        self.session = TeamSession(sim, config, SteadyClock())
        self.plans: dict[int, Plan] = {}
        self.done: Future = Future()
        self.exit_code = ExitCode.OK
        self.last_log = 0.0
        self.realtime_timer: Timer | None = None  # realtime: restarted when the rate changes
        self.tick_period = 0.0  # [s] wall, of realtime_timer
        self.team = TeamAuth(self, p.team_key, self._on_refused if p.strict else None)
        self.session.rejections = self.team.rejections
        self.request_ids = [0] * sim.n  # per row, the newest resume request's id
        self.out = TeamPublishers(
            self, self.session, self.scenario, round(p.observer_period * 1e9), self.team
        )
        # commands taken serialized (decoded by cdr_wire), also to check their tags
        raw = cdr_wire.SERIALIZED_IO or self.team.enabled
        sub = self._subscription
        per_agent = self._per_agent
        self.control_topics = [qos.agent_topic(a, qos.CONTROL_TOPIC) for a in sim.ids]
        self.resume_topics = [qos.agent_topic(a, qos.RESUME_TOPIC) for a in sim.ids]
        command_qos = qos.per_step(p.mode)[1]
        self.control_subs = per_agent(ControlInput, qos.CONTROL_TOPIC, command_qos, self._on_control, raw=raw)
        self.status_topics = [qos.agent_topic(a, qos.STATUS_TOPIC) for a in sim.ids]
        self.status_subs = per_agent(AgentStatus, qos.STATUS_TOPIC, qos.STATUS, self._on_status, raw=True)
        self.plan_subs = {
            a: sub(Plan, qos.agent_topic(a, qos.PLAN_TOPIC), qos.PLAN, lambda m, a=a: self._on_plan(a, m))
            for a in sim.ids
        }
        per_agent(ResumeRequest, qos.RESUME_TOPIC, qos.RESUME, self._on_resume, raw=True)
        sub(GoalReached, qos.EVENTS_TOPIC, qos.EVENTS, self._on_event, raw=True)
        self.create_service(Start, qos.START_SERVICE, self._on_start)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.steady = steady
        self.create_timer(0.05, self._housekeeping, clock=steady)
        start = "autostart" if p.autostart else "waiting for " + qos.START_SERVICE
        self.get_logger().info(
            f"scenario {p.scenario} ({sim.n} agents), mode {p.mode}, {sim.steps} steps of "
            f"{sim.period} s ({sim.steps * sim.period:g} s sim), {start}"
        )

    def _subscription(self, msg_type: Any, topic: str, profile: Any, callback: Any, raw: bool = False) -> Any:
        return self.create_subscription(
            msg_type, topic, callback, profile, event_callbacks=qos.NO_SUB_EVENTS, raw=raw
        )

    def _per_agent(
        self,
        msg_type: Any,
        topic: str,
        profile: Any,
        on_message: Callable[[int, Any], None],
        raw: bool = False,
    ) -> list[Any]:
        """One subscription per agent row on `/agent_<id>/<topic>`, delivering (row, message)."""
        return [
            self._subscription(
                msg_type, qos.agent_topic(a, topic), profile, lambda m, r=r: on_message(r, m), raw=raw
            )
            for r, a in enumerate(self.sim.ids)
        ]

    # -- start -------------------------------------------------------------------------------

    def unmatched_agents(self) -> dict[int, list[str]]:
        """Agents not ready for step 0, each with what it lacks: its observation, control or status
        topic not matched yet from this side, or its process has not said it is matched from its
        own side (`ready`: its first resume request, `TeamSession.unready`)."""
        out = self.out
        unready = set(self.session.unready())
        missing: dict[int, list[str]] = {}
        for r, a in enumerate(self.sim.ids):
            lacks = [
                name
                for name, count in (
                    ("observation", out.observation[r].get_subscription_count()),
                    ("control", self.control_subs[r].get_publisher_count()),
                    ("status", self.status_subs[r].get_publisher_count()),
                )
                if count < 1
            ]
            if a in unready:
                lacks.append("ready")
            if lacks:
                missing[a] = lacks
        return missing

    def _on_start(self, request: Start.Request, response: Start.Response) -> Start.Response:
        """Time starts once every agent is matched; the reply is signed (`tags.STARTED`)."""
        if not self.team.accept_call(tags.START, qos.START_SERVICE, request):
            response.success = False
            response.message = "refused: the request does not carry the team's tag"
            return signed_message(self.team.auth, tags.STARTED, response)
        missing = {} if self.session.started else self.unmatched_agents()
        response.success = not missing
        response.message = (
            "waiting for agents " + ", ".join(f"{a} ({' '.join(lacks)})" for a, lacks in missing.items())
            if missing
            else "already running"
            if self.session.started
            else "started"
        )
        if response.success and not self.session.started:
            self._start()
        return signed_message(self.team.auth, tags.STARTED, response)

    def _start(self) -> None:
        self.get_logger().info("every agent is matched: time starts")
        self.session.start()
        self._publish_step()
        if not self.session.lockstep:
            self._start_realtime_timer()

    def _start_realtime_timer(self) -> None:
        """(Re)start the realtime tick at the session's current tick period (it follows the rate)."""
        if self.realtime_timer is not None:
            self.destroy_timer(self.realtime_timer)
        self.tick_period = self.session.tick_period  # [s] wall
        # rclpy truncates the period to whole ns: rounded up instead, so the ticks never drift ahead
        # of the due times they are started on (a tick before its step is due integrates nothing)
        period = (math.ceil(self.tick_period * 1e9) + 0.5) / 1e9
        self.realtime_timer = self.create_timer(period, self._realtime_tick, clock=self.steady)

    # -- publishing --------------------------------------------------------------------------

    def _publish_step(self) -> None:
        self.out.step()
        self._log_notices()

    def _log_notices(self) -> None:
        notices = self.session.notices()  # after nearly every message, nearly always none
        if not notices:
            return
        log = self.get_logger()
        for level, text in notices:
            if level == "error":
                log.error(text)
            elif level == "warn":
                log.warn(text, throttle_duration_sec=LOG_THROTTLE)
            else:
                log.info(text, throttle_duration_sec=1.0)

    # -- incoming ----------------------------------------------------------------------------

    def _on_control(self, r: int, m: Any) -> None:
        """A ControlInput (serialized with raw subscriptions: `ltl_coord_ros.cdr_wire`)."""
        if isinstance(m, bytes):
            topic = self.control_topics[r]
            if not self.team.accept(tags.CONTROL, topic, m):
                return
            try:
                m = cdr_wire.decode_control_input_flat(m)
            except cdr_wire.WireError as exc:
                self.session.offer_malformed(r, str(exc))
                self._log_notices()
                return
            if not self.team.fresh(tags.CONTROL, topic, m.agent_id, m.step):
                return
        if self.session.offer_command(r, conversions.command_of(m)):
            self._publish_step()
            self._log_progress()
        else:
            self._log_notices()

    def _on_resume(self, r: int, raw: bytes) -> None:
        m = self.team.decode(tags.RESUME, self.resume_topics[r], raw, ResumeRequest)
        if m is None or m.agent_id != self.sim.ids[r]:
            return
        if m.request_id != self.request_ids[r]:  # a new process: its steps start from its restore
            self.request_ids[r] = m.request_id
            self.team.steps.forget(m.agent_id)
        answer = self.session.resume(r)
        if answer is None:
            if not self.session.started and self.params.autostart and not self.unmatched_agents():
                self._start()  # the last agent to be ready starts time at once
            return
        self.out.resume(r, answer, m.request_id)
        if answer.notice is not None:
            self.get_logger().info(answer.notice.text, throttle_duration_sec=1.0)

    def _on_plan(self, agent_id: int, m: Plan) -> None:
        """Keep the plan for the summary; the subscription is not needed any more (smaller wait set)."""
        self.plans[agent_id] = m
        sub = self.plan_subs.pop(agent_id, None)
        if sub is not None:
            self.destroy_subscription(sub)

    def _on_status(self, r: int, raw: bytes) -> None:
        topic = self.status_topics[r]
        if not self.team.accept(tags.STATUS, topic, raw):
            return
        try:
            m = cdr_wire.decode_agent_status(raw)
        except cdr_wire.WireError:
            self.team.refuse(topic, tags.MALFORMED)  # counted and reported with the refusals
            return
        if m.agent_id == self.sim.ids[r]:
            self.session.offer_status(
                r, m.dropped_messages, m.event_conflicts, conversions.status_conflict(m)
            )
            refused = conversions.status_rejections(m)
            if refused.by_topic != self.session.agent_rejections.get(r, {}):
                self.session.offer_rejections(r, refused.by_topic)
                if self.params.strict and refused.total:
                    topic, reasons = next(iter(refused.by_topic.items()))
                    self._on_refused(f"{topic} at agent_{m.agent_id}", next(iter(reasons)))
            self._log_notices()

    def _on_refused(self, topic: str, reason: str) -> None:
        """`strict`: the first refused message stops the run."""
        self.session.stop_refused(topic, reason)
        self._log_notices()

    def _on_event(self, raw: bytes) -> None:
        m = self.team.decode(tags.EVENT, qos.EVENTS_TOPIC, raw, GoalReached)
        if m is None:
            return
        event = conversions.goal_event(m)  # t_k of the emitting step (the record keeps the step's own t_k)
        if self.session.offer_event(event, m.step):
            self.get_logger().info(
                f"event turn {m.turn}: t = {event.time:.2f} s agent {m.agent_id} reached "
                f"{m.point}, services {{{', '.join(sorted(m.services))}}}"
            )

    # -- stepping and the end ----------------------------------------------------------------

    def _realtime_tick(self) -> None:
        if self.session.tick_realtime():
            self._publish_step()
            self._log_progress()
            # the overload rules changed the rate, or the next hold is shorter (or long again)
            if self.session.tick_period != self.tick_period:
                self._start_realtime_timer()

    def _log_progress(self) -> None:
        now = self.session.clock.now()
        if now - self.last_log >= PROGRESS_EVERY:
            self.last_log = now
            self.get_logger().info(observers.progress_line(self.session))

    def _housekeeping(self) -> None:
        if not self.session.started:
            if self.params.autostart and not self.unmatched_agents():
                self._start()
            return
        over = self.session.housekeeping()
        self._log_notices()
        if over:
            self._finish()

    def interrupt(self) -> None:
        self.session.interrupt()
        self._finish()

    def _finish(self) -> None:
        if self.done.done():
            return
        plans = {a: conversions.PlanView(m) for a, m in self.plans.items()}
        summary, self.exit_code = self.session.finish(plans, self.params.out_dir or None)
        if self.params.out_dir:
            self.get_logger().info(f"run directory written: {self.params.out_dir}")
        self.get_logger().info(observers.finish_line(summary))
        self.done.set_result(self.exit_code)


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    node = None
    code = ExitCode.OK
    try:
        node = SimulatorNode()
        spin_until_done(node, node.done)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, OSError) as exc:
        print(f"simulator_node: error: {exc}", file=sys.stderr)
        code = ExitCode.USAGE
    finally:
        if node is not None:
            if not node.done.done():  # SIGINT/SIGTERM (rclpy shut the context down): keep the record
                node.interrupt()
            code = node.exit_code
            node.destroy_node()
        rclpy.try_shutdown()
    return int(code)


if __name__ == "__main__":
    sys.exit(main())
