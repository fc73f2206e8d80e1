"""What a distributed run is asked to do: `RunOptions`, the one value the launch is started with.

Each stage of `launch.orchestrate` takes from it only the fields it needs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ltl_coord_core.ltl.budget import Budget
from ltl_coord_core.sim.overload import DEFAULT_RESPONSE, HELD_AGE_MAX


@dataclass(frozen=True)
class RunOptions:
    scenario: Path
    agent_ids: tuple[int, ...]
    out_dir: Path
    duration: float | None = None  # [s] sim; None = the scenario's
    mode: str = "lockstep"
    rate: float = 1.0  # realtime: sim seconds per wall second
    on_overload: str = DEFAULT_RESPONSE  # realtime: `slow` or `stop` (`ltl_coord_core.sim.overload`)
    held_age_max: float = HELD_AGE_MAX  # [s] sim, realtime: a held command expires after it
    failsafe: str = "law"  # what an expired command becomes (`team_session.FAILSAFE_RULES`)
    step_timeout: float = 10.0  # [s] wall, lockstep
    startup_timeout: float = 60.0  # [s] wall: nodes discovered and matched
    progress: bool = True
    record: bool = False  # write every topic of the run to RUN_DIR/run.mcap
    record_bytes: int | None = None  # [bytes] bound on trajectory.npz; None: the simulator's default
    event_faults: str = ""  # faults injected on every agent's received events ('' = none)
    # (agent id, [s] wall): agents whose control step takes at least that long (`slow-agent` faults)
    slow_steps: tuple[tuple[int, float], ...] = ()
    # process and link faults (`ltl_coord_cli.launch.fault_spec.KillAgent` / `KillSimulator` / `Partition`)
    # this orchestrator injects
    faults: tuple = ()
    # (host, port) of the Foxglove bridge node serving the live team; None = no bridge
    foxglove: tuple[str, int] | None = None
    budget: Budget = field(default_factory=Budget)  # of every agent's LTL translation and plan
    # `local`: every node on this machine; `netns`: each node on its own virtual host
    # (`ltl_coord_cli.launch.hosts`: network namespace, private /dev/shm, UDP over a bridge)
    hosts: str = "local"
    static_peers: bool = False  # netns: discovery by ROS_STATIC_PEERS (unicast) instead of multicast
    # `localhost`, `server`, `subnet` or `static` (`ltl_coord_cli.launch.discovery`, `auto` resolved)
    discovery: str = "localhost"
    discovery_port: int | None = None  # server: its UDP port; None = a leased free one
    loss: float = 0.0  # [%] netns: UDP datagrams dropped on every host's link, each direction
    # the team key file every node signs and checks its messages with (`ltl_coord_core.auth`);
    # None: a fresh key for this run, RUN_DIR/team.key (mode 0600; kept: `check` verifies the
    # recorded commands' tags with it, and no later run uses it)
    team_key_file: Path | None = None
    authenticate: bool = True  # False: no key at all (nodes neither sign nor check; benchmarks)
    strict: bool = False  # the simulator stops the run (exit 1) at the first refused message
    sros2_keystore: Path | None = None  # every node in its enclave `sros2.enclave_of(name)`
