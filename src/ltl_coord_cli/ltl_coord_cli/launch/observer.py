"""The orchestrator's own rclpy node: graph discovery, the signed start call, progress data.

It lives in its own rclpy context, so that a run leaves nothing behind in the calling process.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from ltl_coord_core.auth import tags
from ltl_coord_core.auth.keyfile import TeamKey
from ltl_coord_core.auth.tags import MessageAuth

if TYPE_CHECKING:  # the ROS messages are imported when a run starts
    from ltl_coord_msgs.msg import GoalReached, MonitorStatus


def another_simulator(domain_id: int) -> str:
    """Why a start reply without the team's tag is refused: not this team's simulator sent it."""
    return f"another simulator answers /simulator/start on ROS_DOMAIN_ID={domain_id}"


SERVICE_UNAVAILABLE = "start service not available yet"


class RunObserver:
    """A small rclpy node in its own context: graph discovery, the start call, progress."""

    def __init__(self, domain_id: int, key: TeamKey | None) -> None:
        import rclpy

        from ltl_coord_msgs.srv import Start
        from ltl_coord_ros.team_auth import signed_message

        self.rclpy = rclpy
        self.domain_id = domain_id
        self.sim_time = 0.0
        self.events: dict[int, GoalReached] = {}
        self.monitor: MonitorStatus | None = None  # the latest: realtime late/missing shares, rate
        self.auth = MessageAuth(key)
        # the request is the same at every call: signed once (the simulator refuses an unsigned one)
        self.start_request = signed_message(self.auth, tags.START, Start.Request())
        self.refused_replies = 0  # start replies without the team's tag (another simulator's)
        self._open()

    def _open(self) -> None:
        """A new context, participant and node (the process environment is read here)."""
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock

        from ltl_coord_msgs.msg import GoalReached, MonitorStatus
        from ltl_coord_msgs.srv import Start
        from ltl_coord_ros import qos

        rclpy = self.rclpy
        self.context = rclpy.Context()
        rclpy.init(
            context=self.context, domain_id=self.domain_id, signal_handler_options=SignalHandlerOptions.NO
        )
        self.node = rclpy.create_node("ltl_coord_run", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.node.create_subscription(Clock, qos.CLOCK_TOPIC, self._on_clock, qos.CLOCK)
        self.node.create_subscription(GoalReached, qos.EVENTS_TOPIC, self._on_event, qos.EVENTS)
        self.node.create_subscription(MonitorStatus, qos.MONITOR_TOPIC, self._on_monitor, qos.OBSERVER)
        self.start_client = self.node.create_client(Start, qos.START_SERVICE)

    def renew(self) -> None:
        """Join again with a new participant (`stuck_discovery`); what was received is kept."""
        self.close()
        self._open()

    def _on_event(self, m: GoalReached) -> None:
        self.events.setdefault(m.turn, m)  # the first copy of each turn

    def _on_monitor(self, m: MonitorStatus) -> None:
        self.monitor = m

    def _on_clock(self, m) -> None:
        self.sim_time = m.clock.sec + m.clock.nanosec * 1e-9

    def spin(self, seconds: float) -> None:
        self.executor.spin_once(timeout_sec=seconds)

    def missing_nodes(self, expected: set[tuple[str, str]]) -> set[tuple[str, str]]:
        return expected - set(self.node.get_node_names_and_namespaces())

    def start_service_ready(self) -> bool:
        return bool(self.start_client.service_is_ready())

    def request_start(self, timeout: float):
        """(started, message) of one call of the simulator's start service."""
        if not self.start_service_ready():
            return False, SERVICE_UNAVAILABLE
        future = self.start_client.call_async(self.start_request)
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            self.spin(0.05)
        if not future.done():
            return False, "no answer from the start service"
        from ltl_coord_ros.team_auth import refusal

        result = future.result()
        # the first reply wins: when it is another simulator's, the call is repeated
        reason = refusal(self.auth, tags.STARTED, result)
        if reason is not None:
            self.refused_replies += 1
            why = another_simulator(self.domain_id)
            return False, f"{self.refused_replies} replies refused ({reason}): {why}"
        return bool(result.success), result.message

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)
