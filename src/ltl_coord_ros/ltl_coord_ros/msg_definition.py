"""Full `.msg` definition text of a message type, with its dependencies, as rosbag2 stores it.

The MCAP `ros2` profile (schema encoding `ros2msg`) wants the type's own `.msg` text followed by
every type it uses, depth first, each once, introduced by a line of 80 `=` and `MSG: pkg/Type`
— the layout rosbag2's `LocalMessageDefinitionSource` writes and Foxglove / `mcap_ros2` read.
The `.msg` files are found under `share/<pkg>/msg/` of every prefix on AMENT_PREFIX_PATH.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

SEPARATOR = "=" * 80
PRIMITIVES = frozenset(
    {
        "bool",
        "byte",
        "char",
        "float32",
        "float64",
        "int8",
        "uint8",
        "int16",
        "uint16",
        "int32",
        "uint32",
        "int64",
        "uint64",
        "string",
        "wstring",
    }
)


class MsgDefinitionError(LookupError):
    """A `.msg` file is missing; the message names the type and where it was looked for."""


def _normalise(type_name: str) -> tuple[str, str]:
    parts = type_name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise MsgDefinitionError(f"not a message type name: {type_name!r} (expected pkg/msg/Type)")


def _prefixes() -> list[Path]:
    return [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]


def msg_file(package: str, name: str) -> Path:
    for prefix in _prefixes():
        candidate = prefix / "share" / package / "msg" / f"{name}.msg"
        if candidate.is_file():
            return candidate
    raise MsgDefinitionError(
        f"no {package}/msg/{name}.msg under AMENT_PREFIX_PATH ({os.environ.get('AMENT_PREFIX_PATH', '')!r})"
    )


def field_types(text: str, package: str) -> list[tuple[str, str]]:
    """(package, Type) of every non-primitive field type in `.msg` text, in order of appearance."""
    found = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        words = line.split()
        if len(words) < 2 or "=" in words[1] or (len(words) > 2 and words[2].startswith("=")):
            continue  # a constant: `type NAME=value` (constants are primitives)
        base = re.sub(r"\[.*\]$", "", words[0])  # strip [], [N], [<=N]
        base = re.sub(r"<=\d+$", "", base)  # bounded strings
        if base in PRIMITIVES:
            continue
        if "/" in base:
            found.append(_normalise(base))
        elif base == "Header":
            found.append(("std_msgs", "Header"))
        else:
            found.append((package, base))
    return found


def full_definition(type_name: str) -> str:
    """The concatenated definition of `pkg/msg/Type` (MsgDefinitionError if a file is missing)."""
    package, name = _normalise(type_name)
    root = msg_file(package, name).read_text(encoding="utf-8")
    parts = [root.rstrip("\n")]
    seen = {(package, name)}
    stack = list(reversed(field_types(root, package)))
    while stack:
        dep = stack.pop()
        if dep in seen:
            continue
        seen.add(dep)
        text = msg_file(*dep).read_text(encoding="utf-8")
        parts.append(f"{SEPARATOR}\nMSG: {dep[0]}/{dep[1]}\n{text.rstrip(chr(10))}")
        stack.extend(reversed(field_types(text, dep[0])))
    return "\n".join(parts) + "\n"
