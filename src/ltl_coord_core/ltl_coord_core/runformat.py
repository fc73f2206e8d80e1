"""The run directory format, version `FORMAT_VERSION`: file names, record types and their checks.

One definition shared by the writer (`ltl_coord_core.sim.stepper` through `ltl_coord_core.sim.rundir`)
and every reader (`ltl-coord check`, `plot`, `campaign`). It imports nothing of `control` or `sim`, so
the checker can read a run without the code that wrote it.

Files of a run directory:

- `events.jsonl`: one `EventRecord` per line, in turn order.
- `trajectory.npz`: the arrays of `TRAJECTORY_KEYS`, one row per recorded exchange t_k (see
  `sim.rundir`); a run longer than its record bound keeps fewer exchanges and the arrays of
  `WINDOW_KEYS`, one row per window (`sim.record_plan`; summary.json's `record` says how).
- `summary.json`: a `Summary` (`format_version` first).
- `scenario.yaml`: a byte copy of the scenario the run used.
- `PARTIAL`: present only in a run directory that is still being written or whose writer died.

The readers here (`summary_of`, `event_of`, `check_trajectory`) check every field they return and
raise `RunFormatError` naming the file, the line or key and what was wrong.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, NotRequired, TypedDict, TypeGuard

import numpy as np

FORMAT_VERSION = 2

EVENTS_FILE = "events.jsonl"
TRAJECTORY_FILE = "trajectory.npz"
SUMMARY_FILE = "summary.json"
SCENARIO_FILE = "scenario.yaml"
PARTIAL_MARKER = "PARTIAL"

EVENT_KEYS = ("turn", "time", "agent", "point", "services", "plan_index", "position")
EVENT_REQUIRED = ("turn", "time", "agent", "point", "services")
TRAJECTORY_KEYS = (
    "time",
    "agent_ids",
    "x",
    "v",
    "u",
    "a_hat",
    "mode",
    "kappa",
    "plan_index",
    "goal_distance",
    "failsafe",
    "pairs",
    "beta_col",
    "initial_edges",
    "beta_con",
)
TRAJECTORY_REQUIRED = ("time", "agent_ids", "x")
# per-window extremes of a decimated record, one row per window [j W, (j + 1) W) of the run
WINDOW_KEYS = (
    "window_start",  # [s]
    "window_min_clearance",  # smallest clearance the monitor saw [m] (inf: no pair)
    "window_max_edge_ratio",  # largest initial-edge ratio it saw [1] (NaN: no initial edge)
    "window_max_abs_a_hat",  # largest |a_hat_i| of the window's exchanges (NaN: none recorded)
)
# per-sample arrays and the shape of one row (N = number of agents)
_ROW_SHAPES: dict[str, tuple[str, ...]] = {
    "x": ("N", "3"),
    "v": ("N", "3"),
    "u": ("N", "3"),
    "a_hat": ("N",),
    "mode": ("N",),
    "kappa": ("N",),
    "plan_index": ("N",),
    "goal_distance": ("N",),
    "failsafe": ("N",),
}

BACKENDS = ("inprocess", "ros")


class RunFormatError(ValueError):
    """A run directory file is missing, unreadable or malformed; the message names file and key."""


class EventRecord(TypedDict):
    turn: int  # 0-based
    time: float  # [s]
    agent: int
    point: str
    services: list[str]  # sorted
    plan_index: NotRequired[int]  # 0-based into prefix + suffix
    position: NotRequired[list[float]]  # [m]


class GoalTime(TypedDict):
    turn: int
    time: float  # [s]
    agent: int
    point: str


class PlanStepRecord(TypedDict):
    point: str
    services: list[str]


class PlanRecord(TypedDict):
    prefix: list[PlanStepRecord]
    suffix: list[PlanStepRecord]


class ViolationRecord(TypedDict):
    kind: str
    time: float  # [s]
    agents: list[int]
    value: float | None


class RecordRecord(TypedDict):
    """summary.json's `record`: how trajectory.npz was kept (`sim.record_plan.RecordPlan`)."""

    decimated: bool
    max_bytes: int | None  # the bound [bytes]
    rows: int  # exchanges written
    stride: int  # W / T
    window: float  # W [s]
    full_rate_until: float | None  # [s] every exchange before it is kept (decimated records)
    windows: int  # rows of the WINDOW_KEYS arrays


