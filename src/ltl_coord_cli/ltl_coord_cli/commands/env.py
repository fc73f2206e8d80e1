"""`ltl-coord env`: the environment a run would use (ROS distro, RMW, domain, discovery, versions)."""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import platform
import sys
import xml.etree.ElementTree as ET

from ltl_coord_core.package_share import PackageDataMissing, package_share

DISTRIBUTIONS = (
    "ros-jazzy-rclpy",
    "ros-rclpy",
    "ros-rmw-fastrtps-cpp",
    "ros-fastrtps",
    "ros-jazzy-common-interfaces",
    "numpy",
    "lark",
    "PyYAML",
    "matplotlib",
    "mcap",
    "mcap-ros2-support",
    "psutil",
    "pytest",
    "hypothesis",
    "colcon-core",
)
WORKSPACE_PACKAGES = (
    "ltl_coord_msgs",
    "ltl_coord_core",
    "ltl_coord_ros",
    "ltl_coord_agent",
    "ltl_coord_sim",
    "ltl_coord_cli",
)


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "env",
        help="print the ROS 2 / Python environment the project runs in",
        description="Print ROS distro, RMW, domain id, discovery range, Python and "
        "package versions of the environment set up by scripts/setup.",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.set_defaults(func=run)


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def _workspace_version(pkg: str) -> str:
    try:
        xml = package_share(pkg) / "package.xml"
        return ET.parse(xml).getroot().findtext("version") or "?"
    except (OSError, ET.ParseError, PackageDataMissing):
        return "missing"


def _workspace() -> str:
    """The install prefix the ltl-coord packages are found in (the colcon workspace's install/)."""
    try:
        return str(package_share("ltl_coord_core").parent.parent)
    except PackageDataMissing:
        return "not found"


def _rmw_identifier() -> str:
    try:
        from rclpy.utilities import get_rmw_implementation_identifier

        return get_rmw_implementation_identifier()
    except Exception as exc:  # the point of `env` is to report a broken environment, not crash
        return f"unavailable ({type(exc).__name__}: {exc})"


def collect() -> dict[str, object]:
    return {
        "ros_distro": os.environ.get("ROS_DISTRO", "unset"),
        "rmw_implementation": os.environ.get("RMW_IMPLEMENTATION", "unset (rclpy default)"),
        "rmw_loaded": _rmw_identifier(),
        "ros_domain_id": os.environ.get("ROS_DOMAIN_ID", "unset (0)"),
        "ros_automatic_discovery_range": os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "unset (SUBNET)"),
        "ros_static_peers": os.environ.get("ROS_STATIC_PEERS", ""),
        "python": f"{platform.python_implementation()} {platform.python_version()} ({sys.executable})",
        "platform": f"{platform.system()} {platform.release()} {platform.machine()}",
        "venv": os.environ.get("VIRTUAL_ENV", "none"),
        "workspace": _workspace(),
        "ament_prefix_path": os.environ.get("AMENT_PREFIX_PATH", ""),
        "packages": {d: _version(d) for d in DISTRIBUTIONS},
        "workspace_packages": {p: _workspace_version(p) for p in WORKSPACE_PACKAGES},
    }


def run(args: argparse.Namespace) -> int:
    info = collect()
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    width = 31
    for key, value in info.items():
        if isinstance(value, dict):
            print(f"{key}:")
            for name, version in value.items():
                print(f"  {name:<{width - 2}} {version}")
        else:
            print(f"{key:<{width}} {value}")
    return 0
