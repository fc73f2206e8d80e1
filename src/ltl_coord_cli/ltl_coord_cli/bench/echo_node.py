"""One process of the messaging-floor echo (`ltl-coord bench messaging`): no computation, our messages.

    python -m ltl_coord_cli.bench.echo_node sim --agents N --steps K [--warmup W] [--executor E]
                                            [--traffic T] [--timeout S]
    python -m ltl_coord_cli.bench.echo_node agent --id I [--executor E] [--traffic T]
    python -m ltl_coord_cli.bench.echo_node mesh --id I --peers P [--timeout S]

The process layout and topics of a real lockstep run: the "simulator" publishes step k's
`Observation` on `/agent_<i>/observation` for every agent and waits until every agent answered
with a `ControlInput` of step k on `/agent_<i>/control`, then publishes step k+1 (QoS of
`ltl_coord_ros.qos`). Minimal traffic sends observations without neighbours; `--traffic full`
sends the real run's per-step traffic: every observation lists the other N - 1 agents as
neighbours (the paper team senses each other) and every agent sends an `AgentStatus` every
`STATUS_EVERY` steps (the real agents' cadence between changes). The observer-rate topics
(`/clock`, states, poses, monitor: one per 10 steps, best-effort, no agent subscribes) are left
out. The simulator prints one JSON line (steps/s, discovery time, CPU), the agents exit on a stop
observation (step = STOP_STEP) after printing their CPU time.

`mesh` is the all-pairs discovery check: every process publishes and subscribes `/bench/mesh`
(GoalReached, the events QoS, as every agent does on `/events`) and reports how long until its
subscription matched the other P - 1 publishers, and every other process's reader matched its
publisher; then it stays up until stdin closes, so that late processes can still match it.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import json
import os
import sys
import time
from dataclasses import dataclass

from ltl_coord_core.auth import tags
from ltl_coord_core.auth.keyfile import TeamKey
from ltl_coord_core.auth.tags import MessageAuth
from ltl_coord_ros import cpu_split

STOP_STEP = 2**63
MARK = 0x0123456789ABCDEF  # step value that locates the step field in a serialized template
RESEND_AFTER = 0.5  # [s] wall without progress before the current step is published again
EXECUTORS = ("single", "events")
TRAFFIC = ("minimal", "full")
STATUS_EVERY = 10  # steps between two statuses of an agent (ltl_coord_core.agent_session)


@dataclass
class _SimProgress:
    """The simulator side's progress, shared by its callbacks."""

    k: int = 0  # current step
    count: int = 0  # answers of step k received
    started: bool = False
    t0: float = 0.0  # [s] perf_counter at the first measured step
    t1: float = 0.0  # [s] perf_counter at the last step
    cpu0: float = 0.0  # [s] process CPU at t0
    cpu1: float = 0.0  # [s] process CPU at t1
    last: float = 0.0  # [s] perf_counter of the last progress
    resends: int = 0
    refused: int = 0  # --tag: commands whose tag did not check (none expected)
    ready: float = 0.0  # [s] wall time when every endpoint matched (0: not yet)


@dataclass
class _EchoProgress:
    """An echoing agent's count of the observations it answered."""

    n: int = 0
    cpu0: float | None = None  # [s] process CPU at the first observation
    first: float | None = None  # [s] wall time of the first observation
    last: float | None = None  # [s] wall time of the last observation


def _executor(name: str):
    import rclpy.executors

    if name == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    return rclpy.executors.SingleThreadedExecutor()


def _per_step_qos(depth: int | None):
    """(observation, command) QoS of `ltl_coord_ros.qos`, with history depth `depth` when given."""
    from rclpy.qos import QoSProfile

    from ltl_coord_ros import qos

    if depth is None:
        return qos.OBSERVATION, qos.COMMAND

    def with_depth(p):
        return QoSProfile(history=p.history, depth=depth, reliability=p.reliability, durability=p.durability)

    return with_depth(qos.OBSERVATION), with_depth(qos.COMMAND)


def _cpu() -> float:
    t = os.times()
    return t.user + t.system


