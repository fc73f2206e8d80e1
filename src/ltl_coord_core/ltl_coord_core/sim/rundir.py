"""Run directory: the output format shared by the in-process and the distributed run.

Files (each written atomically: a temporary file in the same directory, then `os.replace`, so a
reader never sees a half-written file and an error leaves no partial file behind):

- `events.jsonl`: one JSON object per goal event, in turn order, keys `turn` (0-based), `time` [s],
  `agent` (id), `point`, `services` (sorted list), `plan_index` (0-based into prefix + suffix),
  `position` ([x, y, z] of the agent at the event [m]).
- `trajectory.npz`: numpy arrays sampled at every control step (exchange) t_k, k = 0..K (K =
  steps; t_k = k T unless the agents' adaptive sample times (`ltl_coord_core.control.sample_time`)
  shortened holds: then more rows than duration / T, every multiple of T still among them): `time` (K+1,)
  [s]; `agent_ids` (N,); `x`, `v` (K+1, N, 3) [m], [m/s]; `u` (K+1, N, 3) [N], the
  input held over [t_k, t_{k+1}) (last row NaN: the run ends at t_K); `a_hat` (K+1, N), the value
  used by u(k); `mode` (K+1, N) md_i in {0, 1}; `kappa`, `plan_index` (K+1, N); `goal_distance`
  (K+1, N) ||x_i - c_{i s_i}|| [m]; `pairs` (Mbar, 2) agent ids of every pair i < j and
  `beta_col` (K+1, Mbar); `initial_edges` (M0, 2) agent ids of E(x(0)) and `beta_con` (K+1, M0).
  A run stopped early by a violation has fewer rows (up to the last completed step). A run over
  its record bound keeps fewer exchanges and the per-window arrays `window_start` [s],
  `window_min_clearance` [m], `window_max_edge_ratio`, `window_max_abs_a_hat`
  (`ltl_coord_core.sim.record_plan`; summary.json's `record` says how).
- `summary.json`: figures of the run, a `ltl_coord_core.runformat.Summary` (`format_version` first).
- `scenario.yaml`: a byte copy of the scenario file the run used (its random draws are seeded, so
  the copy alone reproduces the run and lets `ltl-coord check`/`plot` work after the original moved).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
import zipfile
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np

from ltl_coord_core.runformat import (
    EVENT_KEYS,
    EVENTS_FILE,
    FORMAT_VERSION,
    SCENARIO_FILE,
    SUMMARY_FILE,
    TRAJECTORY_FILE,
    TRAJECTORY_KEYS,
)

__all__ = [
    "EVENT_KEYS",
    "EVENTS_FILE",
    "SCENARIO_FILE",
    "SUMMARY_FILE",
    "TRAJECTORY_FILE",
    "TRAJECTORY_KEYS",
    "TrajectoryFile",
    "TrajectorySpool",
    "json_safe",
    "read_events",
    "read_summary",
    "read_trajectory",
    "write_events",
    "write_scenario_copy",
    "write_summary",
    "write_trajectory",
]


def _atomic_write(path: Path, write: Callable[[IO[bytes]], object]) -> None:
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
    named: dict[str, Any] = {k: np.asarray(v) for k, v in arrays.items()}
    _atomic_write(path, lambda fh: np.savez(fh, **named))
    return path


def write_summary(out_dir: str | Path, summary: Mapping[str, Any]) -> Path:
    """summary.json with `format_version` as its first key."""
    path = Path(out_dir) / SUMMARY_FILE
    versioned = {
        "format_version": FORMAT_VERSION,
        **{k: v for k, v in summary.items() if k != "format_version"},
    }
    text = json.dumps(json_safe(versioned), allow_nan=False, indent=2) + "\n"
    _atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))
    return path


def read_events(run_dir: str | Path) -> list[dict[str, Any]]:
    path = Path(run_dir) / EVENTS_FILE
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]


def read_summary(run_dir: str | Path) -> dict[str, Any]:
    data: dict[str, Any] = json.loads((Path(run_dir) / SUMMARY_FILE).read_text(encoding="utf-8"))
    return data


def read_trajectory(run_dir: str | Path) -> dict[str, np.ndarray]:
    with np.load(Path(run_dir) / TRAJECTORY_FILE) as data:
        return {k: data[k] for k in data.files}


SPOOL_COPY_BLOCK = 1 << 24  # [bytes] copied at a time from a spool file into trajectory.npz


class TrajectorySpool:
    """trajectory.npz written in chunks of rows: each per-sample array is appended to a raw spool
    file beside it (`.trajectory.<key>.part`), and `finish` assembles the archive from them in
    blocks, so a run of any length needs memory for one chunk only.

    The archive is the one `np.savez` writes (uncompressed zip of `<key>.npy` entries, zip64 for
    large entries), so `np.load` reads it unchanged."""

    def __init__(self, out_dir: str | Path) -> None:
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.rows = 0  # rows of the per-sample arrays
        self._rows: dict[str, int] = {}  # key -> rows appended (groups of keys may differ)
        self._files: dict[str, tuple[Path, np.dtype, tuple[int, ...]]] = {}

    def _part(self, key: str) -> Path:
        return self.out_dir / f".trajectory.{key}.part"

    def append(self, chunk: Mapping[str, np.ndarray]) -> None:
        """The next rows: every key of the chunk with the same number of rows, each key with the
        same dtype and row shape each time (keys appended in separate chunks may differ in rows)."""
        rows = {len(a) for a in chunk.values()}
        if len(rows) != 1:
            raise ValueError(f"chunk arrays differ in rows: {sorted(rows)}")
        for key, arr in chunk.items():
            arr = np.ascontiguousarray(arr)
            known = self._files.get(key)
            if known is None:
                known = self._files[key] = (self._part(key), arr.dtype, arr.shape[1:])
                known[0].write_bytes(b"")
            elif (arr.dtype, arr.shape[1:]) != known[1:]:
                raise ValueError(f"chunk array {key!r}: {arr.dtype} {arr.shape[1:]}, expected {known[1:]}")
            with open(known[0], "ab") as fh:
                fh.write(arr.tobytes())
        count = rows.pop()
        for key in chunk:
            self._rows[key] = self._rows.get(key, 0) + count
        if "time" in chunk:
            self.rows += count

    def rows_of(self, key: str) -> int:
        """Rows appended under `key` so far."""
        return self._rows.get(key, 0)

    def finish(self, static: Mapping[str, np.ndarray], order: Iterable[str] = TRAJECTORY_KEYS) -> Path:
        """Write trajectory.npz (atomically) from the spooled rows and the `static` arrays, keys in
        `order` first; remove the spool files."""
        keys = [k for k in order if k in self._files or k in static]
        keys += [k for k in (*self._files, *static) if k not in keys]

        def write(fh: IO[bytes]) -> None:
            with zipfile.ZipFile(fh, "w", zipfile.ZIP_STORED, allowZip64=True) as zf:
                for key in keys:
                    with zf.open(f"{key}.npy", "w", force_zip64=True) as entry:
                        if key in static:
                            np.lib.format.write_array(entry, np.asarray(static[key]), allow_pickle=False)
                            continue
                        path, dtype, row = self._files[key]
                        header = {
                            "descr": np.lib.format.dtype_to_descr(dtype),
                            "fortran_order": False,
                            "shape": (self._rows[key], *row),
                        }
                        np.lib.format.write_array_header_2_0(entry, header)
                        with open(path, "rb") as part:
                            shutil.copyfileobj(part, entry, SPOOL_COPY_BLOCK)

        path = self.out_dir / TRAJECTORY_FILE
        _atomic_write(path, write)
        self.discard()
        return path

    def discard(self) -> None:
        for part, _, _ in self._files.values():
            part.unlink(missing_ok=True)
        self._files.clear()


class TrajectoryFile(Mapping[str, np.ndarray]):
    """trajectory.npz of a run directory as a read-only mapping: each array is read on access."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        with np.load(self.path) as data:
            self._keys = tuple(data.files)

    def __getitem__(self, key: str) -> np.ndarray:
        if key not in self._keys:
            raise KeyError(key)
        with np.load(self.path) as data:
            array: np.ndarray = data[key]
            return array

    def __iter__(self) -> Iterator[str]:
        return iter(self._keys)

    def __len__(self) -> int:
        return len(self._keys)
