"""The Fast DDS profile of orchestrated teams: set for the nodes unless the user set a profile file,
discovery-only (no transport, so the discovery range keeps its meaning), and accepted by Fast DDS
(like the benchmark-only profiles of `bench messaging`)."""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from ltl_coord_cli.launch.dds import DDS_PROFILE_VARIABLES, dds_environment, team_profile

NS = "{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}"
BENCH_PROFILES = Path(__file__).resolve().parent.parent / "src/ltl_coord_cli/ltl_coord_cli/bench/fastdds"


def test_team_profile_is_set_for_both_variables_when_the_user_set_none():
    env = dds_environment({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    assert set(env) == set(DDS_PROFILE_VARIABLES)
    assert all(Path(v) == team_profile() for v in env.values())
    assert team_profile().is_file()


@pytest.mark.parametrize("variable", DDS_PROFILE_VARIABLES)
def test_a_profile_file_set_by_the_user_is_kept(variable):
    assert dds_environment({variable: "/home/me/my_profile.xml"}) == {}


def test_blank_user_value_counts_as_unset():
    assert set(dds_environment({DDS_PROFILE_VARIABLES[0]: "  "})) == set(DDS_PROFILE_VARIABLES)


def test_team_profile_configures_discovery_only():
    root = ET.parse(team_profile()).getroot()
    tags = {el.tag.removeprefix(NS) for el in root.iter()}
    # no transport and no endpoint QoS: transports, locators and QoS stay the rmw's
    assert not tags & {"transport_descriptors", "userTransports", "useBuiltinTransports", "data_writer"}
    assert not tags & {"data_reader", "metatrafficUnicastLocatorList", "initialPeersList"}
    participants = root.findall(f"{NS}profiles/{NS}participant")
    assert len(participants) == 1 and participants[0].get("is_default_profile") == "true"
    announcements = participants[0].find(
        f"{NS}rtps/{NS}builtin/{NS}discovery_config/{NS}initialAnnouncements"
    )
    assert announcements is not None
    count = int(announcements.findtext(f"{NS}count") or 0)
    period = int(announcements.findtext(f"{NS}period/{NS}nanosec") or 0) * 1e-9  # [s]
    # the initial announcements reach the first periodic one (Fast DDS default period 3 s)
    assert count * period >= 3.0 - 1e-9


@pytest.mark.integration
@pytest.mark.parametrize(
    "profile",
    [team_profile(), BENCH_PROFILES / "shm_only.xml", BENCH_PROFILES / "data_sharing.xml"],
    ids=lambda p: p.name,
)
def test_fast_dds_accepts_the_profile(profile):
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    for key in DDS_PROFILE_VARIABLES:
        env[key] = str(profile)
    code = "import rclpy; rclpy.init(); n = rclpy.create_node('profile_check'); n.destroy_node(); print('ok')"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=env)
    assert proc.returncode == 0 and "ok" in proc.stdout, proc.stderr
    assert "XMLPARSER" not in proc.stderr and "Error" not in proc.stderr, proc.stderr
