"""Session-wide test environment: localhost-only DDS discovery and a ROS_DOMAIN_ID of our own.

Every test session leases a free domain id (see ltl_coord_cli.launch.domain_lease), so two suites on one
host never cross-talk. Slow tests (marked `slow`) run only with --run-slow.
"""

from __future__ import annotations

import os

import pytest

from ltl_coord_cli.launch.domain_lease import acquire_domain_id

_LEASE = None


@pytest.fixture(scope="session")
def scenario():
    """The paper scenario (`scenarios/paper.yaml`); a module that needs another overrides it."""
    from ltl_coord_core.scenario import default_scenario_path, load_scenario

    return load_scenario(default_scenario_path())


@pytest.fixture(scope="session")
def plans(scenario):
    """The offline plan of every agent of `scenario`, agent id -> plan."""
    from ltl_coord_core.planning import plan_team

    return plan_team(scenario)


def pytest_addoption(parser):
    parser.addoption(
        "--run-slow",
        action="store_true",
        default=False,
        help="also run tests marked slow (realtime soak, long fuzz and translator runs)",
    )


def pytest_configure(config):
    global _LEASE
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_STATIC_PEERS", None)
    if _LEASE is None:
        _LEASE = acquire_domain_id()
    os.environ["ROS_DOMAIN_ID"] = str(_LEASE.domain_id)


def pytest_report_header(config):
    return (
        f"ltl-coord: ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')} "
        f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')} "
        f"RMW_IMPLEMENTATION={os.environ.get('RMW_IMPLEMENTATION', 'default')}"
    )


def pytest_collection_modifyitems(config, items):
    if config.getoption("--run-slow"):
        return
    skip_slow = pytest.mark.skip(reason="slow (opt-in): run with scripts/test --run-slow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip_slow)


def pytest_unconfigure(config):
    global _LEASE
    if _LEASE is not None:
        _LEASE.release()
        _LEASE = None
