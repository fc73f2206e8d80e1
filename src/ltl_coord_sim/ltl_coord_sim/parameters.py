"""The simulator node's parameters, declared with descriptors and read once into `SimulatorParameters`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from rclpy.node import Node

from ltl_coord_core.auth.keyfile import TeamKey
from ltl_coord_core.sim import overload
from ltl_coord_core.sim.record_plan import RECORD_MAX_BYTES
from ltl_coord_core.sim.team_session import FAILSAFE_RULES
from ltl_coord_ros.parameters import bool_param, float_param, int_param, mode_param, string_param
from ltl_coord_ros.team_auth import key_param


@dataclass(frozen=True)
class SimulatorParameters:
    scenario: Path
    mode: str
    duration: float  # [s] sim time; <= 0: the scenario's
    out_dir: str  # run directory ('' = do not write)
    record_bytes: int  # [bytes] bound on trajectory.npz (`record_plan`); 0 = every exchange
    step_timeout: float  # [s] wall: lockstep, one answer; realtime, between commands
    rate: float  # [1] sim seconds per wall second, realtime
    autostart: bool
    observer_period: float  # [s] sim time between /clock, AgentState, /team/poses, /team/markers, /monitor
    on_overload: str  # realtime: one of overload.OVERLOAD_RESPONSES
    held_age_max: float  # [s] sim: realtime, a held command expires after it
    failsafe: str  # one of team_session.FAILSAFE_RULES: what an expired held command becomes
    team_key: TeamKey | None  # None: messages neither signed nor checked
    strict: bool  # the first refused message stops the run (exit 1)


def declare_parameters(node: Node) -> SimulatorParameters:
    scenario = string_param(node, "scenario", "", "Path of the scenario YAML file")
    mode = mode_param(
        node, "lockstep: wait for every agent's command each step; realtime: follow the wall clock"
    )
    out_dir = string_param(node, "out_dir", "", "Run directory to write at the end ('' = none)")
    autostart = bool_param(
        node, "autostart", True, "Start as soon as every agent is matched (false: wait for /simulator/start)"
    )
    choices = ", ".join(overload.OVERLOAD_RESPONSES)
    on_overload = string_param(
        node,
        "on_overload",
        overload.DEFAULT_RESPONSE,
        "Realtime, when agents miss more than 20% of the steps: slow = lower the "
        "rate until the team keeps up, stop = stop the run naming them (exit code 3)",
        "one of: " + choices,
    )
    if on_overload not in overload.OVERLOAD_RESPONSES:
        raise ValueError(f"parameter on_overload: {on_overload!r} is not one of {choices}")
    rules = ", ".join(FAILSAFE_RULES)
    failsafe = string_param(
        node,
        "failsafe",
        FAILSAFE_RULES[0],
        "What an expired held command becomes: law = the failsafe law it carries (the robot "
        "brakes and holds), zero = the passive zero force (the former rule, for comparison)",
        "one of: " + rules,
    )
    if failsafe not in FAILSAFE_RULES:
        raise ValueError(f"parameter failsafe: {failsafe!r} is not one of {rules}")
    return SimulatorParameters(
        scenario=Path(scenario),
        mode=mode,
        duration=float_param(node, "duration", 0.0, "Simulated duration [s]; 0 = the scenario's", 0.0, 1e9),
        out_dir=out_dir,
        record_bytes=int_param(
            node,
            "record_bytes",
            RECORD_MAX_BYTES,
            "Bound on trajectory.npz [bytes]: past it the record is decimated (0 = keep every step)",
            0,
            2**62,
        ),
        step_timeout=float_param(
            node,
            "step_timeout",
            10.0,
            "Wall time an agent may be silent [s]: lockstep, to answer one step; "
            "realtime, between two of its commands",
            0.01,
            3600.0,
        ),
        rate=float_param(node, "rate", 1.0, "Realtime: sim seconds per wall second [1]", 1e-3, 1e3),
        autostart=autostart,
        observer_period=float_param(
            node,
            "observer_period",
            0.1,
            "Sim time between observer messages (/clock, agent states, poses, markers, "
            "monitor; also sent at every goal event; 0 = none) [s]",
            0.0,
            1e6,
        ),
        on_overload=on_overload,
        held_age_max=float_param(
            node,
            "held_age_max",
            overload.HELD_AGE_MAX,
            "Realtime: sim time a held command is applied after its step; older, the "
            "failsafe law it carries is applied (counted) [s]",
            0.0,
            1e6,
        ),
        failsafe=failsafe,
        team_key=key_param(node),
        strict=bool_param(
            node, "strict", False, "Stop the run (exit 1) at the first message refused by the team key"
        ),
    )
