"""An observer node on a live team's ROS graph, for `topic`, `node` and the bag recorder.

The observer joins `ROS_DOMAIN_ID` (or `domain`) with the discovery range of the environment
(LOCALHOST unless set), is hidden (its name starts with `_`, like ros2cli's nodes) and excludes its
own endpoints from what it reports. Under a discovery server (ROS_DISCOVERY_SERVER, or the one a run
on the domain serves: `launch.discovery.tool_environment`) it is a super client, which the server
tells the whole graph. QoS choice (`compatible_qos`) follows ros2cli: reliable only if
every publisher is reliable, transient-local only if every publisher is, so the subscription
matches every publisher and replays the history of transient-local topics such as `/events` and
`plan`.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ltl_coord_cli.errors import CliError

if TYPE_CHECKING:
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

DISCOVERY_SETTLE = 1.5  # [s] the graph must stay unchanged this long
DISCOVERY_MIN = 1.0  # [s] always wait at least this long for discovery
HISTORY_DEPTH = 1000  # samples kept for a transient-local subscription's replay


def add_domain_argument(parser) -> None:
    parser.add_argument(
        "--domain", type=int, metavar="ID", help="ROS_DOMAIN_ID of the team (default: $ROS_DOMAIN_ID, else 0)"
    )
    parser.add_argument(
        "--wait",
        type=float,
        default=10.0,
        metavar="S",
        help="longest time to wait for discovery [s] (default 10)",
    )


def domain_id(requested: int | None) -> int:
    if requested is not None:
        if not 0 <= requested <= 232:
            raise CliError(f"--domain must be a ROS domain id in 0..232, got {requested}")
        return requested
    text = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return 0
    try:
        return int(text)
    except ValueError:
        raise CliError(f"ROS_DOMAIN_ID={text!r} is not an integer") from None


@dataclass
class Observer:
    node: Node
    context: Context
    executor: SingleThreadedExecutor
    domain: int

    @property
    def own_name(self) -> tuple[str, str]:
        return self.node.get_name(), self.node.get_namespace()

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return
            self.executor.spin_once(timeout_sec=min(left, 0.05))

    def settle(self, longest: float) -> None:
        """Spin until the graph (nodes, topics, endpoint counts) stops changing, at most `longest`.

        "Stops changing" means unchanged for DISCOVERY_SETTLE seconds, or for as long as the first
        node took to appear if that was longer (a loaded host discovers slowly, in bursts), and
        every node seen so far (but the hidden ones, the tools' own) with its endpoints
        discovered: a node's name arrives with its participant, its endpoints later (under load
        seconds later), so a quiet graph is not a complete one while a node shows none."""
        start = time.monotonic()
        last = None
        stable_since = start
        first_seen = None
        while True:
            self.executor.spin_once(timeout_sec=0.05)
            now = time.monotonic()
            snapshot = self.snapshot()
            if snapshot != last:
                last, stable_since = snapshot, now
            if first_seen is None and snapshot[1]:
                first_seen = now
            elapsed = now - start
            if elapsed >= longest:
                return
            # an empty graph is not "settled": discovery of a team can take seconds under load
            if first_seen is not None and elapsed >= DISCOVERY_MIN:
                quiet = max(DISCOVERY_SETTLE, first_seen - start)
                if now - stable_since >= quiet and not self.nodes_without_endpoints(snapshot):
                    return

    def nodes_without_endpoints(self, snapshot) -> int:
        """Nodes of `snapshot` (hidden ones aside) of which no endpoint is discovered yet."""
        _topics, nodes, _counts = snapshot
        node = self.node
        return sum(
            1
            for name, ns in nodes
            if not name.startswith("_")
            and not node.get_publisher_names_and_types_by_node(name, ns)
            and not node.get_subscriber_names_and_types_by_node(name, ns)
        )

    def snapshot(self):
        topics = tuple(sorted((n, tuple(t)) for n, t in self.node.get_topic_names_and_types()))
        own = self.own_name
        nodes = tuple(sorted(n for n in self.node.get_node_names_and_namespaces() if n != own))
        # endpoint discovery lags participant discovery under load: count both kinds of endpoint
        counts = tuple((len(self.publishers(n)), len(self.subscriptions(n))) for n, _ in topics)
        return topics, nodes, counts

    def _foreign(self, infos):
        name, ns = self.own_name
        return [i for i in infos if (i.node_name, i.node_namespace) != (name, ns)]

    def publishers(self, topic: str):
        return self._foreign(self.node.get_publishers_info_by_topic(topic))

    def subscriptions(self, topic: str):
        return self._foreign(self.node.get_subscriptions_info_by_topic(topic))

    def topics(self) -> list[tuple[str, list[str]]]:
        """(name, types) of every topic with an endpoint other than the observer's own."""
        out = []
        for name, types in sorted(self.node.get_topic_names_and_types()):
            if self.publishers(name) or self.subscriptions(name):
                out.append((name, list(types)))
        return out

    def nodes(self, include_hidden: bool = False) -> list[str]:
        names = set()
        own = self.own_name
        for name, ns in self.node.get_node_names_and_namespaces():
            if (name, ns) == own or (not include_hidden and name.startswith("_")):
                continue
            names.add(ns.rstrip("/") + "/" + name)
        return sorted(names)

    def topic_type(self, topic: str) -> str:
        for name, types in self.node.get_topic_names_and_types():
            if name == topic:
                if len(types) != 1:
                    raise CliError(f"topic {topic} has several types: {', '.join(types)}")
                return types[0]
        raise CliError(
            f"topic {topic} is not on the graph of ROS_DOMAIN_ID {self.domain} "
            "(is the team running? see `ltl-coord topic list`)"
        )


def compatible_qos(publisher_infos, replay_history: bool = True, depth: int | None = None):
    """A subscription profile that matches every publisher in `publisher_infos` (KEEP_LAST
    `depth`; default HISTORY_DEPTH for transient-local topics, 100 otherwise)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    profiles = [i.qos_profile for i in publisher_infos]
    reliable = bool(profiles) and all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    transient = (
        replay_history
        and bool(profiles)
        and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
    )
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth if depth is not None else (HISTORY_DEPTH if transient else 100),
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE,
    )


def describe_qos(profile) -> str:
    """Reliability, durability and, when discovery tells it, history: `RELIABLE, TRANSIENT_LOCAL`."""
    from rclpy.qos import HistoryPolicy

    parts = [profile.reliability.name, profile.durability.name]
    if profile.history == HistoryPolicy.KEEP_LAST:
        parts.append(f"KEEP_LAST ({profile.depth})")
    elif profile.history == HistoryPolicy.KEEP_ALL:
        parts.append("KEEP_ALL")
    return ", ".join(parts)


@contextmanager
def observer(requested_domain: int | None, name: str = "ltl_coord_cli") -> Iterator[Observer]:
    """A hidden node in its own rclpy context on the team's domain; shut down on exit."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from ltl_coord_cli.launch.dds import process_environment
    from ltl_coord_cli.launch.discovery import tool_environment

    domain = domain_id(requested_domain)
    context = rclpy.Context()
    # no rclpy signal handlers: Ctrl-C is a plain KeyboardInterrupt, so a recording is finished
    rclpy.init(context=context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    executor = SingleThreadedExecutor(context=context)
    # Fast DDS reads the discovery variables when the node's participant is created
    with process_environment(tool_environment(domain, os.environ)):
        node = rclpy.create_node(
            f"_{name}_{os.getpid()}", context=context, start_parameter_services=False, enable_rosout=False
        )
    executor.add_node(node)
    try:
        yield Observer(node, context, executor, domain)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
