"""Stall faults of the distributed run (`--fault stall-agent` / `stall-agents` / `stall-all` /
`stall-sim`: SIGSTOP, then SIGCONT D wall seconds later), real processes, the paper scenario with
its gravity.

- Lockstep: a stall only delays; the run equals the undisturbed one (the in-process run, which
  the lockstep run equals) bit for bit.
- Realtime at rate 1: each agent in turn stopped for 2 s (the active one included), then all
  five together and the simulator: the stalled robots brake on their failsafe law, no invariant
  breaks, the run completes, and every goal event is in the order Algorithm 1 gives.

What is asserted does not depend on the machine's speed: the overload response may lower the rate
on a loaded host (the run then takes longer), the stalls happen at sim times.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ltl_coord_cli.launch.fault_spec import parse_fault
from ltl_coord_cli.launch.options import RunOptions
from ltl_coord_cli.launch.orchestrate import run_distributed
from ltl_coord_core.sim import rundir
from ltl_coord_core.sim.inprocess import run_inprocess

pytestmark = pytest.mark.integration

TRAJECTORY_KEYS = ("time", "x", "v", "u", "a_hat", "mode", "kappa", "plan_index", "failsafe")
# [s] sim: agent 1 (priority 1) reaches c2 at t = 44.48 s; its event and the hand-over follow
REALTIME_DURATION = 46.0


def _run(scenario, out: Path, mode: str, duration: float, specs: list[str], step_timeout: float = 10.0):
    options = RunOptions(
        scenario=Path(scenario.path).resolve(),
        agent_ids=tuple(a.id for a in scenario.agents),
        out_dir=out,
        duration=duration,
        mode=mode,
        rate=1.0,
        progress=False,
        faults=tuple(parse_fault(s) for s in specs),
        step_timeout=step_timeout,
    )
    return run_distributed(options)


def _no_violation(summary: dict) -> None:
    for key in ("collisions", "connectivity_breaks", "non_finite", "hybrid_violations"):
        assert summary[key] == [], (key, summary[key])


def test_lockstep_with_stalls_equals_the_run_without(scenario, tmp_path):
    out = tmp_path / "run"
    specs = ["stall-agent:2@0.5+1.5", "stall-agents:1,4@1+1", "stall-all@1.5+1", "stall-sim@2+1.5"]
    outcome = _run(scenario, out, "lockstep", 3.0, specs)
    assert outcome.exit_code == 0 and not outcome.cause, outcome.cause
    assert sum("SIGSTOP" in line for line in outcome.faults) == 4, outcome.faults
    assert sum("SIGCONT" in line for line in outcome.faults) == 4, outcome.faults
    reference = tmp_path / "reference"
    run_inprocess(scenario, duration=3.0, out_dir=reference)
    traj, ref = rundir.read_trajectory(out), rundir.read_trajectory(reference)
    for key in TRAJECTORY_KEYS:
        np.testing.assert_array_equal(traj[key], ref[key], err_msg=key)
    assert rundir.read_events(out) == rundir.read_events(reference)
    summary = rundir.read_summary(out)
    assert summary["ok"] and sum(summary["failsafe_steps"].values()) == 0


def test_realtime_each_agent_stopped_in_turn_brakes_and_the_run_completes(scenario, tmp_path):
    out = tmp_path / "run"
    specs = [f"stall-agent:{a}@{3 + 4 * i}+2" for i, a in enumerate(sorted(a.id for a in scenario.agents))]
    outcome = _run(scenario, out, "realtime", REALTIME_DURATION, specs)
    logs = outcome.cause + "".join(
        f"\n--- {p.name}\n{p.read_text()[-2000:]}" for p in sorted(out.glob("*.log"))
    )
    assert outcome.exit_code == 0 and not outcome.cause, logs
    assert sum("SIGCONT" in line for line in outcome.faults) == len(specs), outcome.faults
    summary = rundir.read_summary(out)
    _no_violation(summary)
    assert summary["ok"] and summary["sim_time"] == pytest.approx(REALTIME_DURATION), summary["stop_reason"]
    # Algorithm 1: turn t is the priority-((t mod N) + 1) agent's, turns consecutive from 0
    priority = {a.id: a.priority for a in scenario.agents}
    events = rundir.read_events(out)
    assert [e["turn"] for e in events] == list(range(len(events)))
    assert all(priority[e["agent"]] == e["turn"] % len(priority) + 1 for e in events), events
    for aid, spans in summary["failsafe_intervals"].items():
        for span in spans:  # a braked robot holds its place (its stated distance: centimetres)
            assert span["displacement"] < 0.25, (aid, span)


def test_realtime_all_agents_and_the_simulator_stopped_break_nothing(scenario, tmp_path):
    out = tmp_path / "run"
    outcome = _run(scenario, out, "realtime", 10.0, ["stall-all@3+2", "stall-sim@6+2"])
    assert outcome.exit_code == 0 and not outcome.cause, outcome.cause
    assert sum("SIGCONT" in line for line in outcome.faults) == 2, outcome.faults
    summary = rundir.read_summary(out)
    _no_violation(summary)
    assert summary["ok"] and summary["sim_time"] == pytest.approx(10.0)


def test_realtime_stall_longer_than_the_step_timeout_stops_the_run_naming_the_agent(scenario, tmp_path):
    out = tmp_path / "run"
    outcome = _run(scenario, out, "realtime", 30.0, ["stall-agents:2,5@2+8"], step_timeout=2.0)
    assert outcome.exit_code == 3, outcome.cause
    summary = rundir.read_summary(out)
    # the two stopped together: the one whose last command came first times out, the other is
    # named with it (its last command a step later, its held command expired by then)
    timed_out, silent = summary["timed_out_agents"], summary["silent_agents"]
    assert timed_out and sorted(timed_out + silent) == [2, 5], summary["stop_reason"]
    assert "sent no command for 2 s" in summary["stop_reason"]
    assert all(f"agent_{a} silent too for" in summary["stop_reason"] for a in silent), summary["stop_reason"]
    _no_violation(summary)  # they braked and held until the timeout named them
    assert any("the run ended" in line or "SIGCONT" in line for line in outcome.faults), outcome.faults
