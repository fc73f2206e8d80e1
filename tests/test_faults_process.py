"""Process faults of the distributed run (agent crash and restart, simulator crash), each with its expected outcome.

- An agent process killed with SIGKILL and started again (by `--fault kill-agent:ID@T,restart-after:S`
  or by hand) resumes exactly: the lockstep run's events.jsonl and trajectories equal the in-process
  run of the same scenario and duration, with a goal event after the restart (paper scenario: agent 1
  is active from t = 0 until it reaches c2 at t = 44.48 s), and after a restart that follows the
  agent's own goal (that event survives only in the simulator's re-publication).
- Killed without restart: the simulator names the silent agent, the run stops with exit 3, the run
  directory is written, no process is left (lockstep: an unanswered step; realtime: no command for
  the step timeout).
- Realtime restart (fast-events scenario): the restarted agent resumes through the restore and
  every turn is applied once, in priority order.
- Simulator killed: every agent's watchdog fires within state_timeout + WATCHDOG_PERIOD (+ process
  exit), a zero-force passive command is published, the agent exits 3; orchestrated, the cause
  names the simulator.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from cli_run import assert_gone, start_run, wait_for_children, wait_for_sim_time
from ltl_coord_cli.launch import node_commands
from ltl_coord_cli.launch.fault_spec import parse_fault
from ltl_coord_cli.launch.options import RunOptions
from ltl_coord_cli.launch.orchestrate import run_distributed
from ltl_coord_cli.launch.processes import Child
from ltl_coord_core.auth.keyfile import TeamKey, write_key_file
from ltl_coord_core.scenario import load_scenario
from ltl_coord_core.sim import rundir
from ltl_coord_core.sim.inprocess import run_inprocess

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parent.parent
DURATION = 46.0  # [s] sim: covers agent 1's goal at 44.48 s and the hand-over to agent 2
AFTER_GOAL_DURATION = 48.0  # [s] sim: room for a restart of agent 1 after its goal
TRAJECTORY_KEYS = ("x", "v", "u", "a_hat", "mode", "kappa", "plan_index")
# a goal event about every 0.3 s; d_con 8 m, room for the held command of an agent that is away
FAST_WIDE = ROOT / "tests" / "data" / "fast_events_wide.yaml"
# [s] sim of FAST_WIDE: kill at 3 s; the restarted agent 2 has turns after. A restarted process needs
# its start-up (about 3 s) and the rediscovery of the team (0.5-5.5 s from its first log line to the
# restore in 28 runs here, once more than 8 s): hence 12 s sim (24 s wall) and a 30 s step timeout
REALTIME_RESTART_DURATION = 12.0
RESTART_STEP_TIMEOUT = 30.0  # [s] wall: start-up plus rediscovery of a restarted agent, with room
BY_HAND_KILL_AT = 20.0  # [s] sim: agent 1 is active from t0 to its goal at 44.48 s
STATE_TIMEOUT = 2.0  # [s] the agents' watchdog in the simulator-crash test
EXIT_SLACK = 2.0  # [s] wall allowed for the watchdog check period, logging and process exit


@pytest.fixture(scope="module")
def references(scenario, tmp_path_factory):
    """duration [s] -> run directory of the in-process run of that duration (made once)."""
    cache: dict[float, Path] = {}

    def get(duration: float) -> Path:
        if duration not in cache:
            cache[duration] = tmp_path_factory.mktemp("reference") / "run"
            run_inprocess(scenario, duration=duration, out_dir=cache[duration])
        return cache[duration]

    return get


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _assert_same_run(out: Path, reference: Path) -> list[dict]:
    events = rundir.read_events(out)
    want = rundir.read_events(reference)
    assert [e["agent"] for e in want] == [1], "the reference window must hold agent 1's goal"
    assert events == want
    traj, ref = rundir.read_trajectory(out), rundir.read_trajectory(reference)
    for key in TRAJECTORY_KEYS:
        np.testing.assert_array_equal(traj[key], ref[key], err_msg=key)
    summary = rundir.read_summary(out)
    assert summary["ok"] and summary["backend"] == "ros" and not summary["stop_reason"]
    return events


def _resume_step(log: Path) -> int:
    match = re.search(r"restarted: resuming after step (\d+)", log.read_text(errors="replace"))
    assert match, f"{log.name} has no resume line"
    return int(match.group(1))


def _log_epoch(log: Path, needle: str) -> float:
    """Wall time (epoch) [s] of the first ROS log line containing `needle`."""
    for line in log.read_text(errors="replace").splitlines():
        if needle in line:
            return float(re.search(r"\[(\d+\.\d+)\]", line).group(1))
    raise AssertionError(f"{needle!r} not in {log.name}")


def _no_watchdog_errors(children: list[Child]) -> None:
    for c in children:
        if c.name.startswith("agent_"):
            assert c.popen.returncode == 0, (c.name, c.popen.returncode, c.last_lines())
            assert "simulator is gone" not in c.log_path.read_text(errors="replace"), c.name


def test_orchestrated_restart_of_a_passive_and_of_the_active_agent_keeps_the_run_exact(
    scenario, references, tmp_path
):
    out = tmp_path / "run"
    faults = (
        parse_fault("kill-agent:3@6,restart-after:1"),  # passive
        parse_fault("kill-agent:1@20,restart-after:0.5"),  # active until t = 44.48 s
        # again after its goal: its own event is only in the simulator's re-publication
        parse_fault("kill-agent:1@45,restart-after:0.5"),
    )
    duration = AFTER_GOAL_DURATION
    options = RunOptions(
        scenario=Path(scenario.path).resolve(),
        agent_ids=tuple(a.id for a in scenario.agents),
        out_dir=out,
        duration=duration,
        progress=False,
        faults=faults,
        step_timeout=RESTART_STEP_TIMEOUT,
    )
    t0 = time.monotonic()
    outcome = run_distributed(options)
    wall = time.monotonic() - t0
    assert outcome.exit_code == 0 and not outcome.cause, outcome.cause
    assert len(outcome.faults) == 6, outcome.faults
    events = _assert_same_run(out, references(duration))
    steps = [_resume_step(out / f"agent_{a}.restart{n}.log") for a, n in ((3, 1), (1, 2), (1, 3))]
    period = scenario.simulation.control_period
    assert 500 <= steps[0] < steps[1] and all(e["time"] > steps[1] * period for e in events)
    assert steps[2] * period > events[0]["time"]
    _no_watchdog_errors(outcome.children)
    print(f"orchestrated restarts: wall {wall:.1f} s, resumed after steps {steps}; {outcome.faults}")


def test_restart_by_hand_of_the_active_agent(scenario, references, tmp_path):
    out = tmp_path / "run"
    figures = {}
    key = tmp_path / "team.key"  # the run's team key, also for the process started by hand
    write_key_file(key, TeamKey.new())

    def kill_and_restart(children: list[Child]) -> None:
        wait_for_sim_time(BY_HAND_KILL_AT)
        i = next(n for n, c in enumerate(children) if c.name == "agent_1")
        old = children[i]
        os.killpg(old.popen.pid, signal.SIGKILL)
        old.popen.wait()
        figures["kill"] = time.time()
        time.sleep(1.0)
        log_path = out / "agent_1.by_hand.log"
        with open(log_path, "wb") as log:
            popen = subprocess.Popen(
                node_commands.agent_command(1, Path(scenario.path).resolve(), team_key_file=key),
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                env=_env(),
                start_new_session=True,
            )
        children[i] = Child("agent_1", popen, log_path)

    options = RunOptions(
        scenario=Path(scenario.path).resolve(),
        agent_ids=tuple(a.id for a in scenario.agents),
        out_dir=out,
        duration=DURATION,
        progress=False,
        step_timeout=RESTART_STEP_TIMEOUT,
        team_key_file=key,
    )
    outcome = run_distributed(options, on_started=kill_and_restart)
    assert outcome.exit_code == 0 and not outcome.cause, outcome.cause
    _assert_same_run(out, references(DURATION))
    log = out / "agent_1.by_hand.log"
    step = _resume_step(log)
    assert 0 < step < 4448  # killed while active, before its goal
    _no_watchdog_errors(outcome.children)
    print(
        f"restart by hand: resumed after step {step}, "
        f"{_log_epoch(log, 'restarted: resuming') - figures['kill']:.2f} s after the kill "
        f"(1.0 s of it waiting before the start)"
    )


@pytest.mark.parametrize(
    "mode, silent, sim_time_range",
    [
        # lockstep: the step after the kill is never answered
        ("lockstep", "agent_3 did not answer step", (1.0, 5.0)),
        # realtime holds an agent's latest command, but not for good: after 0.05 s sim its robot
        # brakes on the failsafe law the command carries and holds (under the paper scenario's
        # gravity); the run stops when its silence reaches the 2 s wall timeout, no invariant broken
        ("realtime", "agent_3 sent no command for 2 s", (1.05, 10.0)),
    ],
)
def test_kill_without_restart_stops_the_run_naming_the_agent(mode, silent, sim_time_range, tmp_path):
    out = tmp_path / "run"
    # --force-rate: no calibration team (its processes would be taken for the run's)
    realtime = ("--mode", "realtime", "--rate", "1", "--force-rate") if mode == "realtime" else ()
    cli = start_run(
        "--no-plot",
        *realtime,
        "--duration",
        "1000",
        "--out",
        str(out),
        "--step-timeout",
        "2",
        "--fault",
        "kill-agent:3@1",
    )
    try:
        children = wait_for_children(cli)
        stdout, stderr = cli.communicate(timeout=90)
    finally:
        if cli.poll() is None:
            cli.kill()
    assert cli.returncode == 3, stderr
    assert "SIGKILL to agent_3" in stdout + stderr
    assert silent in stderr and "Traceback" not in stderr, stderr
    assert_gone(children)
    summary = rundir.read_summary(out)
    # on failure, what every process said (once a live agent was also named as silent here, and
    # nothing in the assertion showed why)
    logs = stderr + "".join(f"\n--- {p.name}\n{p.read_text()[-3000:]}" for p in sorted(out.glob("*.log")))
    assert summary["timed_out_agents"] == [3] and not summary["ok"], logs
    assert summary["stop_reason"].startswith(silent), logs
    # nothing broke first: the silence is the only reason (the killed robot braked and held)
    assert summary["collisions"] == [] and summary["connectivity_breaks"] == [], logs
    assert summary["hybrid_violations"] == [] and summary["non_finite"] == [], logs
    if mode == "realtime":
        assert summary["failsafe_steps"]["3"] > 0, logs
        (interval,) = summary["failsafe_intervals"]["3"]
        assert interval["start"] >= 1.0 and interval["displacement"] < 0.25, interval
    assert sim_time_range[0] <= summary["sim_time"] < sim_time_range[1]
    assert np.isfinite(rundir.read_trajectory(out)["x"][:100]).all()  # the first second is kept
    assert rundir.read_events(out) == []  # no goal in that time, but the file is written


def test_realtime_restart_after_goal_events_rebuilds_the_turns(tmp_path):
    """Realtime: agent 2 of the fast-events team (a goal event about every 0.3 s), killed after
    several turns and restarted, holds its input until the simulator's restore, rebuilds kappa_2
    and s_2 from the event history and the run completes: every turn once, in priority order,
    no hybrid violation, no silent agent."""
    scenario = load_scenario(FAST_WIDE)
    out = tmp_path / "run"
    cli = start_run(
        str(FAST_WIDE),
        "--no-plot",
        "--mode",
        "realtime",
        "--rate",
        "0.5",
        "--force-rate",
        "--duration",
        str(REALTIME_RESTART_DURATION),
        "--out",
        str(out),
        "--step-timeout",
        f"{RESTART_STEP_TIMEOUT:g}",
        "--fault",
        "kill-agent:2@3,restart-after:0.5",
    )
    stdout, stderr = cli.communicate(timeout=300)
    assert cli.returncode == 0, stderr
    assert "agent_2 started again" in stdout + stderr
    summary = rundir.read_summary(out)
    assert summary["ok"], summary["stop_reason"]
    assert summary["collisions"] == [] and summary["connectivity_breaks"] == []
    assert summary["hybrid_violations"] == [] and summary["timed_out_agents"] == []
    events = rundir.read_events(out)
    assert [e["turn"] for e in events] == list(range(len(events)))
    priority = {a.id: a.priority for a in scenario.agents}
    n = len(scenario.agents)
    assert [priority[e["agent"]] for e in events] == [t % n + 1 for t in range(len(events))]
    resumed = _resume_step(out / "agent_2.restart1.log")
    period = scenario.simulation.control_period
    before = [e for e in events if e["time"] <= resumed * period]
    after = [e for e in events if e["time"] > resumed * period]
    assert len(before) >= 3 and any(e["agent"] == 2 for e in after), (resumed, events)
    print(
        f"realtime restart: agent_2 resumed after step {resumed} ({len(before)} turns before, "
        f"{len(after)} after); late {summary['late_commands']}, missing {summary['missing_commands']}"
    )


def _by_hand_team(
    scenario, out: Path, state_timeout: float
) -> tuple[subprocess.Popen, dict[int, subprocess.Popen]]:
    options = RunOptions(
        scenario=Path(scenario.path).resolve(),
        agent_ids=tuple(a.id for a in scenario.agents),
        out_dir=out,
        duration=1000.0,
    )
    sim_cmd = [
        a.replace("autostart:=false", "autostart:=true") for a in node_commands.simulator_command(options)
    ]
    out.mkdir(parents=True)

    def spawn(cmd: list[str], name: str) -> subprocess.Popen:
        with open(out / f"{name}.log", "wb") as log:
            return subprocess.Popen(
                cmd,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                env=_env(),
                start_new_session=True,
            )

    sim = spawn(sim_cmd, "simulator")
    agents = {
        a.id: spawn(
            node_commands.agent_command(a.id, options.scenario, state_timeout=state_timeout), f"agent_{a.id}"
        )
        for a in scenario.agents
    }
    return sim, agents


def test_simulator_crash_agents_command_zero_and_exit_within_the_bound(scenario, tmp_path):
    import rclpy

    from ltl_coord_msgs.msg import ControlInput
    from ltl_coord_ros import qos

    out = tmp_path / "run"
    sim, agents = _by_hand_team(scenario, out, STATE_TIMEOUT)
    procs = [sim, *agents.values()]
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
    node = rclpy.create_node("fault_probe", context=ctx)
    executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    commands: dict[int, list] = {a: [] for a in agents}
    for a in agents:
        node.create_subscription(
            ControlInput,
            qos.agent_topic(a, qos.CONTROL_TOPIC),
            lambda m, a=a: commands[a].append((time.monotonic(), m)),
            qos.COMMAND,
        )
    try:
        deadline = time.monotonic() + 90.0
        while not all(any(m.step >= 100 for _, m in c) for c in commands.values()):
            assert time.monotonic() < deadline, "the team did not run 100 steps"
            assert all(p.poll() is None for p in procs), [p.returncode for p in procs]
            executor.spin_once(timeout_sec=0.05)
        os.killpg(sim.pid, signal.SIGKILL)
        sim.wait()
        killed = time.monotonic()
        exits: dict[int, float] = {}
        while len(exits) < len(agents) and time.monotonic() < killed + STATE_TIMEOUT + 20.0:
            executor.spin_once(timeout_sec=0.02)
            for a, p in agents.items():
                if a not in exits and p.poll() is not None:
                    exits[a] = time.monotonic() - killed
        for _ in range(20):  # the last commands still in flight
            executor.spin_once(timeout_sec=0.05)
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    for a, p in agents.items():
        assert a in exits, f"agent {a} did not exit after the simulator crash"
        assert p.returncode == 3, (a, p.returncode)
        # the watchdog counts from the last state, which came at most one step before the kill
        assert STATE_TIMEOUT - 0.5 <= exits[a] <= STATE_TIMEOUT + EXIT_SLACK, (a, exits[a])
        after = [m for t, m in commands[a] if t > killed]
        zero = [
            m
            for m in after
            if m.mode == ControlInput.MODE_PASSIVE
            and m.force.x == 0.0
            and m.force.y == 0.0
            and m.force.z == 0.0
        ]
        # one zero command, the agent's last, for the step after the last one it answered
        assert len(zero) == 1 and zero[0] is commands[a][-1][1], (a, [(m.step, m.mode) for m in after])
        last_answer = commands[a][-2][1].step
        assert zero[0].step == last_answer + 1
        log = (out / f"agent_{a}.log").read_text(errors="replace")
        assert f"after step {last_answer} " in log and "the simulator is gone" in log, log[-500:]
    print(
        f"simulator crash: agents exited {min(exits.values()):.2f}-{max(exits.values()):.2f} s after "
        f"the kill (state_timeout {STATE_TIMEOUT:g} s)"
    )


def test_orchestrated_kill_sim_names_the_simulator(scenario, tmp_path):
    out = tmp_path / "run"
    options = RunOptions(
        scenario=Path(scenario.path).resolve(),
        agent_ids=tuple(a.id for a in scenario.agents),
        out_dir=out,
        duration=1000.0,
        progress=False,
        faults=(parse_fault("kill-sim@1"),),
    )
    outcome = run_distributed(options)
    assert outcome.exit_code == 3
    assert outcome.cause.startswith("fault kill-sim@1 injected: simulator (pid "), outcome.cause
    assert "was killed by signal 9" in outcome.cause
    assert all(c.popen.returncode is not None for c in outcome.children)
    assert not (out / rundir.SUMMARY_FILE).exists()  # SIGKILL: the simulator could not write it
