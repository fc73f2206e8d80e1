"""Foxglove bridge node: serves a running team to Foxglove over the Foxglove WebSocket protocol.

Its own process (started by `ltl-coord run --foxglove`), so it never slows the lockstep run: it
only subscribes, best-effort where the topic allows it (`/team/poses`, `/monitor`,
`/agent_<id>/status`), keeps the newest serialized sample of each (raw subscriptions: nothing
is deserialized per step) and serves them with foxglove-sdk's server: at most `rate` scene
updates and monitor samples per wall second, and only while a client is subscribed.

Channels (what a Foxglove client sees):
- `/scene` (`foxglove.SceneUpdate`, JSON): agents, points of interest, the active agent's goal,
  sensing edges and initial edges coloured by margin (`ltl_coord_core.scene`);
- `/events_log` (`foxglove.Log`, JSON): one entry per goal event;
- `/monitor`, `/events`, `/agent_<id>/status`, `/agent_<id>/plan`: the ROS messages as they are
  (CDR, `ros2msg` schema), so Foxglove's plots and raw-message panels read every field.

Parameters: `scenario` (path, required), `host` (default 127.0.0.1), `port` (default 8765),
`rate` (scene updates per wall second, default 20).
"""

from __future__ import annotations

import functools
import json
import sys
from dataclasses import dataclass
from typing import Any

import foxglove
import numpy as np
import rclpy
from geometry_msgs.msg import PoseArray
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message

from ltl_coord_core.scenario import load_scenario
from ltl_coord_core.scene import (
    LOG_SCHEMA,
    SCENE_UPDATE_SCHEMA,
    TeamLayout,
    TeamSnapshot,
    log_entry,
    scene_update,
)
from ltl_coord_msgs.msg import AgentStatus, GoalReached, MonitorStatus, Plan
from ltl_coord_ros import qos
from ltl_coord_ros.msg_definition import full_definition
from ltl_coord_ros.spinning import spin_until_done

SCENE_CHANNEL = "/scene"
EVENTS_LOG_CHANNEL = "/events_log"
# best-effort readers of reliable publishers: the publisher never waits for this node's acknowledgements
BEST_EFFORT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)


@dataclass(frozen=True)
class BridgeParameters:
    scenario: str
    host: str
    port: int
    rate: float  # scene updates per wall second [1/s]


def declare_parameters(node: Node) -> BridgeParameters:
    node.declare_parameter(
        "scenario",
        "",
        ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING, description="scenario YAML file of the run", read_only=True
        ),
    )
    node.declare_parameter(
        "host",
        "127.0.0.1",
        ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING,
            description="address the WebSocket server binds to",
            read_only=True,
        ),
    )
    node.declare_parameter(
        "port",
        8765,
        ParameterDescriptor(
            type=ParameterType.PARAMETER_INTEGER,
            description="TCP port of the WebSocket server",
            integer_range=[IntegerRange(from_value=1, to_value=65535, step=1)],
            read_only=True,
        ),
    )
    node.declare_parameter(
        "rate",
        20.0,
        ParameterDescriptor(
            type=ParameterType.PARAMETER_DOUBLE,
            description="scene updates per wall second [1/s]",
            floating_point_range=[FloatingPointRange(from_value=0.1, to_value=200.0, step=0.0)],
            read_only=True,
        ),
    )
    params = BridgeParameters(
        scenario=str(node.get_parameter("scenario").value),
        host=str(node.get_parameter("host").value),
        port=int(node.get_parameter("port").value),
        rate=float(node.get_parameter("rate").value),
    )
    if not params.scenario:
        raise ValueError("parameter 'scenario' is required (the run's scenario YAML file)")
    return params


def _seconds(stamp: Any) -> float:
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def _ros_channel(topic: str, type_name: str) -> foxglove.Channel:
    schema = foxglove.Schema(name=type_name, encoding="ros2msg", data=full_definition(type_name).encode())
    return foxglove.Channel(topic, schema=schema, message_encoding="cdr")


def _json_channel(topic: str, name: str, schema: dict[str, Any]) -> foxglove.Channel:
    return foxglove.Channel(
        topic,
        schema=foxglove.Schema(name=name, encoding="jsonschema", data=json.dumps(schema).encode()),
        message_encoding="json",
    )