def _split(node) -> cpu_split.CpuSplit | None:
    """With LTL_COORD_CPU_SPLIT set, the node's callbacks and publishes timed as a team node's
    are (`ltl_coord_ros.cpu_split`), the same split reported for the floor."""
    from ltl_coord_ros import qos

    split = cpu_split.from_environment((qos.OBSERVATION_TOPIC, qos.CONTROL_TOPIC))
    if split is not None:
        cpu_split.instrument(node, split)
    return split


def _auth(a: argparse.Namespace) -> MessageAuth:
    """With --tag, the team's tags under a fixed benchmark key (the processes must agree on it; it
    protects nothing), else off."""
    if not a.tag:
        return MessageAuth(None)
    seed = hashlib.sha256(b"ltl-coord bench key").digest()
    return MessageAuth(TeamKey(seed, seed[:16]))


def run_sim(a: argparse.Namespace) -> int:
    import rclpy
    from geometry_msgs.msg import Point, Vector3
    from rclpy.node import Node
    from rclpy.task import Future

    from ltl_coord_msgs.msg import AgentStatus, ControlInput, Observation
    from ltl_coord_ros import qos

    rclpy.init()
    t_init = time.time()
    node = Node("simulator")
    obs_qos, command_qos = _per_step_qos(a.depth)
    n = a.agents
    ids = list(range(1, n + 1))
    full = a.traffic == "full"
    obs_pubs = [
        node.create_publisher(Observation, qos.agent_topic(i, qos.OBSERVATION_TOPIC), obs_qos) for i in ids
    ]
    got = [False] * n
    box = _SimProgress()
    total = a.warmup + a.steps
    done = Future()

    def observation(i: int, k: int) -> Observation:
        """Agent i's observation of step k; full traffic: the other agents as its neighbours."""
        others = [j for j in ids if j != i] if full else []
        m = Observation(agent_id=i, step=k, radius=1.0, sensing_radius=4.0, turns_completed=0)
        m.header.frame_id = "world"
        m.position.x = float(k)
        m.neighbor_ids = others
        m.neighbor_positions = [Point(x=float(j)) for j in others]
        m.neighbor_velocities = [Vector3() for _ in others]
        m.neighbor_radii = [1.0] * len(others)
        m.neighbor_sensing_radii = [4.0] * len(others)
        return m

    raw_obs = []
    if a.raw:
        import struct

        from rclpy.serialization import serialize_message

        for i in ids:
            b = bytearray(serialize_message(observation(i, MARK)))
            raw_obs.append((b, b.find(struct.pack("<Q", MARK))))
        ctl_off = bytes(serialize_message(ControlInput(step=MARK))).find(struct.pack("<Q", MARK))

    auth = _auth(a)

    def publish(k: int) -> None:
        if raw_obs:
            for r, (b, off) in enumerate(raw_obs):
                struct.pack_into("<Q", b, off, k)
                obs_pubs[r].publish(auth.sign(tags.OBSERVATION, bytes(b)))
            box.last = time.perf_counter()
            return
        for r, i in enumerate(ids):
            obs_pubs[r].publish(observation(i, k))
        box.last = time.perf_counter()

    def on_control(r: int, m) -> None:
        k = box.k
        if a.raw and auth.check(tags.CONTROL, m) is not None:
            box.refused += 1
            return
        step = struct.unpack_from("<Q", m, ctl_off)[0] if a.raw else m.step
        if step != k or got[r] or not box.started:
            return
        got[r] = True
        box.count += 1
        if box.count < n:
            return
        box.count = 0
        for q in range(n):
            got[q] = False
        k += 1
        box.k = k
        if k == a.warmup:
            box.t0 = time.perf_counter()
            box.cpu0 = _cpu()
        if k >= total:
            box.t1 = time.perf_counter()
            box.cpu1 = _cpu()
            done.set_result(True)
            return
        publish(k)

    control_subs = [
        node.create_subscription(
            ControlInput,
            qos.agent_topic(i, qos.CONTROL_TOPIC),
            functools.partial(on_control, r),
            command_qos,
            raw=a.raw,
        )
        for r, i in enumerate(ids)
    ]
    status_subs = (
        [
            node.create_subscription(
                AgentStatus, qos.agent_topic(i, qos.STATUS_TOPIC), lambda m: None, qos.STATUS
            )
            for i in ids
        ]
        if full
        else []
    )

    def matched() -> bool:
        return all(p.get_subscription_count() >= 1 for p in obs_pubs) and all(
            s.get_publisher_count() >= 1 for s in control_subs + status_subs
        )

    def tick() -> None:
        if not box.started:
            if matched():
                box.started = True
                box.ready = time.time()
                if a.warmup == 0:
                    box.t0 = time.perf_counter()
                    box.cpu0 = _cpu()
                publish(0)
            return
        if not done.done() and time.perf_counter() - box.last > RESEND_AFTER:
            box.resends += 1
            publish(box.k)

    node.create_timer(0.02, tick)
    split = _split(node)
    executor = _executor(a.executor)
    executor.add_node(node)
    executor.spin_until_future_complete(done, timeout_sec=a.timeout)
    if split is not None:
        cpu_split.report_at_exit(split, node.get_fully_qualified_name())
    ok = done.done()
    stop = Observation(step=STOP_STEP)
    # serialized and signed like every observation: a tag-checking agent refuses an unsigned stop
    # (it would never report its CPU and end only when stopped)
    stop_msg = auth.sign(tags.OBSERVATION, serialize_message(stop)) if a.raw else stop
    for p in obs_pubs:
        p.publish(stop_msg)
    linger = time.perf_counter() + 0.5
    while time.perf_counter() < linger:
        executor.spin_once(timeout_sec=0.05)
    out = {
        "role": "sim",
        "ok": ok,
        "agents": n,
        "executor": a.executor,
        "traffic": a.traffic,
        "init_wall": t_init,
        "ready_wall": box.ready or None,
        "match_s": (box.ready - t_init) if box.ready else None,
        "steps_done": box.k,
        "resends": box.resends,
        "refused": box.refused,
    }
    if ok:
        wall = box.t1 - box.t0
        out.update(steps=a.steps, wall_s=wall, steps_per_second=a.steps / wall, sim_cpu_s=box.cpu1 - box.cpu0)
    print(json.dumps(out), flush=True)
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0 if ok else 1


