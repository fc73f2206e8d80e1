"""Run directory: the output format shared by the in-process and the distributed run.

Files (each written atomically: a temporary file in the same directory, then `os.replace`, so a
reader never sees a half-written file and an error leaves no partial file behind):

- `events.jsonl`: one JSON object per goal event, in turn order, keys `turn` (0-based), `time` [s],
  `agent` (id), `point`, `services` (sorted list), `plan_index` (0-based into prefix + suffix),
  `position` ([x, y, z] of the agent at the event [m]).
- `trajectory.npz`: numpy arrays sampled at every control step (exchange) t_k, k = 0..K (K =
  steps; t_k = k T unless the adaptive sample-and-hold of `ltl_coord_core.sim.sample_hold` shortened
  holds: then more rows than duration / T, every multiple of T still among them): `time` (K+1,) [s]; `agent_ids` (N,); `x`, `v` (K+1, N, 3) [m], [m/s]; `u` (K+1, N, 3) [N], the
  input held over [t_k, t_{k+1}) (last row NaN: the run ends at t_K); `a_hat` (K+1, N), the value
  used by u(k); `mode` (K+1, N) md_i in {0, 1}; `kappa`, `plan_index` (K+1, N); `goal_distance`
  (K+1, N) ||x_i - c_{i s_i}|| [m]; `pairs` (Mbar, 2) agent ids of every pair i < j and
  `beta_col` (K+1, Mbar); `initial_edges` (M0, 2) agent ids of E(x(0)) and `beta_con` (K+1, M0).
  A run stopped early by a violation has fewer rows (up to the last completed step).
- `summary.json`: figures of the run (see `ltl_coord_core.sim.stepper` for the keys).
- `scenario.yaml`: a byte copy of the scenario file the run used (its random draws are seeded, so
  the copy alone reproduces the run and lets `ltl-coord check`/`plot` work after the original moved).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

EVENTS_FILE = "events.jsonl"
TRAJECTORY_FILE = "trajectory.npz"
SUMMARY_FILE = "summary.json"
SCENARIO_FILE = "scenario.yaml"

EVENT_KEYS = ("turn", "time", "agent", "point", "services", "plan_index", "position")
TRAJECTORY_KEYS = (
    "time", "agent_ids", "x", "v", "u", "a_hat", "mode", "kappa", "plan_index", "goal_distance",
    "pairs", "beta_col", "initial_edges", "beta_con",
)


def _atomic_write(path: Path, write) -> None:
    """Write through `write(file)` into a temporary sibling, then rename over `path`."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def write_scenario_copy(out_dir: str | Path, scenario_path: str | Path) -> Path:
    """Copy the scenario file into the run directory as `scenario.yaml` (atomically)."""
    data = Path(scenario_path).read_bytes()
    path = Path(out_dir) / SCENARIO_FILE
    _atomic_write(path, lambda fh: fh.write(data))
    return path


def json_safe(value: Any) -> Any:
    """Replace non-finite floats by None (JSON has no NaN/Infinity), numpy scalars by Python ones."""
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, (set, frozenset)):
        return sorted(json_safe(v) for v in value)
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        out = float(value)
        return out if math.isfinite(out) else None
    return value


def write_events(out_dir: str | Path, events: Iterable[Mapping[str, Any]]) -> Path:
    path = Path(out_dir) / EVENTS_FILE
    lines = [json.dumps(json_safe(e), allow_nan=False, sort_keys=False) + "\n" for e in events]
    _atomic_write(path, lambda fh: fh.write("".join(lines).encode("utf-8")))
    return path


def write_trajectory(out_dir: str | Path, arrays: Mapping[str, np.ndarray]) -> Path:
    path = Path(out_dir) / TRAJECTORY_FILE
    _atomic_write(path, lambda fh: np.savez(fh, **{k: np.asarray(v) for k, v in arrays.items()}))
    return path


def write_summary(out_dir: str | Path, summary: Mapping[str, Any]) -> Path:
    path = Path(out_dir) / SUMMARY_FILE
    text = json.dumps(json_safe(summary), allow_nan=False, indent=2) + "\n"
    _atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))
    return path


def read_events(run_dir: str | Path) -> list[dict[str, Any]]:
    path = Path(run_dir) / EVENTS_FILE
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]


def read_summary(run_dir: str | Path) -> dict[str, Any]:
    return json.loads((Path(run_dir) / SUMMARY_FILE).read_text(encoding="utf-8"))


def read_trajectory(run_dir: str | Path) -> dict[str, np.ndarray]:
    with np.load(Path(run_dir) / TRAJECTORY_FILE) as data:
        return {k: data[k] for k in data.files}
