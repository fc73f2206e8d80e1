"""`ltl-coord check`'s applied-command check against what the simulator may apply in realtime: the
agent's own command, a held one within held_age_max among the newest candidates, or the failsafe
law at the recorded state. The runs are the simulator's own session (`TeamSession`, realtime, a
manual clock) fed with commands that arrive late, stop for a while (a stall: the held command
expires and the robot brakes) and ask to brake (a watchdog); the bag holds every command the
agents published. A doctored failsafe (wrong gains, applied too early) is rejected; the check is
one pass over the run (a 1,000 s run is checked in the test's time)."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest

from ltl_coord_cli.outputs.checker import load_checked_run
from ltl_coord_cli.outputs.checker_figures import check_commands
from ltl_coord_core.clock import ManualClock
from ltl_coord_core.commands import MODE_ACTIVE, MODE_PASSIVE, NO_EVENT, Command
from ltl_coord_core.control.failsafe import FailsafeLaw
from ltl_coord_core.sim.stepper import TeamStepper
from ltl_coord_core.sim.team_session import SessionConfig, TeamSession
from test_checker import _edit_trajectory


def _write_bag(path: Path, commands: list[Command]) -> None:
    from mcap.writer import Writer

    from ltl_coord_ros.conversions import command_bytes

    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start()
        schema = writer.register_schema("ltl_coord_msgs/msg/ControlInput", "ros2msg", b"")
        channels: dict[int, int] = {}
        for i, c in enumerate(commands):
            if c.agent_id not in channels:
                channels[c.agent_id] = writer.register_channel(f"/agent_{c.agent_id}/control", "cdr", schema)
            writer.add_message(channels[c.agent_id], i, command_bytes(c), i)
        writer.finish()


def _realtime_run(scenario, plans, out: Path, duration: float, seed: int = 1) -> dict:
    """A realtime run of the session with hovering agents (u = g_i, damping, a spring to the start
    and noise): agent rows answer
    each step at once, one step late (5 %), or not at all during stalls of 0.1-0.5 s (the held
    command expires: the robot brakes on the law it carries); once per stall longer than 0.3 s the
    agent's watchdog-style braking command is sent. Writes the run directory and run.mcap."""
    rng = np.random.default_rng(seed)
    clock = ManualClock(0.0)
    sim = TeamStepper(scenario, duration=duration)
    session = TeamSession(sim, SessionConfig("inprocess", "realtime", 1e9, rate=1.0, final_wait=0.0), clock)
    assert session.overload is not None
    session.overload.threshold = 2.0  # the overload response is not under test: the rate stays 1
    period = sim.period
    laws = {a.id: FailsafeLaw(tuple(float(g) for g in a.gravity), 40.0, 300.0, 0.05) for a in scenario.agents}
    published: list[Command] = []
    late: list[tuple[int, Command]] = []
    stalled_until = dict.fromkeys(sim.ids, -1.0)
    braked_sent: set[tuple[int, float]] = set()
    session.start()
    while not sim.finished:
        k = sim.k
        t = sim.time
        for r, a in enumerate(sim.ids):
            if t < stalled_until[a]:
                if stalled_until[a] - t > 0.3 and (a, stalled_until[a]) not in braked_sent:
                    braked_sent.add((a, stalled_until[a]))
                    c = Command(
                        a,
                        k,
                        sim.t_ns,
                        (0.0, 0.0, 0.0),
                        MODE_PASSIVE,
                        NO_EVENT,
                        0.0,
                        1,
                        0,
                        math.nan,
                        0.0,
                        sim.period_ns,
                        False,
                        laws[a],
                        True,
                    )
                    published.append(c)
                    session.offer_command(r, c)
                continue
            if rng.random() < 0.002:
                stalled_until[a] = t + rng.uniform(0.1, 0.5)
                continue
            g = scenario.agents[r].gravity
            # hover near the start: g_i, damping and a spring to x_i(0), and noise [N]
            spring = 3.0 * (sim.state[0][r] - np.asarray(scenario.agents[r].initial_position))
            force = np.asarray(g) - 30.0 * sim.state[1][r] - spring + rng.normal(0.0, 0.05, 3)
            u = (float(force[0]), float(force[1]), float(force[2]))
            mode = MODE_ACTIVE if r == 0 else MODE_PASSIVE
            c = Command(a, k, sim.t_ns, u, mode, NO_EVENT, 0.0, 1, 0, 1.0, 0.0, sim.period_ns, False, laws[a])
            published.append(c)
            if rng.random() < 0.05:
                late.append((r, c))
            else:
                session.offer_command(r, c)
        while sim.k == k and not sim.finished:  # one new step per round: one command per step
            clock.advance(period)
            session.tick_realtime()
        for r, c in late:
            session.offer_command(r, c)
        late = []
    outcome = session.finish(plans, out)
    _write_bag(out / "run.mcap", published)
    return outcome.summary