class FoxgloveBridge(Node):
    def __init__(self) -> None:
        super().__init__("foxglove_bridge")
        self.params = declare_parameters(self)
        scenario = load_scenario(self.params.scenario)
        agents = scenario.agents
        self.ids = tuple(a.id for a in agents)
        self.layout = TeamLayout.of(
            self.ids,
            np.array([a.radius for a in agents]),
            np.array([a.d_con for a in agents]),
            dict(scenario.points),
            np.array([a.initial_position for a in agents]),
        )
        self.server = foxglove.start_server(name="ltl-coord", host=self.params.host, port=self.params.port)
        self.scene_channel = _json_channel(SCENE_CHANNEL, "foxglove.SceneUpdate", SCENE_UPDATE_SCHEMA)
        self.log_channel = _json_channel(EVENTS_LOG_CHANNEL, "foxglove.Log", LOG_SCHEMA)
        self.monitor_channel = _ros_channel(qos.MONITOR_TOPIC, "ltl_coord_msgs/msg/MonitorStatus")
        self.events_channel = _ros_channel(qos.EVENTS_TOPIC, "ltl_coord_msgs/msg/GoalReached")
        self.status_channels = {
            a: _ros_channel(qos.agent_topic(a, qos.STATUS_TOPIC), "ltl_coord_msgs/msg/AgentStatus")
            for a in self.ids
        }
        self.plan_channels = {
            a: _ros_channel(qos.agent_topic(a, qos.PLAN_TOPIC), "ltl_coord_msgs/msg/Plan") for a in self.ids
        }
        # latest serialized samples (raw subscriptions: nothing is deserialized per step)
        self.poses_raw: bytes | None = None
        self.poses_new = False
        self.monitor_raw: bytes | None = None
        self.status_raw: dict[int, bytes] = {}
        self.scenes_sent = 0
        self.create_subscription(
            PoseArray,
            qos.POSES_TOPIC,
            self._on_poses,
            qos.OBSERVER,
            raw=True,
            event_callbacks=qos.NO_SUB_EVENTS,
        )
        self.create_subscription(
            MonitorStatus,
            qos.MONITOR_TOPIC,
            self._on_monitor,
            qos.OBSERVER,
            raw=True,
            event_callbacks=qos.NO_SUB_EVENTS,
        )
        self.create_subscription(
            GoalReached, qos.EVENTS_TOPIC, self._on_event, qos.EVENTS, event_callbacks=qos.NO_SUB_EVENTS
        )
        for a in self.ids:
            self.create_subscription(
                AgentStatus,
                qos.agent_topic(a, qos.STATUS_TOPIC),
                functools.partial(self._on_status, a),
                BEST_EFFORT,
                raw=True,
                event_callbacks=qos.NO_SUB_EVENTS,
            )
            self.create_subscription(
                Plan,
                qos.agent_topic(a, qos.PLAN_TOPIC),
                self._on_plan,
                qos.PLAN,
                event_callbacks=qos.NO_SUB_EVENTS,
            )
        self.create_timer(1.0 / self.params.rate, self._tick)
        self.get_logger().info(f"Foxglove WebSocket server on ws://{self.params.host}:{self.server.port}")

    # -- incoming (cheap: store, forward raw ROS messages only to subscribed clients) -----------------

    def _on_poses(self, raw: bytes) -> None:
        self.poses_raw = raw
        self.poses_new = True

    def _on_monitor(self, raw: bytes) -> None:
        self.monitor_raw = raw

    def _on_status(self, agent_id: int, raw: bytes) -> None:
        self.status_raw[agent_id] = raw
        channel = self.status_channels[agent_id]
        if channel.has_sinks():
            channel.log(raw)

    def _on_plan(self, msg: Plan) -> None:
        channel = self.plan_channels.get(int(msg.agent_id))
        if channel is not None:
            channel.log(serialize_message(msg))

    def _on_event(self, msg: GoalReached) -> None:
        self.events_channel.log(serialize_message(msg))
        p = msg.position
        self.log_channel.log(
            json.dumps(
                log_entry(
                    _seconds(msg.header.stamp),
                    int(msg.turn),
                    int(msg.agent_id),
                    str(msg.point),
                    tuple(msg.services),
                    np.array([p.x, p.y, p.z]),
                )
            ).encode()
        )

    # -- outgoing scene ------------------------------------------------------------------------------

    def snapshot(self) -> TeamSnapshot | None:
        """The team as last received (None before the first poses)."""
        if self.poses_raw is None:
            return None
        poses = deserialize_message(self.poses_raw, PoseArray)
        if len(poses.poses) != len(self.ids):
            return None
        t = _seconds(poses.header.stamp)
        x = np.array([[p.position.x, p.position.y, p.position.z] for p in poses.poses])
        statuses = [deserialize_message(raw, AgentStatus) for raw in self.status_raw.values()]
        active = [s for s in statuses if s.mode == AgentStatus.MODE_ACTIVE]
        goal = None
        active_id = None
        if active:
            latest = max(active, key=lambda s: _seconds(s.header.stamp))
            active_id = int(latest.agent_id)
            g = latest.goal_position
            goal = np.array([g.x, g.y, g.z])
        step = None
        braked: frozenset[int] = frozenset()
        if self.monitor_raw is not None:
            monitor = deserialize_message(self.monitor_raw, MonitorStatus)
            braked = frozenset(int(a) for a in monitor.braked_agents)  # the newest the simulator said
            if _seconds(monitor.header.stamp) == t:
                step = int(monitor.step)
        return TeamSnapshot(time=t, step=step, positions=x, active_id=active_id, goal=goal, braked_ids=braked)

    def _tick(self) -> None:
        """At most `rate` times per wall second: the newest scene and monitor sample, if a client
        subscribed to them."""
        if self.monitor_raw is not None and self.monitor_channel.has_sinks():
            self.monitor_channel.log(self.monitor_raw)
        if not self.poses_new or not self.scene_channel.has_sinks():
            return
        snap = self.snapshot()
        if snap is None:
            return
        self.poses_new = False
        self.scene_channel.log(json.dumps(scene_update(self.layout, snap)).encode())
        self.scenes_sent += 1

    def close(self) -> None:
        self.server.stop()


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = FoxgloveBridge()
        spin_until_done(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, OSError, RuntimeError) as exc:
        print(f"foxglove_bridge: error: {exc}", file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.get_logger().info(f"scene updates sent: {node.scenes_sent}")
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
