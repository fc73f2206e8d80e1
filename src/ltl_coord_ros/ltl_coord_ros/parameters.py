"""Declaring read-only node parameters with descriptors (type, range, description), one call each."""

from __future__ import annotations

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.node import Node

MODES = ("lockstep", "realtime")  # the run modes every node takes as parameter `mode`


def float_param(node: Node, name: str, default: float, description: str, lo: float, hi: float) -> float:
    node.declare_parameter(
        name,
        default,
        ParameterDescriptor(
            type=ParameterType.PARAMETER_DOUBLE,
            read_only=True,
            description=description,
            floating_point_range=[FloatingPointRange(from_value=lo, to_value=hi, step=0.0)],
        ),
    )
    return float(node.get_parameter(name).value)


def int_param(node: Node, name: str, default: int, description: str, lo: int, hi: int) -> int:
    node.declare_parameter(
        name,
        default,
        ParameterDescriptor(
            type=ParameterType.PARAMETER_INTEGER,
            read_only=True,
            description=description,
            integer_range=[IntegerRange(from_value=lo, to_value=hi, step=1)],
        ),
    )
    return int(node.get_parameter(name).value)


def string_param(node: Node, name: str, default: str, description: str, constraints: str = "") -> str:
    node.declare_parameter(
        name,
        default,
        ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING,
            read_only=True,
            description=description,
            additional_constraints=constraints,
        ),
    )
    return str(node.get_parameter(name).value)


def bool_param(node: Node, name: str, default: bool, description: str) -> bool:
    node.declare_parameter(
        name,
        default,
        ParameterDescriptor(type=ParameterType.PARAMETER_BOOL, read_only=True, description=description),
    )
    return bool(node.get_parameter(name).value)


def mode_param(node: Node, description: str) -> str:
    """Parameter `mode`, one of `MODES` (ValueError naming the parameter otherwise)."""
    mode = string_param(node, "mode", "lockstep", description, "one of: " + ", ".join(MODES))
    if mode not in MODES:
        raise ValueError(f"parameter mode: {mode!r} is not one of {', '.join(MODES)}")
    return mode