@pytest.fixture(scope="module")
def realtime_run(tmp_path_factory, scenario, plans):
    out = tmp_path_factory.mktemp("rt")
    summary = _realtime_run(scenario, plans, out, 20.0)
    return out, summary


def _copy(src: Path, tmp_path: Path) -> Path:
    import shutil

    target = tmp_path / "run"
    shutil.copytree(src, target)
    return target


def test_a_realtime_run_with_late_commands_stalls_and_brakes_passes(realtime_run):
    out, summary = realtime_run
    assert summary["ok"], summary["stop_reason"]
    # the run has what the check must tell apart: expired commands, braked steps, brake requests
    assert summary["expired_commands"] > 0 and sum(summary["failsafe_steps"].values()) > 50
    result = check_commands(load_checked_run(out))
    assert result.ok, result.violations
    assert "braked on the failsafe law" in result.detail and ", 0 differ" in result.detail


def test_doctored_gains_on_a_braked_step_are_rejected(realtime_run, tmp_path):
    out, _ = realtime_run
    run = _copy(out, tmp_path)
    with np.load(run / "trajectory.npz") as data:
        fs = data["failsafe"]
    k, c = map(int, np.argwhere(fs[:-1] == 1)[len(np.argwhere(fs[:-1] == 1)) // 2])

    def doctor(a):  # a stiffer K_p than the command carries: the force differs by dK_p (x - x_hold)
        a["u"][k, c] += np.array([1e-3, 0.0, 0.0])

    _edit_trajectory(run, doctor)
    result = check_commands(load_checked_run(run))
    assert not result.ok and "1 of" in result.violations[0]
    assert f"at step {k}" in result.violations[0] and "failsafe law" in result.violations[0]


def test_a_failsafe_applied_too_early_is_rejected(realtime_run, tmp_path):
    """Flag the step before a braked interval as braked with the law's force at its recorded state
    (what an early brake would have applied): its command was still within held_age_max."""
    out, _ = realtime_run
    run = _copy(out, tmp_path)
    with np.load(run / "trajectory.npz") as data:
        fs = data["failsafe"]
        x, v = data["x"], data["v"]
        ids = data["agent_ids"].tolist()
    starts = [(k, c) for k, c in np.argwhere(fs[1:-1] == 1) + [1, 0] if fs[k - 1, c] == 0]
    k, c = (int(starts[0][0]) - 1, int(starts[0][1]))
    # which command was held then: the newest of that agent at or before step k (published at once
    # or late); its law is the one the early brake would use; recompute here from the formula
    from ltl_coord_core.scenario import default_scenario_path, load_scenario

    g = np.asarray(load_scenario(default_scenario_path()).agents[c].gravity, dtype=float)

    def doctor(a):
        a["failsafe"][k, c] = 1
        a["u"][k, c] = g - 40.0 * v[k, c] - 300.0 * (x[k, c] - x[k, c])

    _edit_trajectory(run, doctor)
    result = check_commands(load_checked_run(run))
    assert not result.ok, ids
    assert f"agent {ids[c]} at step {k}" in result.violations[0]
    assert "too early" in result.violations[0]


def test_a_zero_force_where_a_fresh_command_was_held_is_rejected(realtime_run, tmp_path):
    """The former rule's zero force is allowed only once the held command expired."""
    out, _ = realtime_run
    run = _copy(out, tmp_path)
    with np.load(run / "trajectory.npz") as data:
        fs = data["failsafe"]
    k = 500
    c = int(np.flatnonzero(fs[k] == 0)[0])

    def doctor(a):
        a["u"][k, c] = 0.0

    _edit_trajectory(run, doctor)
    result = check_commands(load_checked_run(run))
    assert not result.ok and f"at step {k}" in result.violations[0]


def test_a_1000_s_realtime_run_is_checked_in_one_pass(tmp_path, scenario, plans):
    """Linear in the run's length: the former check compared each applied command with every
    earlier one of its agent (hours for this run); the figures are printed, not asserted."""
    summary = _realtime_run(scenario, plans, tmp_path, 1000.0, seed=2)
    assert summary["ok"], summary["stop_reason"]
    start = time.perf_counter()
    result = check_commands(load_checked_run(tmp_path))
    elapsed = time.perf_counter() - start
    assert result.ok, result.violations
    print(f"check_commands of a 1000 s realtime run ({summary['steps']} steps): {elapsed:.1f} s")
