"""The orchestrator's start call answered by a simulator that is not its team's: another team on
the same ROS_DOMAIN_ID, or an outsider. A reply without the team's tag does not count as started
(the orchestrator calls again until its own simulator answers, or names the impostor when the
start times out); a reply signed with the team key does."""

from __future__ import annotations

import os
import time

import pytest

from ltl_coord_cli.launch.observer import RunObserver
from ltl_coord_core.auth import tags
from ltl_coord_core.auth.keyfile import TeamKey
from ltl_coord_core.auth.tags import MessageAuth
from node_thread import NodeThread

pytestmark = pytest.mark.integration

TEAM = TeamKey(b"k" * 32, b"n" * 16)
OTHER = TeamKey(b"o" * 32, b"n" * 16)  # another team's key, the same nonce: only the key differs


class StartServer(NodeThread):
    """A `/simulator/start` server that always says started, its reply signed with `key` (None:
    the zero tag)."""

    def __init__(self, key: TeamKey | None) -> None:
        super().__init__("simulator")
        self.auth = MessageAuth(key)
        self.calls = 0

    def build(self, node) -> None:
        from ltl_coord_msgs.srv import Start
        from ltl_coord_ros import qos
        from ltl_coord_ros.team_auth import signed_message

        def on_start(_request, response):
            self.calls += 1
            response.success = True
            response.message = "started"
            return signed_message(self.auth, tags.STARTED, response)

        node.create_service(Start, qos.START_SERVICE, on_start)


def _first_answer(observer: RunObserver, timeout: float = 30.0) -> tuple[bool, str]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        started, message = observer.request_start(timeout=5.0)
        if message != "start service not available yet":
            return started, message
        observer.spin(0.05)
    raise AssertionError("the start server was not discovered")


@pytest.mark.parametrize(
    ("server_key", "expected"),
    [
        (None, (False, "1 replies refused (unsigned)")),
        (OTHER, (False, "1 replies refused (bad_tag)")),
        (TEAM, (True, "started")),
    ],
)
def test_a_start_reply_counts_only_with_the_teams_tag(server_key, expected):
    server = StartServer(server_key)
    server.start()
    assert server.ready.wait(30.0)
    observer = RunObserver(int(os.environ["ROS_DOMAIN_ID"]), TEAM)
    try:
        started, message = _first_answer(observer)
    finally:
        observer.close()
        server.stop.set()
        server.join(30.0)
    assert server.calls == 1
    ok, prefix = expected
    assert started is ok and message.startswith(prefix), message
    if not ok:
        domain = os.environ["ROS_DOMAIN_ID"]
        assert message.endswith(f"another simulator answers /simulator/start on ROS_DOMAIN_ID={domain}")
