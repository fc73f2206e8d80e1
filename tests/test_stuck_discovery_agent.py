"""An agent whose discovery matched only part of the simulator's endpoints joins again with a new
participant, and goes on once everything is matched.

A stand-in simulator offers the observation and restore writers and the resume reader but no
control reader (what a stuck discovery looked like under the discovery server: the agent never
matched the simulator's control reader). The agent renews its participant after `stuck_discovery.team_wait`;
once the stand-in adds the control reader, the renewed agent sends its resume request."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

RENEWED = "joining again with a new participant (renewal 1)"


def _wait(cond, what: str, spin, proc: subprocess.Popen, log: Path, timeout: float = 90.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert proc.poll() is None, f"the agent exited ({proc.returncode}):\n{log.read_text()}"
        assert time.monotonic() < deadline, f"{what} not seen within {timeout:g} s:\n{log.read_text()}"
        spin()


def test_a_partly_matched_agent_renews_its_participant_then_asks_to_resume(scenario, tmp_path):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from ltl_coord_cli.launch.node_commands import agent_command
    from ltl_coord_msgs.msg import ControlInput, Observation, ResumeRequest
    from ltl_coord_msgs.msg import Restore as RestoreMsg
    from ltl_coord_ros import qos

    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("stand_in", namespace="/agent_1", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    observation_qos, command_qos = qos.per_step("lockstep")
    requests: list[ResumeRequest] = []
    node.create_publisher(Observation, qos.OBSERVATION_TOPIC, observation_qos)
    node.create_publisher(RestoreMsg, qos.RESTORE_TOPIC, qos.RESUME)
    node.create_subscription(ResumeRequest, qos.RESUME_TOPIC, requests.append, qos.RESUME)
    log = tmp_path / "agent_1.log"
    with open(log, "w") as out:
        proc = subprocess.Popen(
            agent_command(1, Path(scenario.path)), stdout=out, stderr=subprocess.STDOUT, env=dict(os.environ)
        )
    try:

        def spin() -> None:
            executor.spin_once(timeout_sec=0.1)

        _wait(lambda: RENEWED in log.read_text(), "the renewal", spin, proc, log)
        assert "not matched yet from this side: control reader" in log.read_text()
        assert not requests  # nothing asked while the control reader was unmatched
        node.create_subscription(ControlInput, qos.CONTROL_TOPIC, lambda m: None, command_qos)
        _wait(lambda: bool(requests), "a resume request", spin, proc, log)
        assert requests[0].agent_id == 1
        # one process all along: the renewal is inside it
        assert proc.poll() is None
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            proc.wait(timeout=30)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
