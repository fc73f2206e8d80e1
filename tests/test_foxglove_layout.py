"""docs/foxglove-layout.json: a Foxglove layout whose panels read topics the team really has.

Every topic a panel names must be one the live bridge advertises or the `--record` bag holds
(the names come from `ltl_coord_ros.qos` and the bridge's channel names), every message path must
name a field of that topic's message type, and the tiling must reference exactly the configured
panels.
"""

from __future__ import annotations

import json
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LAYOUT = ROOT / "docs" / "foxglove-layout.json"
AGENTS = (1, 2, 3, 4, 5)


def _topics_and_types() -> dict[str, object]:
    from geometry_msgs.msg import PoseArray
    from ltl_coord_viz.foxglove_bridge import EVENTS_LOG_CHANNEL, SCENE_CHANNEL
    from visualization_msgs.msg import MarkerArray

    from ltl_coord_msgs.msg import AgentStatus, GoalReached, MonitorStatus
    from ltl_coord_ros import qos

    known: dict[str, object] = {
        SCENE_CHANNEL: None,
        EVENTS_LOG_CHANNEL: None,
        qos.MONITOR_TOPIC: MonitorStatus,
        qos.EVENTS_TOPIC: GoalReached,
        qos.MARKERS_TOPIC: MarkerArray,
        qos.POSES_TOPIC: PoseArray,
    }
    known |= {qos.agent_topic(a, qos.STATUS_TOPIC): AgentStatus for a in AGENTS}
    return known


def _tiles(node: object) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert isinstance(node, dict) and {"first", "second", "direction"} <= set(node)
    return _tiles(node["first"]) + _tiles(node["second"])


def test_layout_panels_read_real_topics_and_fields():
    layout = json.loads(LAYOUT.read_text())
    config = layout["configById"]
    assert sorted(_tiles(layout["layout"])) == sorted(config)
    kinds = {panel_id.split("!")[0] for panel_id in config}
    assert {"3D", "Plot", "Log", "RawMessages"} <= kinds
    known = _topics_and_types()
    scene = config["3D!scene"]["topics"]
    assert scene["/scene"]["visible"] and scene["/team/markers"]["visible"]
    assert set(scene) <= set(known)
    assert config["Log!events"]["topicToRender"] in known
    assert config["RawMessages!events"]["topicPath"] in known
    plotted = set()
    for panel_id, panel in config.items():
        if not panel_id.startswith("Plot!"):
            continue
        for path in panel["paths"]:
            topic, field = path["value"].split(".", 1)
            msg_type = known[topic]
            assert msg_type is not None, path
            assert field in msg_type.get_fields_and_field_types(), path["value"]
            plotted.add(field)
    # the quantities of the paper's Figures 1-4 and the monitor
    assert {
        "goal_distance",
        "min_beta_con",
        "min_beta_col",
        "a_hat",
        "min_clearance",
        "max_edge_ratio",
    } <= plotted
