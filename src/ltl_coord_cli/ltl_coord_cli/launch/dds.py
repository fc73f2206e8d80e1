"""The Fast DDS profile of every node an orchestrator starts (and of its own observer node).

The packaged `ltl_coord_ros/fastdds/team.xml` (faster participant discovery, nothing else; see the
file) as both profile variables; a user's own profile file wins.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from contextlib import contextmanager
from pathlib import Path

DDS_PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def team_profile() -> Path:
    """The packaged Fast DDS profile of an orchestrated team (`ltl_coord_ros/fastdds/team.xml`)."""
    from importlib import resources

    return Path(str(resources.files("ltl_coord_ros") / "fastdds" / "team.xml"))


def dds_environment(env: Mapping[str, str]) -> dict[str, str]:
    """The Fast DDS variables to add to `env` for a team's nodes: the team profile as both profile
    variables (Fast DDS 2.x reads FASTRTPS_..., 3.x FASTDDS_...), none when the user set either
    (their profile is kept whole)."""
    if any(env.get(k, "").strip() for k in DDS_PROFILE_VARIABLES):
        return {}
    path = str(team_profile())
    return {k: path for k in DDS_PROFILE_VARIABLES}


@contextmanager
def process_environment(updates: Mapping[str, str]):
    """`updates` in os.environ for the block (Fast DDS reads its profile variables when this
    process creates its first participant), then the previous values."""
    previous = {k: os.environ.get(k) for k in updates}
    os.environ.update(updates)
    try:
        yield
    finally:
        for k, v in previous.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
