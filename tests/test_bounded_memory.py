"""A run streamed to disk needs the same memory however long it is: the traced peak of a run of
2N steps equals that of a run of N steps within a small constant (a record that grows with the run,
or one allocated for the whole duration, adds about 0.5 KB per step of the paper scenario)."""

from __future__ import annotations

import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from ltl_coord_core.ltl.planner import Plan
from ltl_coord_core.scenario import Scenario
from ltl_coord_core.sim import rundir
from ltl_coord_core.sim.inprocess import InProcessTeam

STEPS = 2000  # N: control steps of the shorter run
WINDOW = 256  # record rows in memory: both runs flush many times
KEEP = 32
SLACK = 200_000  # [bytes] allowed difference of the two peaks (2N - N steps of record: ~1.1 MB)


def _streamed_peak(scenario: Scenario, plans: dict[int, Plan], steps: int, out: Path) -> int:
    """Traced peak [bytes] of a streamed in-process run of `steps` control steps, written to `out`."""
    duration = steps * scenario.simulation.control_period
    tracemalloc.start()
    try:
        team = InProcessTeam(scenario, duration, plans)
        team.sim.stream_to(out, window=WINDOW, keep=KEEP)
        while team.running:
            team.step()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    team.finish(out)  # assembles trajectory.npz in blocks of rundir.SPOOL_COPY_BLOCK bytes
    assert team.sim.recorded == steps + 1
    return peak


def test_streamed_run_peak_memory_does_not_grow_with_its_length(
    scenario: Scenario, plans: dict[int, Plan], tmp_path: Path
) -> None:
    short = _streamed_peak(scenario, plans, STEPS, tmp_path / "short")
    long = _streamed_peak(scenario, plans, 2 * STEPS, tmp_path / "long")
    assert long - short < SLACK, f"peak {short} B after {STEPS} steps, {long} B after {2 * STEPS}"
    # the streamed record is the whole run
    assert len(rundir.read_trajectory(tmp_path / "long")["time"]) == 2 * STEPS + 1


def test_small_window_stream_equals_the_in_memory_record(
    scenario: Scenario, plans: dict[int, Plan], tmp_path: Path
) -> None:
    """Flushing every WINDOW - KEEP rows writes exactly the record an unstreamed run keeps."""
    duration = 700 * scenario.simulation.control_period
    memory = InProcessTeam(scenario, duration, plans)
    while memory.running:
        memory.step()
    expected = {k: np.asarray(v) for k, v in memory.sim.trajectory().items()}
    streamed = InProcessTeam(scenario, duration, plans)
    streamed.sim.stream_to(tmp_path, window=WINDOW, keep=KEEP)
    while streamed.running:
        streamed.step()
    streamed.finish(tmp_path)
    got = rundir.read_trajectory(tmp_path)
    assert sorted(got) == sorted(expected)
    for key, arr in expected.items():
        np.testing.assert_array_equal(got[key], arr, err_msg=key)


@pytest.mark.parametrize(("window", "keep"), [(256, 0), (256, 256), (10, 20)])
def test_stream_to_rejects_a_keep_outside_the_window(
    scenario: Scenario, plans: dict[int, Plan], tmp_path: Path, window: int, keep: int
) -> None:
    team = InProcessTeam(scenario, 1.0, plans)
    with pytest.raises(ValueError, match="keep"):
        team.sim.stream_to(tmp_path, window=window, keep=keep)


def test_a_run_directorys_record_is_read_memory_mapped_and_equal_to_numpys(scenario, plans, tmp_path):
    # The streamed record's writer stores the arrays uncompressed (as np.savez does), so the readers
    # map them page by page instead of loading a long run whole; a compressed file is still read.
    from ltl_coord_cli.outputs.run_files import read_trajectory
    from ltl_coord_core.sim.inprocess import run_inprocess

    run_inprocess(scenario, duration=0.5, out_dir=tmp_path / "run", plans=plans)
    path = tmp_path / "run" / rundir.TRAJECTORY_FILE
    mapped = read_trajectory(path)
    with np.load(path) as ref:
        expected = {k: ref[k] for k in ref.files}
    assert set(mapped) == set(expected)
    for key, want in expected.items():
        assert isinstance(mapped[key], np.memmap), key
        assert mapped[key].dtype == want.dtype and mapped[key].shape == want.shape
        assert np.array_equal(mapped[key], want, equal_nan=want.dtype.kind == "f"), key
    np.savez_compressed(tmp_path / "c.npz", **expected)
    compressed = read_trajectory(tmp_path / "c.npz")
    assert not any(isinstance(v, np.memmap) for v in compressed.values())
    assert all(np.array_equal(compressed[k], v, equal_nan=v.dtype.kind == "f") for k, v in expected.items())