class AdaptationRecord(TypedDict):
    """summary.json's `adaptation`: the scenario's law and each agent's bound (null: eq. (4))."""

    law: str  # "paper" or "projection"
    a_bar: dict[str, float | None]


class Summary(TypedDict):
    """summary.json. Figures [s] and [m] as in the stepper; `None` where JSON has no number."""

    format_version: int
    backend: str  # one of BACKENDS
    scenario: str | None
    scenario_name: str | None
    seed: int
    duration: float  # [s]
    control_period: float  # T [s]
    integration_step: float  # [s]
    substeps: int
    steps: int
    sim_time: float  # [s]
    wall_time: float  # [s]
    steps_per_second: float | None
    ok: bool
    stop_reason: str | None
    goals_reached: int
    goal_times: list[GoalTime]
    first_goal_times: dict[str, float | None]
    first_goal_order: list[int]
    behaviours: dict[str, list[list[str]]]
    plans: dict[str, PlanRecord]
    initial_edges: list[list[int]]
    min_clearance: float | None  # [m]
    min_clearance_pair: list[int] | None
    min_clearance_time: float | None  # [s]
    max_edge_ratio: float | None  # [1]
    max_edge_ratio_edge: list[int] | None
    max_edge_ratio_time: float | None  # [s]
    collisions: list[ViolationRecord]
    connectivity_breaks: list[ViolationRecord]
    non_finite: list[ViolationRecord]
    hybrid_violations: list[ViolationRecord]
    a_hat_final: dict[str, float | None]
    a_hat_max: float | None
    shrunk_steps: int
    short_holds: int
    saturated_holds: int
    min_hold: float  # [s]
    kappa_divergence: int
    kappa_divergence_time: float | None  # [s]
    active_overlap_steps: int
    longest_no_active_steps: int
    record: RecordRecord
    adaptation: AdaptationRecord
    # the ROS backend's simulator adds these
    mode: NotRequired[str]
    rate: NotRequired[float | None]
    late_commands: NotRequired[int]
    missing_commands: NotRequired[int]
    # realtime: observations whose command never came while a later one's came on time (lost on
    # the link, either way), of them those that never reached their agent and those whose command
    # was lost (`sim.answer_ledger`), and per agent id what became of each observation sent
    # (lockstep: {})
    lost_samples: NotRequired[int]
    lost_observations: NotRequired[int]
    lost_commands: NotRequired[int]
    # {"on_time", "late", "lost", "lost_observations", "lost_commands", "skipped", "open"}
    answers_by_agent: NotRequired[dict[str, dict[str, int]]]
    invalid_commands: NotRequired[int]
    rejected_claims: NotRequired[int]  # goal events the physics contradicts (not recorded)
    # messages refused for their tag: {receiver ("simulator", "agent_<id>"): {topic: {reason: n}}}
    rejected_messages: NotRequired[dict[str, dict[str, dict[str, int]]]]
    handover_steps: NotRequired[int]
    handover_overlap_steps: NotRequired[int]
    longest_handover_overlap: NotRequired[float]
    timed_out_agents: NotRequired[list[int]]
    # realtime, at a step-timeout stop: other agents whose held command had expired then
    silent_agents: NotRequired[list[int]]
    dropped_messages: NotRequired[dict[str, int]]
    real_time_factor: NotRequired[float | None]
    # the realtime overload rules (`sim.overload.OVERLOAD_KEYS`); every summary the session writes
    # has them, in lockstep with the neutral values (None, [], 0)
    on_overload: NotRequired[str | None]  # "slow" or "stop"
    rate_requested: NotRequired[float | None]  # [1]
    rate_final: NotRequired[float | None]  # [1]
    rate_min: NotRequired[float | None]  # [1]
    rate_changes: NotRequired[list[list[float]]]  # rows [wall s since start, step, rate]
    slowdowns: NotRequired[int]
    held_age_max: NotRequired[float | None]  # [s] sim
    expired_commands: NotRequired[int]
    overloaded_agents: NotRequired[list[int]]
    lossy_agents: NotRequired[list[int]]  # behind with their commands on time: samples lost on the link


# --------------------------------------------------------------------------- field checks


def _where(source: str, key: str) -> str:
    return f"{source}: {key}" if key else source


def _is_int(value: object) -> TypeGuard[int]:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: object) -> TypeGuard[int | float]:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(float(value))


