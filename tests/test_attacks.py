"""Attacks on a live team by an outsider on its domain without the team key (`attackers.Outsider`):
forged goal events before the run (transient-local) and mid-run, forged calls of the start service,
forged commands and observations at 100 Hz, replays of this run's own earlier commands and of messages recorded in an earlier run.
Expected from the attack-free run: the lockstep record (events.jsonl, trajectories) equals the
in-process run's exactly, and summary.json counts the refusals by topic and reason."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from attackers import Outsider
from cli_run import start_run
from ltl_coord_cli.launch.options import RunOptions
from ltl_coord_cli.launch.orchestrate import run_distributed
from ltl_coord_cli.outputs.checker import check_run
from ltl_coord_core.auth.keyfile import TeamKey, write_key_file
from ltl_coord_core.exit_codes import ExitCode
from ltl_coord_core.scenario import load_scenario
from ltl_coord_core.sim import rundir
from ltl_coord_core.sim.inprocess import run_inprocess

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parent.parent
FAST = ROOT / "tests" / "data" / "fast_events.yaml"  # a goal event about every 0.3 s
DURATION = 10.0  # [s] sim: long enough for the outsider, made before the team, to be matched while it runs
EARLIER_DURATION = 3.0  # [s] sim: the run the outsider records for its replays
TARGET = 2  # the agent whose control and observation topics are attacked
TRAJECTORY_KEYS = ("x", "v", "u", "a_hat", "mode", "kappa", "plan_index")


def _options(out: Path, duration: float, **kw) -> RunOptions:
    scenario = load_scenario(FAST)
    return RunOptions(
        scenario=FAST,
        agent_ids=tuple(a.id for a in scenario.agents),
        out_dir=out,
        duration=duration,
        progress=False,
        **kw,
    )


CONDITION_TIMEOUT = 60.0  # [s] wall: a condition the test waits on that does not come is a failure
POLL = 0.005  # [s] wall between two looks at a condition


def _until(condition, what: str) -> None:
    deadline = time.monotonic() + CONDITION_TIMEOUT
    while not condition():
        assert time.monotonic() < deadline, f"waited {CONDITION_TIMEOUT:g} s for {what}"
        time.sleep(POLL)


def _run_with(outsider: Outsider, options: RunOptions, on_started=None):
    outsider.start()
    assert outsider.ready.wait(30.0)
    try:
        return run_distributed(options, on_started=on_started)
    finally:
        outsider.stop.set()
        outsider.join(30.0)


def _refused_events(out: Path, name: str) -> bool:
    """The process `name` logged its first refusal on /events: its reader matched the outsider's
    writer, whose transient-local history (the forged events of before the run) it was then sent."""
    log = out / f"{name}.log"
    return log.exists() and "refused a message on /events" in log.read_text()


def _hold_for(outsider: Outsider, out: Path):
    """An `on_started` hook: the lockstep team is held (one agent stopped with SIGSTOP: every step
    waits for it; only a delay, the record is unchanged) while the outsider needs it: until its
    reader of the run's clock matched, then (let go) once its per-step endpoints exist, until the
    simulator matched its forging publisher and it has seen two of the target's commands (the
    team let go meanwhile if need be), until it has replayed an older one of them and sent its
    forgeries, and until every agent has refused the outsider's events (discovery between two
    participants can take longer than a short run: one agent of three once ran a whole run
    without matching the outsider). Agent 1 is the one stopped, and another while agent 1's own
    refusal is waited for. Conditions, not a length of the run: a short or fast run cannot end
    before."""

    def hook(children) -> None:
        pids = {c.name: c.popen.pid for c in children if c.name.startswith("agent_")}
        first, others = "agent_1", sorted(set(pids) - {"agent_1"})
        sent = outsider.sent
        # the run's clock comes every tenth step: first its writer matched, the team held, then
        # the team let go until the outsider sees it
        os.killpg(pids[first], signal.SIGSTOP)
        try:
            _until(lambda: outsider.clock_writers >= 1, "the outsider to match the run's clock")
        finally:
            os.killpg(pids[first], signal.SIGCONT)
        _until(lambda: outsider.attached, "the outsider to see the run's clock")
        os.killpg(pids[first], signal.SIGSTOP)
        try:
            _until(lambda: outsider.control_matched, "the simulator to match the outsider's publisher")
            if len(outsider.recorded.control) < 2:
                os.killpg(pids[first], signal.SIGCONT)
                _until(lambda: len(outsider.recorded.control) >= 2, "two of the target's commands")
                os.killpg(pids[first], signal.SIGSTOP)
            _until(
                lambda: min(sent.replayed_own, sent.forged_commands, sent.replayed_earlier) >= 3,
                "the outsider's replays and forgeries",
            )
            _until(
                lambda: all(_refused_events(out, name) for name in others),
                f"{', '.join(others)} to refuse the outsider's events",
            )
        finally:
            os.killpg(pids[first], signal.SIGCONT)
        os.killpg(pids[others[-1]], signal.SIGSTOP)
        try:
            _until(lambda: _refused_events(out, first), f"{first} to refuse the outsider's events")
        finally:
            os.killpg(pids[others[-1]], signal.SIGCONT)

    return hook


def _hold_for_recording(recorder: Outsider):
    """An `on_started` hook for the run the outsider records: the team is held (agent 1 stopped)
    until the outsider's readers matched the target's command writer and an agent's event writer
    (beside its own), so that the run, however short, gives it commands and events to replay."""

    def hook(children) -> None:
        pid = next(c for c in children if c.name == "agent_1").popen.pid
        os.killpg(pid, signal.SIGSTOP)
        try:
            _until(
                lambda: recorder.control_writers >= 1 and recorder.event_writers >= 2,
                "the outsider's readers to match the team's command and event writers",
            )
        finally:
            os.killpg(pid, signal.SIGCONT)

    return hook


@pytest.fixture(scope="module")
def attacked(tmp_path_factory):
    base = tmp_path_factory.mktemp("attacks")
    reference = base / "inprocess"
    run_inprocess(load_scenario(FAST), duration=DURATION, out_dir=reference)
    recorder = Outsider(TARGET, attack=False)
    earlier = _run_with(
        recorder,
        _options(base / "earlier", EARLIER_DURATION, step_timeout=120.0),
        _hold_for_recording(recorder),
    )
    assert earlier.exit_code == 0 and not earlier.cause, earlier
    assert recorder.recorded.control and recorder.recorded.events, "nothing recorded in the earlier run"
    outsider = Outsider(TARGET, attack=True, earlier=recorder.recorded)
    out = base / "attacked"
    outcome = _run_with(
        outsider, _options(out, DURATION, record=True, step_timeout=120.0), _hold_for(outsider, out)
    )
    return reference, out, outcome, outsider


def test_the_attacked_lockstep_run_equals_the_attack_free_run(attacked):
    reference, out, outcome, _ = attacked
    assert outcome.exit_code == ExitCode.OK and not outcome.cause, outcome
    events = rundir.read_events(out)
    assert len(events) >= 5 and events == rundir.read_events(reference)
    traj, ref = rundir.read_trajectory(out), rundir.read_trajectory(reference)
    for key in TRAJECTORY_KEYS:
        np.testing.assert_array_equal(traj[key], ref[key], err_msg=key)
    summary = rundir.read_summary(out)
    assert summary["ok"] and not summary["stop_reason"]


def test_every_attack_is_refused_and_counted_by_topic_and_reason(attacked):
    _, out, _, outsider = attacked
    sent = outsider.sent
    assert (
        min(
            sent.forged_commands,
            sent.forged_events,
            sent.forged_starts,
            sent.replayed_own,
            sent.replayed_earlier,
        )
        > 0
    ), sent
    refused = rundir.read_summary(out)["rejected_messages"]
    sim = refused["simulator"]
    control = sim[f"/agent_{TARGET}/control"]
    # zero tags (typed forgeries), made-up tags and the earlier run's commands, this run's own old ones
    assert control["unsigned"] > 0 and control["bad_tag"] > 0 and control["replay"] > 0, control
    assert control["replay"] <= sent.replayed_own
    # the two forged events before the run (zero tags) and the earlier run's events (its key)
    assert sim["/events"]["unsigned"] >= 2 and sim["/events"]["bad_tag"] >= 1, sim
    # every forged start call was refused, also those while the team was ready and the orchestrator
    # had not started it yet (the simulator's own start is the orchestrator's signed call)
    answers = outsider.start_answers
    assert answers and all(not ok and msg.startswith("refused") for ok, msg in answers), answers
    start = sim["/simulator/start"]
    assert start["unsigned"] >= 1 and start["bad_tag"] >= 1, start
    assert len(answers) <= start["unsigned"] + start["bad_tag"] <= sent.forged_starts, (start, sent)
    assert "refused a call of /simulator/start" in (out / "simulator.log").read_text()
    # the agents refuse them too (reported in their status), the target also the forged observations
    for aid in (1, 2, 3):
        assert refused[f"agent_{aid}"]["/events"]["unsigned"] >= 2, refused
    assert refused[f"agent_{TARGET}"][f"/agent_{TARGET}/observation"]["unsigned"] > 0, refused
    print(f"attacks sent: {sent}; refused: {refused}")


def test_check_passes_the_attacked_run_and_reports_what_it_refused(attacked):
    """The bag holds the outsider's commands too; `check` keeps only those with the team's tag
    (the run directory's team.key) and finds every applied input among them."""
    _, out, _, _ = attacked
    results = {r.name: r for r in check_run(out)}
    assert all(r.ok for r in results.values()), [r for r in results.values() if not r.ok]
    commands = results["applied commands are the agents'"]
    assert "(those with the team's tag)" in commands.detail and commands.detail.endswith(", 0 differ")
    refused = rundir.read_summary(out)["rejected_messages"]
    total = sum(n for t in refused.values() for r in t.values() for n in r.values())
    assert results["refused messages and claims"].detail.startswith(f"{total} messages refused")


def test_strict_stops_the_run_at_the_first_refused_message(tmp_path):
    outcome = _run_with(Outsider(TARGET, attack=True), _options(tmp_path / "run", 60.0, strict=True))
    assert outcome.exit_code == ExitCode.VIOLATION, outcome
    summary = rundir.read_summary(tmp_path / "run")
    assert not summary["ok"] and "strict" in summary["stop_reason"], summary["stop_reason"]
    assert summary["stop_reason"].startswith("refused a message on ")


def test_a_team_key_file_others_can_read_is_refused_in_one_line(tmp_path):
    key = tmp_path / "team.key"
    write_key_file(key, TeamKey.new())
    os.chmod(key, 0o644)
    cli = start_run("--no-plot", "--duration", "1", "--out", str(tmp_path / "run"), "--team-key", str(key))
    _, stderr = cli.communicate(timeout=120)
    assert cli.returncode == 2, stderr
    assert stderr.strip() == (
        f"ltl-coord run: error: --team-key {key}: mode 0644 lets others read the team key (chmod 600 {key})"
    )
    assert not (tmp_path / "run").exists()
    # a node started by hand with it: the same line, exit 2, before it joins any team
    agent = subprocess.run(
        [
            sys.executable,
            "-m",
            "ltl_coord_agent.agent_node",
            "--ros-args",
            "-r",
            "__ns:=/agent_1",
            "-p",
            "agent_id:=1",
            "-p",
            f"scenario:={FAST}",
            "-p",
            f"team_key_file:={key}",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert agent.returncode == 2, agent.stderr
    assert f"agent_node: error: {key}: mode 0644 lets others read the team key" in agent.stderr


def test_sros2_keystore_here_fails_naming_the_missing_plugins(tmp_path):
    cli = start_run(
        "--no-plot", "--duration", "1", "--out", str(tmp_path / "run"), "--sros2-keystore", str(tmp_path)
    )
    _, stderr = cli.communicate(timeout=120)
    assert cli.returncode == 2
    (line,) = stderr.strip().splitlines()
    assert "without the DDS Security plugins (builtin.PKI-DH" in line and "--sros2-keystore" in line
