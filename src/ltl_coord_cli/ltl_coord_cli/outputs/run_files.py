"""Read a finished run directory (events.jsonl, trajectory.npz, summary.json) plus its scenario.

Shared by `ltl-coord check` and `ltl-coord plot`. Deliberately independent of `ltl_coord_sim`
(the checker must not trust the code that wrote the files): plain `json` and `numpy` reads.

The scenario (radii, sensing radii, priorities, formulas, points, gains) comes from
`scenario.yaml` in the run directory when the writer copied it there, else from the path recorded
in `summary.json["scenario"]`; both are read with the project's scenario loader (input validation
only, no control code).
"""

from __future__ import annotations

import json
import math
import struct
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ltl_coord_core.runformat import (
    EVENTS_FILE,
    PARTIAL_MARKER,
    SCENARIO_FILE,
    SUMMARY_FILE,
    TRAJECTORY_FILE,
    EventRecord,
    RunFormatError,
    Summary,
    check_trajectory,
    event_of,
    summary_of,
    want_services,
)

SCENARIO_COPY = SCENARIO_FILE


class RunDirError(RunFormatError):
    """The run directory is missing a file or a key; the message names which."""


@dataclass(frozen=True)
class AgentFacts:
    id: int
    priority: int  # 1..N, 1 = active first
    radius: float  # r_i [m]
    d_con: float  # d_con,i [m]
    formula: str


@dataclass(frozen=True)
class PlanWord:
    """An agent's plan as (point, services) steps: prefix once, then suffix forever."""

    prefix: tuple[tuple[str, frozenset[str]], ...]
    suffix: tuple[tuple[str, frozenset[str]], ...]

    def step(self, j: int) -> tuple[str, frozenset[str]]:
        """The j-th plan step (0-based, suffix looping) and its plan index."""
        return (
            self.prefix[j] if j < len(self.prefix) else self.suffix[(j - len(self.prefix)) % len(self.suffix)]
        )

    def index(self, j: int) -> int:
        """Plan index s (0-based over prefix then suffix) of the j-th step taken."""
        if j < len(self.prefix):
            return j
        return len(self.prefix) + (j - len(self.prefix)) % len(self.suffix)


@dataclass(frozen=True)
class Uncertainty:
    """What bounds the simulator's unmodelled force of one agent (eq. (1)): B_i, g_i, alpha_i."""

    inertia: np.ndarray  # B_i (3, 3) [kg]
    gravity: np.ndarray  # g_i (3,) [N]
    alpha: float  # alpha_i [1/s]


@dataclass(frozen=True, eq=False)
class RunFiles:
    run_dir: Path
    events: tuple[EventRecord, ...]
    summary: Summary
    trajectory: dict[str, np.ndarray]
    agents: tuple[AgentFacts, ...]  # in trajectory column order
    points: dict[str, np.ndarray]  # name -> (3,) [m]
    plans: dict[int, PlanWord]
    mu_c: float  # goal gain [N/m]
    control_period: float  # T [s]
    scenario_source: Path
    dynamics: tuple[Uncertainty, ...] = ()  # in trajectory column order
    scenario_is_copy: bool = False  # the scenario came from the run directory itself

    def column(self, agent_id: int) -> int:
        return [a.id for a in self.agents].index(agent_id)


def _read_text(path: Path) -> str:
    if not path.is_file():
        raise RunDirError(f"{path} is missing")
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise RunDirError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise RunDirError(f"{path}: cannot read: {exc.strerror or exc}") from None


def _read_json(path: Path) -> Any:
    try:
        return json.loads(_read_text(path))
    except json.JSONDecodeError as exc:
        raise RunDirError(f"{path}: not valid JSON ({exc})") from None
    except RecursionError:
        raise RunDirError(f"{path}: JSON nested too deeply") from None


def read_summary(path: Path) -> Summary:
    return summary_of(_read_json(path), str(path))


def read_events(path: Path) -> tuple[EventRecord, ...]:
    events = []
    for n, line in enumerate(_read_text(path).splitlines(), start=1):
        if not line.strip():
            continue
        try:
            event = json.loads(line)
        except (json.JSONDecodeError, RecursionError) as exc:
            raise RunDirError(f"{path}:{n}: not valid JSON ({exc})") from None
        events.append(event_of(event, f"{path}:{n}"))
    return tuple(events)


def _mapped_members(path: Path) -> dict[str, np.ndarray] | None:
    """The arrays of an uncompressed .npz as read-only memory maps of the file (None when a member
    is compressed): a long run's record is read page by page, never whole."""
    arrays: dict[str, np.ndarray] = {}
    with zipfile.ZipFile(path) as zf, open(path, "rb") as fh:
        for info in zf.infolist():
            if info.compress_type != zipfile.ZIP_STORED or not info.filename.endswith(".npy"):
                return None
            fh.seek(info.header_offset)
            local = fh.read(30)  # the member's local file header
            if len(local) != 30 or local[:4] != b"PK\x03\x04":
                raise ValueError(f"member {info.filename}: no local file header")
            name_len, extra_len = struct.unpack("<HH", local[26:30])
            fh.seek(info.header_offset + 30 + name_len + extra_len)
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
            else:
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
            if dtype.hasobject:
                raise ValueError(f"member {info.filename} holds Python objects")
            name = info.filename[: -len(".npy")]
            if math.prod(shape) == 0:
                arrays[name] = np.zeros(shape, dtype=dtype)
                continue
            arrays[name] = np.memmap(
                path, dtype=dtype, mode="r", offset=fh.tell(), shape=shape, order="F" if fortran else "C"
            )
    return arrays


