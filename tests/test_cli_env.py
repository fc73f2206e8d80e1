"""`scripts/ltl-coord env` runs through the real wrapper and reports the environment."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_env_json_reports_distro_rmw_domain_and_versions():
    env = dict(os.environ, ROS_DOMAIN_ID="117")
    proc = subprocess.run(
        [str(ROOT / "scripts" / "ltl-coord"), "env", "--json"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    assert info["ros_distro"] == "jazzy"
    assert info["rmw_loaded"] == "rmw_fastrtps_cpp"
    assert info["ros_domain_id"] == "117"
    assert info["ros_automatic_discovery_range"] == "LOCALHOST"
    assert info["python"].startswith("CPython 3.11")
    lock = (ROOT / "requirements" / "lock.txt").read_text()
    assert f"ros-jazzy-rclpy=={info['packages']['ros-jazzy-rclpy']}" in lock
    assert f"numpy=={info['packages']['numpy']}" in lock


def test_every_subcommand_has_help():
    from ltl_coord_cli.commands import COMMANDS

    for name in COMMANDS:
        proc = subprocess.run(
            [str(ROOT / "scripts" / "ltl-coord"), name, "--help"], capture_output=True, text=True, timeout=120
        )
        assert proc.returncode == 0, f"{name} --help failed: {proc.stderr}"
        assert "usage: ltl-coord " + name in proc.stdout
