"""The nodes' two ways of sending the per-step messages — serialized bytes through
`ltl_coord_ros.cdr_wire` (default) and rclpy message objects (LTL_COORD_MESSAGES=objects) —
put the same messages on the wire: a short lockstep run of the near-contact scenario (shortened
holds, goal events) is bit-identical in both modes and equal to the in-process run."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ltl_coord_cli.launch.options import RunOptions
from ltl_coord_cli.launch.orchestrate import run_distributed
from ltl_coord_core.scenario import load_scenario
from ltl_coord_core.sim import rundir
from ltl_coord_core.sim.inprocess import run_inprocess

pytestmark = pytest.mark.integration

SCENARIO = Path(__file__).parent / "data" / "near_contact_events.yaml"
DURATION = 1.5  # [s]


def _run(tmp_path: Path, monkeypatch, messages: str) -> Path:
    monkeypatch.setenv("LTL_COORD_MESSAGES", messages)
    scenario = load_scenario(SCENARIO)
    out = tmp_path / messages
    outcome = run_distributed(
        RunOptions(
            scenario=SCENARIO.resolve(),
            agent_ids=tuple(a.id for a in scenario.agents),
            out_dir=out,
            duration=DURATION,
            progress=False,
        )
    )
    assert outcome.exit_code == 0, outcome.cause
    return out


def test_serialized_and_object_messages_give_the_same_run(tmp_path, monkeypatch):
    runs = {m: _run(tmp_path, monkeypatch, m) for m in ("serialized", "objects")}
    reference = run_inprocess(load_scenario(SCENARIO), duration=DURATION)
    ref_events = [e.to_json() for e in reference.events]
    assert len(ref_events) >= 1 and reference.summary["short_holds"] > 0
    for messages, out in runs.items():
        traj = rundir.read_trajectory(out)
        for key in ("time", "x", "v", "u", "mode", "a_hat"):
            assert np.array_equal(traj[key], reference.trajectory[key], equal_nan=True), (messages, key)
        events = rundir.read_events(out)
        assert [(e["turn"], e["time"], e["agent"], e["point"]) for e in events] == [
            (e["turn"], e["time"], e["agent"], e["point"]) for e in ref_events
        ], messages