def read_trajectory(path: Path) -> dict[str, np.ndarray]:
    """trajectory.npz, memory-mapped where it is stored uncompressed (as both backends write it)."""
    if not path.is_file():
        raise RunDirError(f"{path} is missing")
    try:
        mapped = _mapped_members(path) if zipfile.is_zipfile(path) else None
        if mapped is not None:
            arrays = mapped
        else:
            data = np.load(path, allow_pickle=False)
            if not isinstance(data, np.lib.npyio.NpzFile):
                raise RunDirError(f"{path}: not an .npz archive (a bare {type(data).__name__})")
            with data:
                arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zipfile.LargeZipFile) as exc:
        if isinstance(exc, RunDirError):
            raise
        raise RunDirError(f"{path}: not a readable .npz file ({type(exc).__name__}: {exc})") from None
    check_trajectory(arrays, str(path))
    return arrays


def _plan_steps(agent: str, plan: Any, part: str, where: str) -> tuple[tuple[str, frozenset[str]], ...]:
    steps = plan.get(part) if isinstance(plan, dict) else None
    if not isinstance(steps, list):
        raise RunDirError(f"{where}: plans.{agent}.{part} must be a list of {{point, services}} steps")
    out = []
    for n, step in enumerate(steps):
        key = f"{where}: plans.{agent}.{part}[{n}]"
        if not isinstance(step, dict) or not isinstance(step.get("point"), str):
            raise RunDirError(f"{key} must be an object with a point name, got {step!r}")
        out.append((step["point"], frozenset(want_services(step.get("services"), f"{key}.services"))))
    return tuple(out)


def _plan_word(agent: str, plan: Any, where: str) -> PlanWord:
    prefix = _plan_steps(agent, plan, "prefix", where)
    suffix = _plan_steps(agent, plan, "suffix", where)
    if not suffix:
        raise RunDirError(f"{where}: plan of agent {agent} has an empty suffix")
    return PlanWord(prefix, suffix)


def load_run(run_dir: str | Path, scenario_path: str | Path | None = None) -> RunFiles:
    """Every file of a finished run; RunDirError naming the first missing or malformed piece.

    `scenario_path`: the user's own scenario file to check against; otherwise the run's copy
    (`scenario.yaml`), else the path recorded in summary.json."""
    from ltl_coord_core.scenario import ScenarioError, load_scenario

    root = Path(run_dir)
    if not root.is_dir():
        raise RunDirError(f"run directory {root} does not exist")
    if (root / PARTIAL_MARKER).exists():
        raise RunDirError(
            f"{root} is a partial run directory (its writer did not finish: {root / PARTIAL_MARKER})"
        )
    summary_path = root / SUMMARY_FILE
    summary = read_summary(summary_path)
    events = read_events(root / EVENTS_FILE)
    trajectory = read_trajectory(root / TRAJECTORY_FILE)

    is_copy = False
    if scenario_path is not None:
        source = Path(scenario_path)
        if not source.is_file():
            raise RunDirError(f"--scenario {source}: no such file")
    else:
        source = root / SCENARIO_COPY
        is_copy = source.is_file()
        if not is_copy:
            recorded = summary.get("scenario")
            if not isinstance(recorded, str) or not recorded:
                raise RunDirError(f"{root} has no {SCENARIO_COPY} and summary.json names no scenario")
            source = Path(recorded)
            if not source.is_file():
                raise RunDirError(
                    f"scenario {source} named by {summary_path} does not exist "
                    f"(and {root} has no {SCENARIO_COPY})"
                )
    try:
        scenario = load_scenario(source)
    except ScenarioError as exc:
        raise RunDirError(f"scenario {source}: {exc}") from None

    specs = {a.id: a for a in scenario.agents}
    ids = [int(i) for i in trajectory["agent_ids"]]
    unknown = [i for i in ids if i not in specs]
    if unknown:
        raise RunDirError(f"trajectory agents {unknown} are not in scenario {source}")
    missing = sorted(set(specs) - set(ids))
    if missing:
        raise RunDirError(f"scenario {source} has agents {missing} that the trajectory does not record")
    agents = tuple(
        AgentFacts(i, int(specs[i].priority), float(specs[i].radius), float(specs[i].d_con), specs[i].formula)
        for i in ids
    )
    dynamics = tuple(
        Uncertainty(
            np.asarray(specs[i].inertia, dtype=float),
            np.asarray(specs[i].gravity, dtype=float),
            float(specs[i].alpha),
        )
        for i in ids
    )

    raw_plans = summary["plans"]
    plans = {}
    for i in ids:
        if str(i) not in raw_plans:
            raise RunDirError(f"{summary_path}: 'plans' has no plan for agent {i}")
        plans[i] = _plan_word(str(i), raw_plans[str(i)], str(summary_path))

    return RunFiles(
        root,
        events,
        summary,
        trajectory,
        agents,
        {k: np.asarray(v, dtype=float) for k, v in scenario.points.items()},
        plans,
        float(scenario.gains.mu_c),
        float(summary["control_period"]),
        source,
        dynamics,
        is_copy,
    )
