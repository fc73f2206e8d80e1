"""How large a ROS team this host can start: the participant limit of the discovery, and memory.

Participants: a distributed run has one DDS participant per agent, the simulator, the
orchestrator's observer and, with `--record`, the recorder, with `--foxglove` the bridge.

- `localhost` discovery (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST): Fast DDS announces every
  participant to a fixed set of unicast ports of 127.0.0.1; measured on this project's machines,
  at most 32 participants of one domain discover each other;
- the discovery server, `subnet` and `static`: no such port set. What binds is the domain's port
  block of Fast DDS's port mapping: participant p of domain d takes the unicast ports
  7400 + 250 d + 10 + 2 p and + 11 + 2 p, so past p = 119 they run into domain d + 1's block
  (another run's leased domain): at most 120 participants per domain.

Memory: each process of the team (agents, simulator, bridge) holds about `PROCESS_RSS` resident
(measured: the RSS of a 50-agent lockstep team's processes, see docs/benchmarks.md); the team is
refused when that times its processes exceeds the memory the kernel reports available.
"""

from __future__ import annotations

from ltl_coord_cli.errors import CliError

LOCALHOST_PARTICIPANTS = 32  # per ROS domain, localhost discovery (Fast DDS, measured)
DOMAIN_PARTICIPANTS = 120  # per ROS domain, any other discovery (Fast DDS port mapping)
PROCESS_RSS = 100 * 2**20  # [B] resident memory of one team process (agent ~80 MiB, simulator ~95 MiB)


STARTUP_TIMEOUT = 60.0  # [s] wall: a team's nodes discovered and matched, teams up to 30 agents
STARTUP_PER_AGENT = 2.0  # [s] wall more per agent beyond 30


def startup_timeout(agents: int) -> float:
    """[s] wall the start of a team of `agents` may take: every process needs 0.6-0.8 s of CPU to
    be ready (docs/benchmarks.md), so on 2 busy cores a large team takes long; measured, a
    50-agent team started in about 55 s at load 16-34, once not within 60 s."""
    return STARTUP_TIMEOUT + STARTUP_PER_AGENT * max(0, agents - 30)


def participant_limit(discovery: str) -> int:
    """Participants of one domain that discover each other under `discovery`."""
    return LOCALHOST_PARTICIPANTS if discovery == "localhost" else DOMAIN_PARTICIPANTS


def ros_participants(agents: int, record: bool, foxglove: bool = False) -> int:
    """Participants of a distributed run of `agents` agents (plus the recorder and the live-view bridge)."""
    return agents + 2 + (1 if record else 0) + (1 if foxglove else 0)


def available_memory() -> int | None:
    """[B] MemAvailable of /proc/meminfo; None when the kernel does not tell."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def check_ros_team(
    agents: int,
    record: bool,
    foxglove: bool = False,
    discovery: str = "localhost",
    available: int | None = None,
) -> None:
    """CliError before anything starts when the team needs more participants than `discovery`
    reaches, or more memory than is `available` [B] (default: the kernel's MemAvailable)."""
    needed = ros_participants(agents, record, foxglove)
    limit = participant_limit(discovery)
    extra = (", recorder" if record else "") + (", live-view bridge" if foxglove else "")
    if needed > limit:
        most = limit - ros_participants(0, record, foxglove)
        why = (
            "Fast DDS on localhost starts"
            if discovery == "localhost"
            else "Fast DDS's port mapping (250 ports per domain) leaves room for"
        )
        hint = (
            "--discovery server (or auto) or --backend inprocess for larger teams"
            if discovery == "localhost"
            else "--backend inprocess for larger teams"
        )
        raise CliError(
            f"a ROS team of {agents} agents needs {needed} DDS participants ({agents} agents, "
            f"simulator, observer{extra}); {why} at most {limit} per domain, so at most {most} "
            f"agents: use {hint}"
        )
    free = available_memory() if available is None else available
    processes = agents + 1 + (1 if foxglove else 0)
    if free is not None and processes * PROCESS_RSS > free:
        most = max(0, free // PROCESS_RSS - 1 - (1 if foxglove else 0))
        raise CliError(
            f"a ROS team of {agents} agents needs {processes} processes of about "
            f"{PROCESS_RSS / 2**20:.0f} MiB each ({processes * PROCESS_RSS / 2**30:.1f} GiB); this host has "
            f"{free / 2**30:.1f} GiB available, so at most {most} agents: use --backend inprocess "
            "for larger teams"
        )
