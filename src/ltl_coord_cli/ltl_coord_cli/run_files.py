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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

EVENTS_FILE = "events.jsonl"
TRAJECTORY_FILE = "trajectory.npz"
SUMMARY_FILE = "summary.json"
SCENARIO_COPY = "scenario.yaml"

TRAJECTORY_REQUIRED = ("time", "agent_ids", "x")


class RunDirError(ValueError):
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
        return self.prefix[j] if j < len(self.prefix) else self.suffix[(j - len(self.prefix)) % len(self.suffix)]

    def index(self, j: int) -> int:
        """Plan index s (0-based over prefix then suffix) of the j-th step taken."""
        if j < len(self.prefix):
            return j
        return len(self.prefix) + (j - len(self.prefix)) % len(self.suffix)


@dataclass(frozen=True, eq=False)
class RunFiles:
    run_dir: Path
    events: tuple[dict[str, Any], ...]
    summary: dict[str, Any]
    trajectory: dict[str, np.ndarray]
    agents: tuple[AgentFacts, ...]  # in trajectory column order
    points: dict[str, np.ndarray]  # name -> (3,) [m]
    plans: dict[int, PlanWord]
    mu_c: float  # goal gain [N/m]
    control_period: float  # T [s]
    scenario_source: Path

    def column(self, agent_id: int) -> int:
        return [a.id for a in self.agents].index(agent_id)


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise RunDirError(f"{path} is missing") from None
    except json.JSONDecodeError as exc:
        raise RunDirError(f"{path}: not valid JSON ({exc})") from None


def read_events(path: Path) -> tuple[dict[str, Any], ...]:
    if not path.is_file():
        raise RunDirError(f"{path} is missing")
    events = []
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip():
            continue
        try:
            event = json.loads(line)
        except json.JSONDecodeError as exc:
            raise RunDirError(f"{path}:{n}: not valid JSON ({exc})") from None
        missing = [k for k in ("turn", "time", "agent", "point", "services") if k not in event]
        if missing:
            raise RunDirError(f"{path}:{n}: event lacks key(s) {', '.join(missing)}")
        events.append(event)
    return tuple(events)


def read_trajectory(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise RunDirError(f"{path} is missing")
    try:
        with np.load(path) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError) as exc:
        raise RunDirError(f"{path}: not a readable .npz file ({exc})") from None
    missing = [k for k in TRAJECTORY_REQUIRED if k not in arrays]
    if missing:
        raise RunDirError(f"{path} lacks array(s) {', '.join(missing)}")
    return arrays


def _plan_word(agent: str, plan: Any, where: str) -> PlanWord:
    try:
        prefix = tuple((s["point"], frozenset(s["services"])) for s in plan["prefix"])
        suffix = tuple((s["point"], frozenset(s["services"])) for s in plan["suffix"])
    except (KeyError, TypeError):
        raise RunDirError(f"{where}: plan of agent {agent} lacks prefix/suffix steps "
                          "with point and services") from None
    if not suffix:
        raise RunDirError(f"{where}: plan of agent {agent} has an empty suffix")
    return PlanWord(prefix, suffix)


def load_run(run_dir: str | Path) -> RunFiles:
    """Every file of a finished run; RunDirError naming the first missing piece."""
    from ltl_coord_core.scenario import ScenarioError, load_scenario

    root = Path(run_dir)
    if not root.is_dir():
        raise RunDirError(f"run directory {root} does not exist")
    summary = _read_json(root / SUMMARY_FILE)
    events = read_events(root / EVENTS_FILE)
    trajectory = read_trajectory(root / TRAJECTORY_FILE)

    source = root / SCENARIO_COPY
    if not source.is_file():
        recorded = summary.get("scenario")
        if not recorded:
            raise RunDirError(f"{root} has no {SCENARIO_COPY} and summary.json names no scenario")
        source = Path(recorded)
        if not source.is_file():
            raise RunDirError(f"scenario {source} named by {root / SUMMARY_FILE} does not exist "
                              f"(and {root} has no {SCENARIO_COPY})")
    try:
        scenario = load_scenario(source)
    except ScenarioError as exc:
        raise RunDirError(f"scenario {source}: {exc}") from None

    specs = {a.id: a for a in scenario.agents}
    ids = [int(i) for i in trajectory["agent_ids"]]
    unknown = [i for i in ids if i not in specs]
    if unknown:
        raise RunDirError(f"trajectory agents {unknown} are not in scenario {source}")
    agents = tuple(AgentFacts(i, int(specs[i].priority), float(specs[i].radius),
                              float(specs[i].d_con), specs[i].formula) for i in ids)

    raw_plans = summary.get("plans")
    if raw_plans is None:
        raise RunDirError(f"{root / SUMMARY_FILE} lacks key 'plans' (agent -> prefix/suffix)")
    plans = {}
    for i in ids:
        if str(i) not in raw_plans:
            raise RunDirError(f"{root / SUMMARY_FILE}: 'plans' has no plan for agent {i}")
        plans[i] = _plan_word(str(i), raw_plans[str(i)], str(root / SUMMARY_FILE))

    time = np.asarray(trajectory["time"], dtype=float)
    period = summary.get("control_period")
    if period is None:
        period = float(time[1] - time[0]) if time.size > 1 else scenario.simulation.control_period
    return RunFiles(root, events, summary, trajectory, agents,
                    {k: np.asarray(v, dtype=float) for k, v in scenario.points.items()}, plans,
                    float(scenario.gains.mu_c), float(period), source)
