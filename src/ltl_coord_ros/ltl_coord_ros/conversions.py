"""Messages <-> the core's samples, for both nodes: Observation -> the state and sensing samples,
ControlInput <-> `Command`, GoalReached <-> `GoalEvent`, Restore <-> `Restore`, AgentStatus from a
`StatusReport`, Plan <-> the planner's plan. Decoded `cdr_wire` tuples are read
like the message objects (same field names and nesting)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ltl_coord_core.agent_core import InvalidInput, SensingSample, StateSample
from ltl_coord_core.agent_session import StatusReport
from ltl_coord_core.auth.rejections import Rejections
from ltl_coord_core.commands import MODE_ACTIVE, MODE_PASSIVE, Command, EventConflict, Restore
from ltl_coord_core.control.failsafe import FailsafeLaw
from ltl_coord_core.control.hybrid import GoalEvent
from ltl_coord_core.ltl.planner import Plan as CorePlan
from ltl_coord_msgs.msg import AgentStatus, ControlInput, GoalReached, Plan, PlanStep
from ltl_coord_msgs.msg import Restore as RestoreMsg
from ltl_coord_ros import cdr_wire
from ltl_coord_ros.stamps import ns_of, set_stamp, set_stamp_ns, split_ns, stamp_ns, stamp_seconds

WORLD = "world"
_F64 = np.dtype("<f8")  # CDR little-endian float64


def observation_samples(m: Any) -> tuple[StateSample, SensingSample]:
    """An Observation (or `cdr_wire.ObservationWire`) as the state and sensing samples of its step;
    t_k [ns] from the stamp. Raises `InvalidInput` ("wrong_size") when there are not as many
    neighbour velocities as ids (the core checks the other arrays itself)."""
    p, v = m.position, m.velocity
    if isinstance(m, cdr_wire.ObservationWire):
        positions = np.array(m.positions_flat, dtype=float)
        velocities = np.array(m.velocities_flat, dtype=float)
    else:
        positions = np.array([(q.x, q.y, q.z) for q in m.neighbor_positions], dtype=float)
        velocities = np.array([(q.x, q.y, q.z) for q in m.neighbor_velocities], dtype=float)
    k = len(m.neighbor_ids)
    if velocities.size != 3 * k:
        raise InvalidInput(
            "wrong_size",
            f"observation of step {m.step}: {k} neighbour ids but {velocities.size // 3} velocities",
        )
    state = StateSample(
        agent_id=m.agent_id,
        step=m.step,
        x=np.array((p.x, p.y, p.z)),
        v=np.array((v.x, v.y, v.z)),
        turns_completed=m.turns_completed,
        time_ns=stamp_ns(m.header.stamp),
    )
    sensing = SensingSample(
        agent_id=m.agent_id,
        step=m.step,
        ids=tuple(int(i) for i in m.neighbor_ids),
        positions=positions.reshape(-1, 3),
        radii=np.array(m.neighbor_radii, dtype=float),
        d_con=np.array(m.neighbor_sensing_radii, dtype=float),
        velocities=velocities.reshape(-1, 3),
    )
    return state, sensing


def observation_samples_of_bytes(buf: bytes) -> tuple[StateSample, SensingSample]:
    """A serialized Observation as its samples (`observation_samples` of its decoding): the
    simulator's usual layout read as its scalars and ids, the arrays built on the bytes (the
    agent's per-step path); any other through `cdr_wire.decode_observation` (raises
    `cdr_wire.WireError` when malformed)."""
    r = cdr_wire.decode_observation_runs(buf)
    if r is None:
        return observation_samples(cdr_wire.decode_observation(buf))
    k = len(r.neighbor_ids)
    xv = np.frombuffer(buf, _F64, 6, r.state_at)
    state = StateSample(r.agent_id, r.step, xv[:3], xv[3:], r.turns_completed, ns_of(r.sec, r.nanosec))
    sensing = SensingSample(
        r.agent_id,
        r.step,
        r.neighbor_ids,
        np.frombuffer(buf, _F64, 3 * k, r.positions_at).reshape(k, 3),
        np.frombuffer(buf, _F64, k, r.radii_at),
        np.frombuffer(buf, _F64, k, r.sensing_radii_at),
        np.frombuffer(buf, _F64, 3 * k, r.velocities_at).reshape(k, 3),
    )
    return state, sensing


def command_of(m: Any) -> Command:
    """A ControlInput, its `cdr_wire.ControlInputWire` or its values in wire order
    (`cdr_wire.ControlInputFlat`: the simulator's per-step path) as a `Command`."""
    if isinstance(m, cdr_wire.ControlInputFlat):
        t_ns, u = ns_of(m.sec, m.nanosec), (m.force_x, m.force_y, m.force_z)
        g = (m.failsafe_gravity_x, m.failsafe_gravity_y, m.failsafe_gravity_z)
    else:
        f = m.force
        t_ns, u = stamp_ns(m.header.stamp), (f.x, f.y, f.z)
        fg = m.failsafe_gravity
        g = (fg.x, fg.y, fg.z)
    return Command(
        m.agent_id,
        m.step,
        t_ns,
        u,
        m.mode,
        m.event_turn,
        m.a_hat,
        m.kappa,
        m.plan_index,
        m.goal_distance,
        m.a_hat_next,
        m.hold_ns,
        m.hold_saturated,
        FailsafeLaw(g, m.failsafe_kv, m.failsafe_kp, m.failsafe_stop_distance),
        bool(m.brake),
        int(m.commands_sent),
    )


def command_bytes(c: Command) -> bytes:
    """A `Command` as a serialized ControlInput (`cdr_wire`, no message object)."""
    sec, nanosec = split_ns(c.time_ns)
    return cdr_wire.encode_control_input(
        sec,
        nanosec,
        b"",
        c.agent_id,
        c.step,
        c.u,
        c.mode,
        c.event_turn,
        c.a_hat,
        c.kappa,
        c.plan_index,
        c.goal_distance,
        c.a_hat_next,
        c.hold_ns,
        c.hold_saturated,
        c.failsafe.gravity,
        c.failsafe.k_v,
        c.failsafe.k_p,
        c.failsafe.stop_distance,
        c.brake,
        c.commands_sent,
    )


def fill_control_input(msg: ControlInput, c: Command) -> ControlInput:
    """Write `c` into the (reused) message `msg`."""
    msg.agent_id = c.agent_id
    msg.step = c.step
    msg.mode = c.mode
    msg.event_turn = c.event_turn
    set_stamp_ns(msg.header.stamp, c.time_ns)
    msg.force.x, msg.force.y, msg.force.z = c.u
    msg.a_hat = c.a_hat
    msg.a_hat_next = c.a_hat_next
    msg.kappa = c.kappa
    msg.plan_index = c.plan_index
    msg.goal_distance = c.goal_distance
    msg.hold_ns = c.hold_ns
    msg.hold_saturated = c.hold_saturated
    fs = c.failsafe
    msg.failsafe_gravity.x, msg.failsafe_gravity.y, msg.failsafe_gravity.z = fs.gravity
    msg.failsafe_kv = fs.k_v
    msg.failsafe_kp = fs.k_p
    msg.failsafe_stop_distance = fs.stop_distance
    msg.brake = c.brake
    msg.commands_sent = c.commands_sent
    return msg


def goal_event(m: GoalReached) -> GoalEvent:
    """GoalReached -> GoalEvent: time t_k from the stamp, position the point's."""
    q = m.position
    return GoalEvent(
        turn=m.turn,
        time=stamp_seconds(m.header.stamp),
        agent=m.agent_id,
        point=m.point,
        services=frozenset(m.services),
        plan_index=m.plan_index,
        position=(q.x, q.y, q.z),
    )


def goal_reached(event: GoalEvent, step: int, position: tuple[float, float, float]) -> GoalReached:
    """The GoalReached of `event` (emitted at `step`; `position` the point's [m])."""
    msg = GoalReached(
        agent_id=event.agent,
        turn=event.turn,
        step=step,
        plan_index=event.plan_index,
        point=event.point,
        services=sorted(event.services),
    )
    set_stamp(msg.header.stamp, event.time)
    msg.header.frame_id = WORLD
    msg.position.x, msg.position.y, msg.position.z = position
    return msg


def restore_msg(r: Restore) -> RestoreMsg:
    msg = RestoreMsg(
        agent_id=r.agent_id,
        fresh_start=r.fresh_start,
        step=r.step,
        a_hat_next=r.a_hat_next,
        kappa=r.kappa,
        plan_index=r.plan_index,
    )
    set_stamp_ns(msg.header.stamp, r.time_ns)
    return msg


def restore_of_msg(m: RestoreMsg) -> Restore:
    return Restore(
        m.agent_id, m.fresh_start, m.step, stamp_ns(m.header.stamp), m.a_hat_next, m.kappa, m.plan_index
    )


def fill_status(msg: AgentStatus, report: StatusReport) -> AgentStatus:
    """Write `report` into the (reused) AgentStatus `msg`."""
    out = report.output
    if out is not None:
        msg.step = out.step
        msg.kappa = out.kappa
        msg.plan_index = out.plan_index
        msg.turns_applied = out.turns_applied
        msg.mode = MODE_ACTIVE if out.active else MODE_PASSIVE
        msg.goal_point = out.goal_point
        msg.goal_distance = out.goal_distance
        msg.a_hat = out.a_hat
        msg.min_beta_col = out.min_beta_col
        msg.min_beta_con = out.min_beta_con
        set_stamp(msg.header.stamp, out.time)
        msg.goal_position.x, msg.goal_position.y, msg.goal_position.z = out.goal_position
    msg.dropped_messages = min(report.dropped, 2**32 - 1)
    msg.event_conflicts = min(report.conflicts, 2**32 - 1)
    c = report.last_conflict
    if c is not None:
        msg.conflict_turn, msg.conflict_agent = c.turn, c.agent
        msg.conflict_time, msg.conflict_reason = c.time, c.reason
    return msg


def fill_rejections(msg: AgentStatus, rejections: Rejections) -> AgentStatus:
    """The refused-message counts into the (reused) AgentStatus `msg`."""
    rows = [(t, r, n) for t, reasons in rejections.summary().items() for r, n in reasons.items()]
    msg.rejected_topics = [t for t, _, _ in rows]
    msg.rejected_reasons = [r for _, r, _ in rows]
    msg.rejected_counts = [min(n, 2**32 - 1) for _, _, n in rows]
    return msg


def status_rejections(m: AgentStatus | cdr_wire.AgentStatusWire) -> Rejections:
    """The refused-message counts an AgentStatus (or its `cdr_wire` decoding) reports."""
    out = Rejections()
    for topic, reason, n in zip(m.rejected_topics, m.rejected_reasons, m.rejected_counts):
        out.by_topic.setdefault(topic, {})[reason] = int(n)
    return out


def status_conflict(m: AgentStatus | cdr_wire.AgentStatusWire) -> EventConflict | None:
    """The newest event conflict an AgentStatus (or its `cdr_wire` decoding) reports (None when it
    reports none)."""
    if m.event_conflicts == 0:
        return None
    return EventConflict(m.conflict_turn, m.conflict_agent, m.conflict_time, m.conflict_reason)


def plan_steps(steps: Any) -> list[PlanStep]:
    out = []
    for s in steps:
        m = PlanStep(point=s.point, services=sorted(s.services))
        m.position.x, m.position.y, m.position.z = (float(c) for c in s.position)
        out.append(m)
    return out


def plan_msg(agent_id: int, formula: str, plan: CorePlan, beta: float) -> Plan:
    msg = Plan(
        agent_id=agent_id,
        formula=formula,
        prefix=plan_steps(plan.prefix),
        suffix=plan_steps(plan.suffix),
        prefix_cost=float(plan.prefix_cost),
        suffix_cost=float(plan.suffix_cost),
        total_cost=float(plan.total_cost),
        beta=float(beta),
    )
    msg.header.frame_id = WORLD
    return msg


@dataclass(frozen=True)
class StepView:
    point: str
    services: frozenset[str]


class PlanView:
    """A Plan message as the summary reads it (`prefix`/`suffix` steps with `point`, `services`)."""

    def __init__(self, m: Plan) -> None:
        self.prefix = [StepView(s.point, frozenset(s.services)) for s in m.prefix]
        self.suffix = [StepView(s.point, frozenset(s.services)) for s in m.suffix]
