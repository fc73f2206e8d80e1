"""Command lines of the team's nodes, as the orchestrator starts them and a user types them.

Every node runs as `python -P -m MODULE --ros-args ...` with this interpreter.
"""

from __future__ import annotations

import sys
from pathlib import Path

from ltl_coord_cli.launch.options import RunOptions
from ltl_coord_core.ltl.budget import Budget


def _executable(module: str) -> list[str]:
    """`python -P -m module` with this interpreter: the node's own `main`, without the installed
    console script's entry-point lookup (importlib.metadata scans every path entry's
    distributions: about 0.07 s of CPU per process at start). `-P`: the orchestrator's working
    directory is not put on sys.path, so nothing there shadows a module of the team."""
    return [sys.executable, "-P", "-m", module]


def agent_command(
    agent_id: int,
    scenario: Path,
    mode: str = "lockstep",
    event_faults: str = "",
    state_timeout: float | None = None,
    budget: Budget | None = None,
    team_key_file: Path | None = None,
    min_step_time: float = 0.0,
    held_age_max: float | None = None,
) -> list[str]:
    """Command line of one agent process (also what a user types to run an agent by hand).

    `event_faults`: the agent node's `event_faults` parameter ('' = none, not passed), a checked
    `key=value,...` text (`ltl_coord_core.event_faults`), passed YAML-quoted. `min_step_time` [s]
    wall: the shortest control step of the agent (a `slow-agent` fault; 0 = none, not passed).
    `held_age_max` [s] sim: the simulator's, which the agent's failsafe law assumes (None: the
    default, not passed)."""
    cmd = _executable("ltl_coord_agent.agent_node") + [
        "--ros-args",
        "-r",
        f"__ns:=/agent_{agent_id}",
        "-p",
        f"agent_id:={agent_id}",
        "-p",
        f"scenario:={scenario}",
        "-p",
        f"mode:={mode}",
    ]
    if event_faults:
        cmd += ["-p", f"event_faults:='{event_faults}'"]
    if state_timeout is not None:  # the agent's simulator watchdog [s] (agent_node default: 15 s)
        cmd += ["-p", f"state_timeout:={float(state_timeout)}"]
    if budget is not None and budget != Budget():  # the LTL budget of the agent's own planning
        cmd += ["-p", f"max_states:={budget.max_states}", "-p", f"max_edges:={budget.max_edges}"]
        cmd += ["-p", f"plan_seconds:={float(budget.seconds)}"]
    if min_step_time > 0:
        cmd += ["-p", f"min_step_time:={float(min_step_time)}"]
    if held_age_max is not None:
        cmd += ["-p", f"held_age_max:={float(held_age_max)}"]
    if team_key_file is not None:  # a path, never the key: the command line is public
        cmd += ["-p", f"team_key_file:={team_key_file}"]
    return cmd


def agent_state_timeout(options: RunOptions) -> float:
    """The agents' watchdog bound [s]: longer than the longest the simulator holds a lockstep step
    (twice the step timeout: a restarted agent's resume restarts the step's timeout once) plus its
    end-of-run time (FINAL_WAIT 3 s and the run directory), so only a simulator that is really gone
    triggers it."""
    return 2.0 * float(options.step_timeout) + 5.0


def simulator_command(options: RunOptions) -> list[str]:
    cmd = _executable("ltl_coord_sim.simulator_node") + [
        "--ros-args",
        "-r",
        "__node:=simulator",
        "-p",
        f"scenario:={options.scenario}",
        "-p",
        f"mode:={options.mode}",
        "-p",
        f"out_dir:={options.out_dir}",
        "-p",
        "autostart:=false",
        "-p",
        f"step_timeout:={float(options.step_timeout)}",
        "-p",
        f"rate:={float(options.rate)}",
        "-p",
        f"on_overload:={options.on_overload}",
        "-p",
        f"held_age_max:={float(options.held_age_max)}",
        "-p",
        f"failsafe:={options.failsafe}",
    ]
    if options.duration is not None:
        cmd += ["-p", f"duration:={float(options.duration)}"]
    if options.record_bytes is not None:
        cmd += ["-p", f"record_bytes:={int(options.record_bytes)}"]
    if options.team_key_file is not None:
        cmd += ["-p", f"team_key_file:={options.team_key_file}"]
    if options.strict:
        cmd += ["-p", "strict:=true"]
    return cmd


def bridge_command(options: RunOptions) -> list[str]:
    """Command line of the Foxglove bridge node (`ltl_coord_viz.foxglove_bridge`)."""
    assert options.foxglove is not None
    host, port = options.foxglove
    return _executable("ltl_coord_viz.foxglove_bridge") + [
        "--ros-args",
        "-r",
        "__node:=foxglove_bridge",
        "-p",
        f"scenario:={options.scenario}",
        "-p",
        f"host:={host}",
        "-p",
        f"port:={int(port)}",
    ]
