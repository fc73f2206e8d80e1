"""A DDS participant process for the stale shared-memory test (tests/test_shm_cleanup.py).

    python shm_participant.py echo     answer every /shm_test/ping with the same text on /shm_test/pong
    python shm_participant.py idle     publish and subscribe on /shm_test/idle, do nothing else
    python shm_participant.py ping S   publish /shm_test/ping until a pong arrives (at most S s);
                                       exit 0 when it did, 1 otherwise
Each prints `ready <pid>` once its node exists, and runs until killed (echo, idle).
"""

from __future__ import annotations

import os
import sys
import time

import rclpy
from std_msgs.msg import String


def main() -> int:
    rclpy.init()
    mode = sys.argv[1]
    node = rclpy.create_node(f"shm_{mode}_{os.getpid()}")
    try:
        if mode == "echo":
            pong = node.create_publisher(String, "/shm_test/pong", 10)
            node.create_subscription(String, "/shm_test/ping", lambda m: pong.publish(m), 10)
        elif mode == "idle":
            pub = node.create_publisher(String, "/shm_test/idle", 10)
            node.create_subscription(String, "/shm_test/idle", lambda m: None, 10)
            node.create_timer(0.1, lambda: pub.publish(String(data="idle")))
        print(f"ready {os.getpid()}", flush=True)
        if mode != "ping":
            while True:
                rclpy.spin_once(node, timeout_sec=0.1)
        got: list[str] = []
        token = f"ping-{os.getpid()}"
        node.create_subscription(
            String, "/shm_test/pong", lambda m: got.append(m.data) if m.data == token else None, 10
        )
        ping = node.create_publisher(String, "/shm_test/ping", 10)
        deadline = time.monotonic() + float(sys.argv[2])
        while not got and time.monotonic() < deadline:
            ping.publish(String(data=token))
            rclpy.spin_once(node, timeout_sec=0.2)
        print("pong" if got else "no pong", flush=True)
        return 0 if got else 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
