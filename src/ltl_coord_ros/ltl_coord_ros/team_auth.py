"""The team key on the wire: signed publishing, checked receiving, refused messages counted and
their publishers named.

A node builds one `TeamAuth` from its `team_key_file` parameter (empty: authentication off, said
once in the log). Every protected message is published as bytes with its tag set
(`publish_bytes` for the `cdr_wire` per-step messages, `publish` for message objects) and taken
with a raw subscription: `accept` checks the tag of exactly the received bytes and counts a
refusal per topic and reason (`ltl_coord_core.auth.rejections`); `fresh` refuses an older step of
the same sender (a replay). Jazzy's message info has no publisher GID, so at the first refusal
on a topic, and whenever a publisher appears on it after that, the topic's publishers are logged
with node name and GID: the team's own are the expected ones, any other is who is talking. The
graph is asked at most once per `NAME_PERIOD` per topic: a flood of forgeries is counted, not
answered with a graph query per message. A service request (the simulator's start call) is
checked by its serialization (`accept_call`); its refusals are counted under the service's name.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message

from ltl_coord_core.auth.keyfile import TeamKey, read_key_file
from ltl_coord_core.auth.rejections import Rejections
from ltl_coord_core.auth.tags import REPLAY, MessageAuth, StepWindow
from ltl_coord_ros.parameters import string_param

NAME_PERIOD = 1.0  # [s] wall between two looks at one topic's publishers


def key_param(node: Node) -> TeamKey | None:
    """Parameter `team_key_file` read and checked (`KeyFileError`, a ValueError, otherwise)."""
    path = string_param(
        node,
        "team_key_file",
        "",
        "Team key file (ltl-coord keys new FILE; mode 0600): every protected message is signed and "
        "checked with it. Empty: no authentication",
    )
    return read_key_file(path) if path else None


def signed_message(auth: MessageAuth, kind: str, msg: Any) -> Any:
    """A copy of message object `msg` with its tag set (a service request; unchanged when off)."""
    if not auth.enabled:
        return msg
    return deserialize_message(auth.sign(kind, serialize_message(msg)), type(msg))


def refusal(auth: MessageAuth, kind: str, msg: Any) -> str | None:
    """Why message object `msg` (a service reply) is refused, None when it carries the tag."""
    return auth.check(kind, serialize_message(msg)) if auth.enabled else None


def _node_of(info: Any) -> str:
    return info.node_namespace.rstrip("/") + "/" + info.node_name if info.node_name else "?"


def _gid(gid: Any) -> str:
    return ".".join(f"{b:02x}" for b in gid)


class TeamAuth:
    def __init__(
        self, node: Node, key: TeamKey | None, on_refused: Callable[[str, str], None] | None = None
    ) -> None:
        self.node = node
        self.auth = MessageAuth(key)
        self.rejections = Rejections()
        self.steps = StepWindow()
        self.on_refused = on_refused  # (topic, reason) after counting (`--strict` stops the run)
        self._named: dict[str, set[str]] = {}  # topic -> publisher GIDs already logged
        self._looked: dict[str, float] = {}  # topic -> monotonic time of the last look [s]
        if key is None:
            node.get_logger().warn("no team_key_file: messages are neither signed nor checked")

    @property
    def enabled(self) -> bool:
        return self.auth.enabled

    def publish_bytes(self, kind: str, pub: Any, buf: bytes) -> None:
        pub.publish(self.auth.sign(kind, buf))

    def publish(self, kind: str, pub: Any, msg: Any) -> None:
        """A message object, serialized and signed (as it is when off)."""
        pub.publish(self.auth.sign(kind, serialize_message(msg)) if self.auth.enabled else msg)

    def accept(self, kind: str, topic: str, buf: bytes) -> bool:
        """True when `buf` carries the team's tag; else counted, its publishers named, False."""
        reason = self.auth.check(kind, buf)
        if reason is None:
            return True
        self.refuse(topic, reason)
        return False

    def accept_call(self, kind: str, service: str, request: Any) -> bool:
        """A service request (rclpy hands it over decoded): its serialization is the bytes its
        caller tagged (`signed_message`); a refusal is counted under the service's name."""
        if not self.auth.enabled:
            return True
        reason = self.auth.check(kind, serialize_message(request))
        if reason is None:
            return True
        self.refuse(service, reason, service=True)
        return False

    def fresh(self, kind: str, topic: str, sender: int, step: int) -> bool:
        """False (counted as a replay) when `step` is older than one accepted from `sender`."""
        if not self.auth.enabled or not self.steps.replayed(kind, sender, step):
            return True
        self.refuse(topic, REPLAY)
        return False

    def decode(self, kind: str, topic: str, buf: bytes, msg_type: Any) -> Any | None:
        """A typed protected message from its bytes, None when refused."""
        return deserialize_message(buf, msg_type) if self.accept(kind, topic, buf) else None

    def refuse(self, name: str, reason: str, service: bool = False) -> None:
        """Counted under topic or service `name`, reported (`_report`), then `on_refused`."""
        self.rejections.add(name, reason)
        self._report(name, reason, service)
        if self.on_refused is not None:
            self.on_refused(name, reason)

    def _report(self, name: str, reason: str, service: bool) -> None:
        """At most once per `NAME_PERIOD` per name: a topic's publishers are logged when one is
        new; a service's refused call is logged plainly (rclpy gives its callback no caller GID)."""
        now = time.monotonic()
        if now - self._looked.get(name, -NAME_PERIOD) < NAME_PERIOD:
            return
        self._looked[name] = now
        so_far = f"{reason}; {self.rejections.total} refused so far"
        if service:
            self.node.get_logger().error(f"refused a call of {name} ({so_far})")
            return
        seen = self._named.setdefault(name, set())
        infos = self.node.get_publishers_info_by_topic(name)
        new = [i for i in infos if _gid(i.endpoint_gid) not in seen]
        if not new:
            return
        seen.update(_gid(i.endpoint_gid) for i in new)
        who = ", ".join(f"{_node_of(i)} (gid {_gid(i.endpoint_gid)})" for i in infos)
        self.node.get_logger().error(f"refused a message on {name} ({so_far}); its publishers: {who}")
