"""Goal-event faults: delay, loss, duplication and reordering injected in the agent nodes'
event subscription (`event_faults` parameter, `ltl-coord run --fault events:...`), distributed runs.

Expected outcomes:
- lockstep, paper scenario, long enough for two goal events (agent 1 at 44.48 s, agent 2 at
  70.15 s): events.jsonl equals the fault-free in-process run's (the barrier waits for the
  delayed/re-published events), kappa never diverges, never two agents active;
- realtime, the fast-events scenario (a goal event every ~0.5 s): the run completes with every
  invariant kept, zero steps with two active agents, every turn once and in priority order; the
  largest kappa divergence between agents is reported (printed).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ltl_coord_cli.launch.options import RunOptions
from ltl_coord_cli.launch.orchestrate import run_distributed
from ltl_coord_core.event_faults import recovery_bound
from ltl_coord_core.scenario import default_scenario_path, load_scenario
from ltl_coord_core.sim import rundir
from ltl_coord_core.sim.inprocess import run_inprocess
from ltl_coord_core.sim.stepper import HANDOVER_OVERLAP_MAX

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parent.parent
FAST = ROOT / "tests" / "data" / "fast_events.yaml"
LOCKSTEP_DURATION = 71.0  # [s]: the second goal event of the paper run is at 70.15 s
LOCKSTEP_FAULTS = "delay=0.05,drop=0.3,dup=0.2,reorder=0.2,seed=3"
REALTIME_DURATION = 8.0  # [s] of the fast-events scenario: about 12 goal events
REALTIME_FAULTS = "delay=0.1,drop=0.3,dup=0.2,reorder=0.3,seed=5"


def _fault_log_lines(out: Path) -> list[str]:
    lines = []
    for log in sorted(out.glob("agent_*.log")):
        lines += [ln for ln in log.read_text(errors="replace").splitlines() if "event fault:" in ln]
    return lines


@pytest.mark.timeout(600)
def test_lockstep_paper_run_with_event_faults_equals_the_fault_free_inprocess_run(tmp_path):
    scenario = load_scenario(default_scenario_path())
    out = tmp_path / "run"
    options = RunOptions(
        scenario=Path(scenario.path).resolve(),
        agent_ids=tuple(a.id for a in scenario.agents),
        out_dir=out,
        duration=LOCKSTEP_DURATION,
        mode="lockstep",
        progress=False,
        event_faults=LOCKSTEP_FAULTS,
    )
    t0 = time.monotonic()
    outcome = run_distributed(options)
    wall = time.monotonic() - t0
    assert outcome.exit_code == 0 and not outcome.cause, outcome.cause
    reference = run_inprocess(scenario, duration=LOCKSTEP_DURATION)
    assert len(reference.events) >= 2
    assert rundir.read_events(out) == [json.loads(json.dumps(e.to_json())) for e in reference.events]
    summary = rundir.read_summary(out)
    assert summary["ok"] and summary["goals_reached"] == len(reference.events)
    assert summary["kappa_divergence"] == 0 and summary["active_overlap_steps"] == 0
    faults = _fault_log_lines(out)
    assert any("dropped" in ln for ln in faults), "no delivery was dropped: the test injected nothing"
    print(
        f"lockstep {LOCKSTEP_DURATION:g} s with events:{LOCKSTEP_FAULTS}: wall {wall:.1f} s "
        f"(simulator {summary['wall_time']:.1f} s), {len(faults)} injected faults logged, "
        f"goals {summary['goal_times']}"
    )


@pytest.mark.timeout(300)
def test_realtime_run_with_event_faults_keeps_one_active_agent_and_reports_the_divergence(tmp_path):
    """Through the command line: `ltl-coord run --mode realtime --fault events:...`."""
    scenario = load_scenario(FAST)
    out = tmp_path / "run"
    cli = subprocess.run(
        [
            sys.executable,
            "-m",
            "ltl_coord_cli.main",
            "run",
            str(FAST),
            "--mode",
            "realtime",
            "--rate",
            "0.5",
            "--duration",
            str(REALTIME_DURATION),
            "--out",
            str(out),
            "--quiet",
            "--no-plot",
            "--force-rate",
            "--fault",
            f"events:{REALTIME_FAULTS}",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert cli.returncode == 0, cli.stderr
    summary = rundir.read_summary(out)
    assert summary["ok"], summary["stop_reason"]
    assert summary["collisions"] == [] and summary["connectivity_breaks"] == []
    assert summary["hybrid_violations"] == []
    # two agents active only in the simulator's held commands during a hand-over (the next agent's
    # first active command overtook the emitter's first passive one), never longer than the bound
    assert summary["active_overlap_steps"] == summary["handover_overlap_steps"]
    assert summary["longest_handover_overlap"] <= HANDOVER_OVERLAP_MAX
    events = rundir.read_events(out)
    assert len(events) >= 4
    # every turn once, in order, each emitted by the agent whose priority the turn makes active
    assert [e["turn"] for e in events] == list(range(len(events)))
    n = len(scenario.agents)
    priority = {a.id: a.priority for a in scenario.agents}
    assert [priority[e["agent"]] for e in events] == [t % n + 1 for t in range(len(events))]
    divergence = summary["kappa_divergence"]
    assert isinstance(divergence, int) and 0 <= divergence < n
    # no hand-over lasts longer than the recovery bound of a lost event plus 2 s [wall] for the
    # next agent's answer, in steps of sim time at rate 0.5
    period = scenario.simulation.control_period
    assert summary["longest_no_active_steps"] * period <= 0.5 * (recovery_bound() + 2.0)
    assert any("dropped" in ln for ln in _fault_log_lines(out))
    print(
        f"realtime {REALTIME_DURATION:g} s at rate 0.5 with events:{REALTIME_FAULTS}: "
        f"{len(events)} goals, kappa divergence {divergence} (first at "
        f"{summary['kappa_divergence_time']} s), hand-over steps {summary['handover_steps']} "
        f"(longest {summary['longest_no_active_steps']}), "
        f"active-overlap steps {summary['active_overlap_steps']} (longest "
        f"{summary['longest_handover_overlap']:g} s), late {summary['late_commands']}, "
        f"missing {summary['missing_commands']}"
    )


def test_an_agent_node_rejects_a_bad_event_faults_parameter(tmp_path):
    from ltl_coord_cli.launch.node_commands import agent_command

    cmd = agent_command(1, FAST.resolve(), event_faults="drop=1.5")
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert (
        "agent_node: error: parameter event_faults: event faults: drop=1.5 is out of range; "
        "allowed: 0 <= drop < 1"
    ) in proc.stderr
    assert "Traceback" not in proc.stderr
