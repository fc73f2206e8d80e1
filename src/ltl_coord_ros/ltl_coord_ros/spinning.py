"""How the project's nodes spin: rclpy's EventsExecutor, in a loop of finite-timeout spins.

Measured on the lockstep messaging floor (`ltl-coord bench messaging`, N = 5): the EventsExecutor
needs about a third of the SingleThreadedExecutor's CPU per step. Spun without a timeout
(`spin()`, `spin_until_future_complete(f)`) rclpy 7's EventsExecutor busy-waits (26-44 % of a
core per idle node) and ignores SIGINT; spun with a finite timeout in a loop it idles at 0 % and
SIGINT (rclpy's handler shuts the context down) raises `ExternalShutdownException`.

With ``LTL_COORD_CPU_SPLIT`` set, the node's callbacks and publishes are timed and the process's
CPU split is reported when spinning ends (`ltl_coord_ros.cpu_split`).
"""

from __future__ import annotations

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.task import Future

from ltl_coord_ros import cpu_split, qos

SPIN_SLICE = 0.5  # [s] wall: timeout of one spin call of the loop


def spin_until_done(node: Node, done: Future | None = None) -> None:
    """Spin `node` until `done` completes (None: until shutdown).

    Raises `ExternalShutdownException` when the context is shut down (SIGINT, SIGTERM), also when
    the shutdown interrupts a callback that was publishing.
    """
    split = cpu_split.from_environment((qos.OBSERVATION_TOPIC, qos.CONTROL_TOPIC))
    if split is not None:
        cpu_split.instrument(node, split)
    executor = EventsExecutor(context=node.context)
    executor.add_node(node)
    future = done if done is not None else Future()
    try:
        while not future.done():
            if not rclpy.ok(context=node.context):
                raise ExternalShutdownException()
            try:
                executor.spin_until_future_complete(future, timeout_sec=SPIN_SLICE)
            except RuntimeError:
                # a callback that publishes while SIGINT/SIGTERM shuts the context down gets rcl's
                # "context is invalid" (an RCLError, a RuntimeError): that is the shutdown, not a bug
                if rclpy.ok(context=node.context):
                    raise
                raise ExternalShutdownException() from None
    finally:
        executor.shutdown()
        if split is not None:
            cpu_split.report_at_exit(split, node.get_fully_qualified_name())
