"""Full `.msg` definitions for MCAP schemas: field-type parsing (arrays, bounded strings,
constants, relative and Header names) and the concatenated layout rosbag2 writes."""

from __future__ import annotations

import os

import pytest

from ltl_coord_ros.msg_definition import SEPARATOR, MsgDefinitionError, field_types, full_definition

TEXT = """\
# comment geometry_msgs/Point ignored
uint8 MODE_ACTIVE=1
int64 NO_EVENT = -1
string NAME="a # b"
Header header
PlanStep[] prefix
geometry_msgs/Point[3] corners
geometry_msgs/msg/Vector3 force
string<=10 short
string[<=5] few
float64[] values  # trailing comment Foo
"""


def test_field_types_skip_primitives_constants_and_comments():
    assert field_types(TEXT, "ltl_coord_msgs") == [
        ("std_msgs", "Header"),
        ("ltl_coord_msgs", "PlanStep"),
        ("geometry_msgs", "Point"),
        ("geometry_msgs", "Vector3"),
    ]


@pytest.mark.skipif(not os.environ.get("AMENT_PREFIX_PATH"), reason="needs the ROS environment")
def test_full_definition_lists_each_dependency_once_depth_first():
    text = full_definition("ltl_coord_msgs/msg/Plan")
    headers = [line for line in text.splitlines() if line.startswith("MSG: ")]
    # Plan: Header (-> Time), PlanStep (-> Point); each type once, in first-use order
    assert headers == [
        "MSG: std_msgs/Header",
        "MSG: builtin_interfaces/Time",
        "MSG: ltl_coord_msgs/PlanStep",
        "MSG: geometry_msgs/Point",
    ]
    assert text.count(SEPARATOR + "\nMSG: ") == 4
    assert text.startswith("# An agent's plan")


def test_unknown_type_names_the_problem():
    with pytest.raises(MsgDefinitionError, match=r"no nosuch_msgs/msg/Thing.msg"):
        full_definition("nosuch_msgs/msg/Thing")
    with pytest.raises(MsgDefinitionError, match="not a message type name"):
        full_definition("justaname")
