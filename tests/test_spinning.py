"""`spin_until_done`: a shutdown that interrupts a publishing callback is a shutdown, not a crash."""

from __future__ import annotations

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from std_msgs.msg import Empty

from ltl_coord_ros.spinning import spin_until_done


def _node(name: str) -> tuple[Context, Node]:
    context = Context()
    rclpy.init(context=context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    return context, Node(name, context=context)


def test_a_callback_publishing_after_the_shutdown_ends_the_spin_as_a_shutdown():
    context, node = _node("spin_shutdown_probe")
    pub = node.create_publisher(Empty, "spin_probe", 1)

    def tick() -> None:
        rclpy.shutdown(context=context)  # what SIGINT/SIGTERM does between two publications
        pub.publish(Empty())

    node.create_timer(0.01, tick)
    try:
        with pytest.raises(ExternalShutdownException):
            spin_until_done(node)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_a_runtime_error_of_a_live_context_is_not_hidden():
    context, node = _node("spin_error_probe")

    def tick() -> None:
        raise RuntimeError("a real bug")

    node.create_timer(0.01, tick)
    try:
        with pytest.raises(RuntimeError, match="a real bug"):
            spin_until_done(node)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
