"""The agent node's parameters, declared with descriptors and read once into `AgentParameters`."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from rclpy.node import Node

from ltl_coord_core.agent_session import DEFAULT_STATE_TIMEOUT
from ltl_coord_core.auth.keyfile import TeamKey
from ltl_coord_core.event_faults import EventFaults, parse_event_faults
from ltl_coord_core.ltl.budget import DEFAULT_MAX_EDGES, DEFAULT_MAX_STATES, DEFAULT_SECONDS, Budget
from ltl_coord_core.sim.overload import HELD_AGE_MAX
from ltl_coord_ros.parameters import float_param, int_param, mode_param, string_param
from ltl_coord_ros.team_auth import key_param


@dataclass(frozen=True)
class AgentParameters:
    agent_id: int
    scenario: Path
    mode: str  # "lockstep": answer every step in order; "realtime": answer the newest step
    state_timeout: float = DEFAULT_STATE_TIMEOUT  # [s] wall without an observation: simulator gone
    # injected on the /events subscription (none by default)
    event_faults: EventFaults = field(default_factory=EventFaults)
    budget: Budget = field(default_factory=Budget)  # of this agent's LTL translation and plan
    team_key: TeamKey | None = None  # None: messages neither signed nor checked
    # [s] wall: each observation the agent answers takes at least this long (0: as fast as it
    # goes); fault injection, a slower on-board computer
    min_step_time: float = 0.0
    # [s] sim: how long the simulator holds a command before it applies the command's failsafe
    # law (the simulator's held_age_max); the stopping distance the agent states assumes it
    held_age_max: float = HELD_AGE_MAX


def declare_parameters(node: Node) -> AgentParameters:
    agent_id = int_param(
        node,
        "agent_id",
        0,
        "Id of this agent in the scenario file [1]; the namespace must be /agent_<id>",
        0,
        2**31 - 1,
    )
    scenario = string_param(
        node, "scenario", "", "Path of the scenario YAML file (the same file the simulator loads)"
    )
    mode = mode_param(node, "lockstep: answer every step in order; realtime: answer only the newest step")
    # Default 15 s: in lockstep the simulator legitimately holds a step for up to its step_timeout
    # (10 s by default: a slow or restarting agent) before it stops the run itself, and after the
    # last step it needs a few seconds (FINAL_WAIT 3 s + writing the run directory) before the
    # orchestrator stops the agents; a shorter watchdog would turn those into a team-wide stop.
    state_timeout = float_param(
        node,
        "state_timeout",
        DEFAULT_STATE_TIMEOUT,
        "Wall time without an observation, once the first arrived, after "
        "which the agent commands zero force and exits with code 3 (simulator "
        "gone) [s]",
        0.1,
        3600.0,
    )
    faults = string_param(
        node,
        "event_faults",
        "",
        "Faults injected on the goal events this agent receives, e.g. "
        "'delay=0.05,drop=0.2,dup=0.1,reorder=0.1,seed=3' ('' = none; "
        "ltl_coord_core.event_faults)",
        "keys delay (0..1 s), drop [0, 1), dup, reorder (0..1), seed",
    )
    try:
        event_faults = parse_event_faults(faults)
    except ValueError as exc:
        raise ValueError(f"parameter event_faults: {exc}") from None
    budget = Budget(
        int_param(
            node, "max_states", DEFAULT_MAX_STATES, "LTL budget: most tableau states [1]", 1, 2**31 - 1
        ),
        int_param(node, "max_edges", DEFAULT_MAX_EDGES, "LTL budget: most tableau edges [1]", 1, 2**31 - 1),
        float_param(
            node, "plan_seconds", DEFAULT_SECONDS, "LTL budget: wall time of the translation [s]", 1e-3, 1e6
        ),
    )
    min_step_time = float_param(
        node,
        "min_step_time",
        0.0,
        "Fault injection: each observation this agent answers takes at least this long, a "
        "slower on-board computer (0 = as fast as it goes) [s]",
        0.0,
        60.0,
    )
    held_age_max = float_param(
        node,
        "held_age_max",
        HELD_AGE_MAX,
        "Realtime: how long the simulator holds a command before it applies the command's failsafe "
        "law, as the simulator's held_age_max; the stopping distance this agent states assumes it [s]",
        0.0,
        60.0,
    )
    if agent_id <= 0:
        raise ValueError(
            f"start with `--ros-args -r __ns:=/agent_<id> -p agent_id:=<id>` (got agent_id {agent_id})"
        )
    return AgentParameters(
        agent_id,
        Path(scenario),
        mode,
        state_timeout,
        event_faults,
        budget,
        key_param(node),
        min_step_time,
        held_age_max,
    )
