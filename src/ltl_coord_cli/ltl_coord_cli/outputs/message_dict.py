"""Generic conversion of any rosidl Python message to plain Python data, and type lookup by name.

`rosidl_runtime_py` (which ros2cli uses for this) is not on PyPI, so the CLI carries this small
equivalent: it walks `get_fields_and_field_types()` recursively.
"""

from __future__ import annotations

import importlib
from typing import Any

import numpy as np


def message_to_dict(msg: Any) -> dict[str, Any]:
    """Every field of `msg`, in declaration order, as dicts/lists/str/int/float/bool."""
    return {name: _value_to_plain(getattr(msg, name)) for name in msg.get_fields_and_field_types()}


def _value_to_plain(value: Any) -> Any:
    if hasattr(value, "get_fields_and_field_types"):
        return message_to_dict(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (list, tuple)) or type(value).__name__ == "array":
        return [_value_to_plain(v) for v in value]
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, np.generic):
        return value.item()
    return value


def get_message_class(type_name: str) -> type:
    """`pkg/msg/Type` or `pkg/Type` -> the Python message class; ValueError naming the problem."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts):
        raise ValueError(f"not a message type name: {type_name!r} (expected pkg/msg/Type)")
    package, kind, name = parts
    try:
        module = importlib.import_module(f"{package}.{kind}")
    except ImportError as exc:
        raise ValueError(f"message package {package!r} is not installed ({exc})") from exc
    try:
        return getattr(module, name)
    except AttributeError:
        raise ValueError(f"package {package!r} has no message {name!r}") from None