def run_agent(a: argparse.Namespace) -> int:
    import rclpy
    from rclpy.node import Node
    from rclpy.task import Future

    from ltl_coord_msgs.msg import AgentStatus, ControlInput, Observation
    from ltl_coord_ros import qos

    rclpy.init()
    node = Node("agent", namespace=qos.agent_namespace(a.id))
    full = a.traffic == "full"
    obs_qos, command_qos = _per_step_qos(a.depth)
    control_pub = node.create_publisher(ControlInput, qos.CONTROL_TOPIC, command_qos)
    status_pub = node.create_publisher(AgentStatus, qos.STATUS_TOPIC, qos.STATUS) if full else None
    stop = Future()
    seen = _EchoProgress()

    if a.raw:
        import struct

        from rclpy.serialization import serialize_message

        st_off = bytes(serialize_message(Observation(step=MARK))).find(struct.pack("<Q", MARK))
        tmpl = bytearray(
            serialize_message(
                ControlInput(
                    agent_id=a.id, step=MARK, mode=ControlInput.MODE_PASSIVE, event_turn=ControlInput.NO_EVENT
                )
            )
        )
        ctl_off = tmpl.find(struct.pack("<Q", MARK))

    def count(step: int) -> bool:
        """Count an observation of `step`; False for the stop observation (the echo ends); full
        traffic: the status of every STATUS_EVERY-th step."""
        if step == STOP_STEP:
            if not stop.done():
                stop.set_result(True)
            return False
        if seen.cpu0 is None:
            seen.cpu0 = _cpu()
            seen.first = time.time()
        seen.last = time.time()
        seen.n += 1
        if status_pub is not None and step % STATUS_EVERY == 0:
            status_pub.publish(AgentStatus(agent_id=a.id, step=step))
        return True

    auth = _auth(a)

    def on_raw_observation(m) -> None:
        if auth.check(tags.OBSERVATION, m) is not None:
            return
        step = struct.unpack_from("<Q", m, st_off)[0]
        if not count(step):
            return
        struct.pack_into("<Q", tmpl, ctl_off, step)
        control_pub.publish(auth.sign(tags.CONTROL, bytes(tmpl)))

    def on_observation(m) -> None:
        if not count(m.step):
            return
        cmd = ControlInput(
            agent_id=a.id, step=m.step, mode=ControlInput.MODE_PASSIVE, event_turn=ControlInput.NO_EVENT
        )
        cmd.header.stamp = m.header.stamp
        control_pub.publish(cmd)

    node.create_subscription(
        Observation,
        qos.OBSERVATION_TOPIC,
        on_raw_observation if a.raw else on_observation,
        obs_qos,
        raw=a.raw,
    )
    split = _split(node)
    executor = _executor(a.executor)
    executor.add_node(node)
    try:
        executor.spin_until_future_complete(stop, timeout_sec=a.timeout)
    except KeyboardInterrupt:
        pass
    if split is not None:
        cpu_split.report_at_exit(split, node.get_fully_qualified_name())
    cpu = _cpu() - seen.cpu0 if seen.cpu0 is not None else 0.0
    print(
        json.dumps(
            {
                "role": "agent",
                "id": a.id,
                "states": seen.n,
                "cpu_s": cpu,
                "first_state_wall": seen.first,
                "last_state_wall": seen.last,
            }
        ),
        flush=True,
    )
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def run_mesh(a: argparse.Namespace) -> int:
    import rclpy
    from rclpy.node import Node

    from ltl_coord_msgs.msg import GoalReached
    from ltl_coord_ros import qos

    rclpy.init()
    t0 = time.time()
    node = Node(f"mesh_{a.id}")
    pub = node.create_publisher(GoalReached, "/bench/mesh", qos.EVENTS)
    sub = node.create_subscription(GoalReached, "/bench/mesh", lambda m: None, qos.EVENTS)
    others = a.peers - 1
    deadline = time.monotonic() + a.timeout
    matched_at = None
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
        # the own publisher and reader match each other too: others + 1 on both sides
        if sub.get_publisher_count() >= others + 1 and pub.get_subscription_count() >= others + 1:
            matched_at = time.time()
            break
    print(
        json.dumps(
            {
                "role": "mesh",
                "id": a.id,
                "init_wall": t0,
                "matched_wall": matched_at,
                "publishers_matched": sub.get_publisher_count() - 1,
                "subscribers_matched": pub.get_subscription_count() - 1,
                "expected": others,
            }
        ),
        flush=True,
    )
    sys.stdin.read()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0 if matched_at is not None else 1


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="echo_node", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    roles = p.add_subparsers(dest="role", required=True)
    s = roles.add_parser("sim")
    s.add_argument("--agents", type=int, required=True)
    s.add_argument("--steps", type=int, required=True)
    s.add_argument("--warmup", type=int, default=50)
    ag = roles.add_parser("agent")
    ag.add_argument("--id", type=int, required=True)
    me = roles.add_parser("mesh")
    me.add_argument("--id", type=int, required=True)
    me.add_argument("--peers", type=int, required=True, help="number of mesh processes, this one included")
    me.add_argument("--timeout", type=float, default=60.0, help="[s] wall")
    for q in (s, ag):
        q.add_argument("--executor", choices=EXECUTORS, default="single")
        q.add_argument("--traffic", choices=TRAFFIC, default="minimal")
        q.add_argument(
            "--raw",
            action="store_true",
            help="serialized messages (CDR bytes patched in place) instead of message objects",
        )
        q.add_argument("--timeout", type=float, default=120.0, help="[s] wall")
        q.add_argument(
            "--tag",
            action="store_true",
            help="with --raw: sign every message and check every message received, as the team does",
        )
        q.add_argument(
            "--depth",
            type=int,
            help="history depth of the observation and command topics (default qos.py's)",
        )
    a = p.parse_args(argv)
    return {"sim": run_sim, "agent": run_agent, "mesh": run_mesh}[a.role](a)


if __name__ == "__main__":
    sys.exit(main())
