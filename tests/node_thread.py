"""A plain rclpy node spun in a thread of the test process, in a context of its own on the run's
`ROS_DOMAIN_ID`: the outsiders and rogue team members the integration tests play against a live
team. A subclass creates its endpoints in `build`; `ready` is set once the node spins, `stop`
ends it."""

from __future__ import annotations

import os
import threading
from typing import Any

SPIN_SLICE = 0.05  # [s] wall: timeout of one spin, so `stop` is seen that soon


class NodeThread(threading.Thread):
    def __init__(self, node_name: str) -> None:
        super().__init__(daemon=True)
        self.node_name = node_name
        self.ready = threading.Event()
        self.stop = threading.Event()

    def build(self, node: Any) -> None:
        """Create the node's publishers, subscriptions, clients and timers."""
        raise NotImplementedError

    def run(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
        node = rclpy.create_node(self.node_name, context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        try:
            self.build(node)
            executor.add_node(node)
            self.ready.set()
            while not self.stop.is_set():
                executor.spin_once(timeout_sec=SPIN_SLICE)
        finally:
            executor.shutdown()
            node.destroy_node()
            rclpy.try_shutdown(context=ctx)