def want_int(data: Mapping[str, Any], key: str, source: str, minimum: int = 0) -> int:
    value = data.get(key)
    if not _is_int(value) or value < minimum:
        raise RunFormatError(f"{_where(source, key)} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def want_number(data: Mapping[str, Any], key: str, source: str) -> float:
    value = data.get(key)
    if not _is_number(value):
        raise RunFormatError(f"{_where(source, key)} must be a finite number, got {value!r}")
    return float(value)


def want_optional_number(data: Mapping[str, Any], key: str, source: str) -> float | None:
    if key in data and data[key] is None:
        return None
    value = data.get(key)
    if not _is_number(value):
        raise RunFormatError(f"{_where(source, key)} must be a finite number or null, got {value!r}")
    return float(value)


def want_str(data: Mapping[str, Any], key: str, source: str, optional: bool = False) -> str | None:
    value = data.get(key)
    if value is None and optional and key in data:
        return None
    if not isinstance(value, str):
        raise RunFormatError(f"{_where(source, key)} must be a string, got {value!r}")
    return value


def want_list(data: Mapping[str, Any], key: str, source: str) -> list[Any]:
    value = data.get(key)
    if not isinstance(value, list):
        raise RunFormatError(f"{_where(source, key)} must be a list, got {value!r}")
    return value


def want_mapping(data: Mapping[str, Any], key: str, source: str) -> dict[str, Any]:
    value = data.get(key)
    if not isinstance(value, dict):
        raise RunFormatError(f"{_where(source, key)} must be a mapping, got {value!r}")
    return value


def want_services(value: object, where: str) -> list[str]:
    if not isinstance(value, list) or not all(isinstance(s, str) for s in value):
        raise RunFormatError(f"{where} must be a list of service names, got {value!r}")
    return list(value)


# --------------------------------------------------------------------------- readers


def event_of(obj: object, source: str) -> EventRecord:
    """One line of events.jsonl, every field checked (`source`: 'file:line')."""
    if not isinstance(obj, dict):
        raise RunFormatError(f"{source}: an event must be a JSON object, got {obj!r}")
    missing = [k for k in EVENT_REQUIRED if k not in obj]
    if missing:
        raise RunFormatError(f"{source}: event lacks key(s) {', '.join(missing)}")
    event = EventRecord(
        turn=want_int(obj, "turn", source),
        time=want_number(obj, "time", source),
        agent=want_int(obj, "agent", source, minimum=1),
        point=str(want_str(obj, "point", source)),
        services=want_services(obj["services"], f"{source}: services"),
    )
    if event["time"] < 0:
        raise RunFormatError(f"{source}: time must be >= 0, got {event['time']!r}")
    if "plan_index" in obj:
        event["plan_index"] = want_int(obj, "plan_index", source)
    if "position" in obj:
        pos = obj["position"]
        if not isinstance(pos, list) or len(pos) != 3 or not all(_is_number(p) for p in pos):
            raise RunFormatError(f"{source}: position must be [x, y, z] (finite numbers), got {pos!r}")
        event["position"] = [float(p) for p in pos]
    return event


_SUMMARY_INTS = ("steps", "substeps", "goals_reached", "shrunk_steps", "short_holds", "saturated_holds")
_SUMMARY_NUMBERS = ("duration", "control_period", "sim_time", "wall_time", "min_hold")
_SUMMARY_OPTIONAL_NUMBERS = ("min_clearance", "max_edge_ratio", "a_hat_max")
_SUMMARY_LISTS = (
    "goal_times",
    "first_goal_order",
    "initial_edges",
    "collisions",
    "connectivity_breaks",
    "non_finite",
    "hybrid_violations",
)
_SUMMARY_MAPPINGS = ("first_goal_times", "behaviours", "plans", "a_hat_final")


def summary_of(data: object, source: str) -> Summary:
    """summary.json, its version and the type of every headline figure checked."""
    if not isinstance(data, dict):
        raise RunFormatError(f"{source}: must be a JSON object, got {type(data).__name__}")
    version = data.get("format_version")
    if version != FORMAT_VERSION:
        raise RunFormatError(
            f"{source}: format_version is {version!r}, this program reads version "
            f"{FORMAT_VERSION} (write the run again with this version)"
        )
    backend = want_str(data, "backend", source)
    if backend not in BACKENDS:
        raise RunFormatError(f"{source}: backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    for key in _SUMMARY_INTS:
        want_int(data, key, source)
    for key in _SUMMARY_NUMBERS:
        want_number(data, key, source)
    for key in _SUMMARY_OPTIONAL_NUMBERS:
        want_optional_number(data, key, source)
    for key in _SUMMARY_LISTS:
        want_list(data, key, source)
    for key in _SUMMARY_MAPPINGS:
        want_mapping(data, key, source)
    if not isinstance(data.get("ok"), bool):
        raise RunFormatError(f"{source}: ok must be true or false, got {data.get('ok')!r}")
    if float(data["control_period"]) <= 0:
        raise RunFormatError(f"{source}: control_period must be > 0, got {data['control_period']!r}")
    for key in ("collisions", "connectivity_breaks", "non_finite", "hybrid_violations"):
        for n, item in enumerate(data[key]):
            if not isinstance(item, dict) or not isinstance(item.get("kind"), str):
                raise RunFormatError(f"{source}: {key}[{n}] must be an object with a kind, got {item!r}")
    record = want_mapping(data, "record", source)
    where = f"{source}: record"
    if not isinstance(record.get("decimated"), bool):
        raise RunFormatError(f"{where}: decimated must be true or false, got {record.get('decimated')!r}")
    for key in ("rows", "windows"):
        want_int(record, key, where)
    want_int(record, "stride", where, minimum=1)
    want_number(record, "window", where)
    if record["decimated"]:
        want_number(record, "full_rate_until", where)
    adaptation = want_mapping(data, "adaptation", source)
    want_str(adaptation, "law", f"{source}: adaptation")
    bars = want_mapping(adaptation, "a_bar", f"{source}: adaptation")
    for agent, bar in bars.items():
        if bar is not None and not _is_number(bar):
            raise RunFormatError(
                f"{source}: adaptation: a_bar[{agent}] must be a number or null, got {bar!r}"
            )
    summary: Summary = data  # type: ignore[assignment]  # every field above checked
    return summary


def check_trajectory(arrays: Mapping[str, np.ndarray], source: str) -> None:
    """The arrays' presence, dtypes and shapes agree with one another (K+1 rows, N agents)."""
    missing = [k for k in TRAJECTORY_REQUIRED if k not in arrays]
    if missing:
        raise RunFormatError(f"{source} lacks array(s) {', '.join(missing)}")
    for key, arr in arrays.items():
        if arr.dtype.kind not in "biuf":
            raise RunFormatError(f"{source}: array {key!r} must be numeric, got dtype {arr.dtype}")
    time = arrays["time"]
    ids = arrays["agent_ids"]
    if time.ndim != 1 or time.size == 0:
        raise RunFormatError(f"{source}: 'time' must be a non-empty 1-d array, got shape {time.shape}")
    if ids.ndim != 1 or ids.size == 0 or ids.dtype.kind not in "iu":
        raise RunFormatError(
            f"{source}: 'agent_ids' must be a non-empty 1-d integer array, "
            f"got shape {ids.shape} dtype {ids.dtype}"
        )
    if len(set(ids.tolist())) != ids.size:
        raise RunFormatError(f"{source}: 'agent_ids' has duplicates: {ids.tolist()}")
    if not np.all(np.isfinite(time)) or np.any(np.diff(time) <= 0):
        raise RunFormatError(f"{source}: 'time' must be finite and strictly increasing")
    rows, n = time.size, ids.size
    dims = {"N": n, "3": 3}
    for key, row in _ROW_SHAPES.items():
        if key not in arrays:
            continue
        want = (rows,) + tuple(dims[d] for d in row)
        if arrays[key].shape != want:
            raise RunFormatError(
                f"{source}: array {key!r} has shape {arrays[key].shape}, expected {want} "
                f"({rows} samples, {n} agents)"
            )
    present = [k for k in WINDOW_KEYS if k in arrays]
    if present and len(present) != len(WINDOW_KEYS):
        raise RunFormatError(f"{source}: has {', '.join(present)} but not all of {', '.join(WINDOW_KEYS)}")
    if present:
        windows = arrays[WINDOW_KEYS[0]].shape
        if len(windows) != 1 or any(arrays[k].shape != windows for k in WINDOW_KEYS):
            raise RunFormatError(f"{source}: the window arrays must be 1-d of one length")
    for key in ("pairs", "initial_edges"):
        if key in arrays and (arrays[key].ndim != 2 or arrays[key].shape[1] != 2):
            raise RunFormatError(f"{source}: array {key!r} must have shape (M, 2), got {arrays[key].shape}")
