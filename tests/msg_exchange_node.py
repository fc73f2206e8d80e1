"""A separate process for the DDS exchange test.

python msg_exchange_node.py pub     publish every sample message on /exchange/<Type> (reliable,
                                    transient-local) and stay up until stdin closes
python msg_exchange_node.py sub N   wait (at most N s) for one message of every type and print
                                    {type: fields} as one JSON line
"""

from __future__ import annotations

import json
import sys
import time

import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from ltl_coord_cli.outputs.message_dict import message_to_dict
from msg_samples import sample_messages

QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def publish() -> None:
    node = rclpy.create_node("msg_exchange_pub")
    pubs = []
    for name, msg in sample_messages().items():
        pub = node.create_publisher(type(msg), f"/exchange/{name}", QOS)
        pub.publish(msg)
        pubs.append(pub)
    print("published", flush=True)
    sys.stdin.read()
    node.destroy_node()


def subscribe(timeout: float) -> None:
    node = rclpy.create_node("msg_exchange_sub")
    received: dict[str, dict] = {}
    samples = sample_messages()
    for name, msg in samples.items():
        node.create_subscription(
            type(msg),
            f"/exchange/{name}",
            lambda m, name=name: received.setdefault(name, message_to_dict(m)),
            QOS,
        )
    deadline = time.monotonic() + timeout
    while len(received) < len(samples) and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    print(json.dumps(received), flush=True)
    node.destroy_node()


def main() -> None:
    rclpy.init()
    try:
        if sys.argv[1] == "pub":
            publish()
        else:
            subscribe(float(sys.argv[2]))
    finally:
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
