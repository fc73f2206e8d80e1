"""A recorder, or a burst publisher, in a process of its own (so a test can stop it with SIGSTOP).

python recorder_child.py record OUT.mcap TOPIC   # prints `ready` once it has recorded a
                                                 # first message, records until it has
                                                 # recorded or lost the number of messages
                                                 # read from stdin (at most 60 s), then prints
                                                 # `counts {..}`, `lost {..}`, `report ..`
python recorder_child.py publish TOPIC N DEPTH   # on a reliable KEEP_LAST DEPTH writer: once a
                                                 # subscriber matched and a line came on stdin,
                                                 # one first message (`primed`); at the next
                                                 # line N std_msgs/String (`sent N`); exits
                                                 # when stdin closes
python recorder_child.py flood TOPIC             # std_msgs/String as fast as it can until
                                                 # stdin closes (prints `sending` first)

The first message matters: a volatile reader takes the sequence number of the first data or
heartbeat it receives from a writer as its start, so a reader stopped before either would count
nothing it missed as lost.
"""

from __future__ import annotations

import json
import os
import sys
import time


def record(out: str, topic: str) -> None:
    from ltl_coord_cli.launch.recording import Recorder

    recorder = Recorder(out, domain=int(os.environ["ROS_DOMAIN_ID"]), topics=[topic])
    recorder.start()
    ok = recorder.wait_for_topics([topic], timeout=30)
    deadline = time.monotonic() + 30.0
    while ok and recorder.counts.get(topic, 0) == 0:
        if time.monotonic() > deadline:
            ok = False
        time.sleep(0.01)
    print("ready" if ok else "no first message", flush=True)
    # the number of messages the publisher sent: wait (bounded) until each is recorded or lost
    expected = int(sys.stdin.readline())
    deadline = time.monotonic() + 60.0
    while recorder.counts.get(topic, 0) + recorder.lost.get(topic, 0) < expected:
        if time.monotonic() > deadline:
            break
        time.sleep(0.05)
    counts = recorder.stop()
    print("counts " + json.dumps(counts), flush=True)
    print("lost " + json.dumps(recorder.lost), flush=True)
    print("report " + json.dumps(recorder.lost_report()), flush=True)


def publish(topic: str, count: int, depth: int) -> None:
    import rclpy
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    rclpy.init()
    node = rclpy.create_node("burst")
    profile = QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )
    pub = node.create_publisher(String, topic, profile)
    sys.stdin.readline()
    while pub.get_subscription_count() == 0:
        time.sleep(0.01)
    pub.publish(String(data="first"))
    print("primed", flush=True)
    sys.stdin.readline()
    payload = "x" * 200
    for i in range(count):
        pub.publish(String(data=f"{i} {payload}"))
    print(f"sent {count}", flush=True)
    sys.stdin.read()
    node.destroy_node()
    rclpy.try_shutdown()


def flood(topic: str) -> None:
    import selectors

    import rclpy
    from std_msgs.msg import String

    rclpy.init()
    node = rclpy.create_node("flood")
    pub = node.create_publisher(String, topic, 10)
    watch = selectors.DefaultSelector()
    watch.register(sys.stdin, selectors.EVENT_READ)
    print("sending", flush=True)
    sent = 0
    while True:
        pub.publish(String(data=f"{sent}"))
        sent += 1
        # stdin is readable once it is closed
        if sent % 50 == 0 and watch.select(timeout=0):
            break
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    if sys.argv[1] == "record":
        record(sys.argv[2], sys.argv[3])
    elif sys.argv[1] == "flood":
        flood(sys.argv[2])
    else:
        publish(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]))
