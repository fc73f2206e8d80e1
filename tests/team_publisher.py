"""A stand-in team for the inspection and recording tests, run as its own process.

    python team_publisher.py [--count N] [--gate]

Two nodes, with the run's topic names and QoS (`ltl_coord_ros.qos`):
`/agent_1/agent` publishes 3 goal events on `/events` and its plan on `/agent_1/plan` once at start
(both transient-local), then `/agent_1/state` at 50 Hz (reliable); `/simulator` publishes
`/monitor` at 10 Hz (best-effort) and `/clock` at 50 Hz (best-effort). With `--gate` the periodic
publishing starts only once each of its three topics has a subscriber; with `--count N` it stops after N
state messages and prints `sent {"topic": count, ...}` as one JSON line. Prints `ready` first; exits
when stdin closes.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time

import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Vector3
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header

from ltl_coord_msgs import msg as m
from ltl_coord_ros import qos

PERIOD = 0.02  # [s] state and clock at 50 Hz
EVENTS = (("c2", ["b1"]), ("c4", ["m2"]), ("c4", ["m3"]))


def _stamp(t: float) -> Time:
    return Time(sec=int(t), nanosec=round((t - int(t)) * 1e9) % 1_000_000_000)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--count", type=int)
    ap.add_argument("--gate", action="store_true")
    args = ap.parse_args()
    rclpy.init()
    agent = rclpy.create_node("agent", namespace="/agent_1")
    sim = rclpy.create_node("simulator")
    events_pub = agent.create_publisher(m.GoalReached, qos.EVENTS_TOPIC, qos.EVENTS)
    plan_pub = agent.create_publisher(m.Plan, qos.PLAN_TOPIC, qos.PLAN)
    # reliable (the real simulator's states are best-effort): the recording tests count every message
    state_pub = agent.create_publisher(m.AgentState, qos.STATE_TOPIC, qos.OBSERVATION)
    monitor_pub = sim.create_publisher(m.MonitorStatus, qos.MONITOR_TOPIC, qos.OBSERVER)
    clock_pub = sim.create_publisher(Clock, qos.CLOCK_TOPIC, qos.CLOCK)
    for turn, (point, services) in enumerate(EVENTS):
        events_pub.publish(
            m.GoalReached(
                header=Header(stamp=_stamp(10.0 * (turn + 1)), frame_id="world"),
                agent_id=turn + 1,
                turn=turn,
                step=1000 * (turn + 1),
                plan_index=0,
                point=point,
                position=Point(x=float(turn), y=-1.5, z=2.25),
                services=services,
            )
        )
    plan_pub.publish(
        m.Plan(
            header=Header(frame_id="world"),
            agent_id=1,
            formula="G F (r1 & X (g1 & X (m1 & X b1)))",
            suffix=[m.PlanStep(point="c2", position=Point(x=-5.0, y=0.0, z=5.0), services=["b1"])],
            prefix_cost=7.07,
            suffix_cost=0.0,
            total_cost=7.07,
            beta=1.0,
        )
    )
    executor = SingleThreadedExecutor()
    executor.add_node(agent)
    executor.add_node(sim)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    print("ready", flush=True)

    done = threading.Event()
    threading.Thread(target=lambda: (sys.stdin.read(), done.set()), daemon=True).start()
    if args.gate:
        periodic = (state_pub, monitor_pub, clock_pub)
        while not done.is_set() and any(p.get_subscription_count() == 0 for p in periodic):
            time.sleep(0.01)
    sent = {"/events": len(EVENTS), "/agent_1/plan": 1, "/agent_1/state": 0, "/monitor": 0, "/clock": 0}
    k = 0
    start = time.monotonic()
    while not done.is_set() and (args.count is None or k < args.count):
        t = k * PERIOD
        clock_pub.publish(Clock(clock=_stamp(t)))
        state_pub.publish(
            m.AgentState(
                header=Header(stamp=_stamp(t), frame_id="world"),
                agent_id=1,
                step=k,
                position=Point(x=0.01 * k, y=0.0, z=0.0),
                velocity=Vector3(x=0.5, y=0.0, z=0.0),
                radius=1.0,
                turns_completed=0,
            )
        )
        sent["/clock"] += 1
        sent["/agent_1/state"] += 1
        if k % 5 == 0:
            monitor_pub.publish(
                m.MonitorStatus(
                    header=Header(stamp=_stamp(t)),
                    step=k,
                    min_clearance=0.5,
                    min_clearance_pair=[1, 3],
                    max_edge_ratio=0.75,
                    max_edge_pair=[1, 2],
                )
            )
            sent["/monitor"] += 1
        k += 1
        time.sleep(max(0.0, start + k * PERIOD - time.monotonic()))
    if args.count is not None:
        print("sent " + json.dumps(sent), flush=True)
    done.wait()
    executor.shutdown()
    spinner.join(5.0)
    agent.destroy_node()
    sim.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
