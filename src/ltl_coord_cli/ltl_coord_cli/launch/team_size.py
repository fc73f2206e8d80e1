"""How large a ROS team this host can start: Fast DDS's participant limit on localhost.

Under `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST` Fast DDS discovers participants through a fixed
set of unicast ports per domain; measured on this project's machines, at most 32 participants of
one domain discover each other. A distributed run has one participant per agent, the simulator,
the orchestrator's observer and, with `--record`, the recorder.
"""

from __future__ import annotations

from ltl_coord_cli.errors import CliError

MAX_PARTICIPANTS = 32  # per ROS domain on localhost (Fast DDS, measured)


def ros_participants(agents: int, record: bool, foxglove: bool = False) -> int:
    """Participants of a distributed run of `agents` agents (plus the recorder and the live-view bridge)."""
    return agents + 2 + (1 if record else 0) + (1 if foxglove else 0)


def check_ros_team(agents: int, record: bool, foxglove: bool = False) -> None:
    """CliError before anything starts when the team needs more participants than the limit."""
    needed = ros_participants(agents, record, foxglove)
    if needed > MAX_PARTICIPANTS:
        most = MAX_PARTICIPANTS - ros_participants(0, record, foxglove)
        extra = (", recorder" if record else "") + (", live-view bridge" if foxglove else "")
        raise CliError(
            f"a ROS team of {agents} agents needs {needed} DDS participants ({agents} agents, "
            f"simulator, observer{extra}); Fast DDS on localhost "
            f"starts at most {MAX_PARTICIPANTS} per domain, so at most {most} agents: use "
            "--backend inprocess for larger teams"
        )
