"""Scenario files (YAML): the one input format of the project, loaded and validated here.

A scenario holds the points of interest, the agents (geometry, dynamics, uncertainty model,
labels, task formula), the controller gains and the simulation settings. `load_scenario` reads
a file, rejects unknown or duplicate keys, checks the paper's standing assumptions and returns
frozen values. Every error is a `ScenarioError` whose text names the YAML key path
(`agents[2].inertia`, list indices 0-based as in the file) and the reason.

Random parameters (`{random: [lo, hi]}`) are drawn uniformly from a stream seeded by
`simulation.seed`, the agent's `id` and the parameter name, so a draw does not depend on the
order of the agents in the file nor on which other parameters are random.

Keys (units in brackets; `scenarios/paper.yaml` is a commented example):

    name: str (optional, default: file stem)      description: str (optional)
    points: {NAME: [x, y, z] [m], ...}            (file order kept)
    agent_defaults: {any of radius, d_con, inertia, gravity, uncertainty, fbar_scale, a_bar}
    agents:                                        (list; sorted by id after loading)
      - id: int >= 1, unique
        priority: int, distinct (normalised to 1..N by rank; 1 is active first)
        initial_position: [x, y, z] [m]
        radius: r_i > 0 [m]         d_con: d_con,i > max_j (r_i + r_j) [m]
        inertia: b [kg] (B_i = b I_3) | 3x3 symmetric positive definite | {random: [lo, hi]}
        gravity: [gx, gy, gz] [N] | {acceleration: [ax, ay, az]} [m/s^2] (g_i = B_i a)
        uncertainty: {alpha: >= 0 [1/s], w1: [rad/s], w2: [rad]}, each a number or {random: [lo, hi]}
        fbar_scale: > 0 (fbar_i(x) = fbar_scale ||x_i||, Assumption 1)
        a_bar: upper bound of a_hat_i under the projection law (optional; see below)
        labels: {POINT: [service, ...], ...}   services: [..] (optional, default: all in labels)
        formula: LTL over the agent's services
    gains: {mu_c, mu, mu_a, mu_con, mu_col, beta_col_bar, beta_con_bar: > 0; beta: > 0, default 1;
            adaptation: projection (default) | paper}
    simulation: {duration [s], control_period [s], integration_step [s] (divides the period),
                 seed: int >= 0, a_hat0: number (default 0)}

Every number has a stated physically sensible range (the error names it): coordinates within
+-1e4 m, radius (0, 100] m, d_con (0, 1e4] m, inertia [1e-3, 1e4] kg (eigenvalues of a matrix),
gravity forces within +-1e6 N or accelerations within +-1e3 m/s^2, alpha [0, 1e3] 1/s, w1 within
+-1e4 rad/s, w2 within +-1e4 rad, fbar_scale (0, 1e3], gains (0, 1e6], duration (0, 1e6] s,
control_period and integration_step [1e-6, 10] s with at most 1e4 sub-steps, seed and agent ids
uint32 (ids >= 1: the messages carry them as uint32), priorities int32, a_hat0 [0, 1e6] (the
adaptation estimate starts non-negative). A scenario file is a regular file of at most
`MAX_SCENARIO_BYTES` (1 MiB).

Checked beyond the types: Assumption 2 at t0 (no two agents touch or overlap, no pair exactly at
min(d_con,i, d_con,j), the graph of edges ||x_i - x_j|| <= min(d_con,i, d_con,j) connected),
the sensing-radius condition, label points and services defined, formulas parse and use only the
agent's services.

Adaptation law (`ltl_coord_core.control.adaptation`): `gains.adaptation: paper` is eq. (4), whose
estimate grows without bound (no `a_bar` key is then allowed); `projection` (the default) keeps
a_hat_i in [a_hat0, a_bar_i]. `a_bar` (per agent or in agent_defaults) must be finite, above a_hat0,
leave the scenario's own uncertainty bound a_i <= alpha_max / fbar_scale (alpha_max: alpha, or the
upper end of its random range) at or below the projection's inner edge a_hat0 + 0.9 (a_bar -
a_hat0), and keep the held damper of eq. (3) stable at the workspace size R (the largest ||c_k||
and ||x_i(0)||): (a_bar fbar_scale R + mu) T / b_i < 2, b_i the smallest eigenvalue of B_i.
Without the key a_bar_i = min(`A_BAR_DEFAULT`, 0.9 x the largest stable value), checked the same.
"""

from __future__ import annotations

import dataclasses
import math
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from ltl_coord_core.package_share import package_share
from ltl_coord_core.textfile import InputFileError, read_input_text

__all__ = [
    "AgentSpec",
    "Gains",
    "Scenario",
    "ScenarioError",
    "SimulationSpec",
    "default_scenario_path",
    "load_scenario",
    "parse_scenario",
]


class ScenarioError(ValueError):
    """A scenario file is invalid; `key` is the YAML key path, `message` the reason."""

    def __init__(self, key: str, message: str, path: str | None = None):
        self.key = key
        self.message = message
        self.path = path
        super().__init__(str(self))

    def __str__(self) -> str:
        where = f"{self.key}: " if self.key else ""
        prefix = f"{self.path}: " if self.path else ""
        return f"{prefix}{where}{self.message}"


@dataclass(frozen=True, eq=False)
class AgentSpec:
    """One agent; arrays are read-only. `priority` is normalised to 1..N by rank."""

    id: int
    priority: int
    radius: float  # r_i [m]
    d_con: float  # sensing radius d_con,i [m]
    initial_position: np.ndarray  # x_i(0), shape (3,) [m]
    inertia: np.ndarray  # B_i, shape (3, 3) [kg]
    gravity: np.ndarray  # g_i, shape (3,) [N]
    alpha: float  # uncertainty amplitude alpha_i (simulator only) [1/s]
    w1: float  # [rad/s]
    w2: float  # [rad]
    fbar_scale: float  # fbar_i(x) = fbar_scale * ||x_i|| (known bound, Assumption 1)
    labels: dict[str, frozenset[str]]  # point -> services available there
    services: frozenset[str]  # Psi_i
    formula: str
    # upper bound of a_hat_i under the projection law [N*s/m^2 for fbar in m]; None: eq. (4)
    a_bar: float | None = None


@dataclass(frozen=True)
class Gains:
    mu_c: float
    mu: float
    mu_a: float
    mu_con: float
    mu_col: float
    beta_col_bar: float
    beta_con_bar: float
    beta: float  # plan cost weight of the suffix
    adaptation: str = "projection"  # "paper": eq. (4); "projection": a_hat_i kept in [a_hat0, a_bar_i]


@dataclass(frozen=True)
class SimulationSpec:
    duration: float  # [s]
    control_period: float  # T [s]
    integration_step: float  # RK4 sub-step [s]; T is an integer multiple of it
    seed: int
    a_hat0: float  # initial adaptation estimate a_hat_i(t0)

    @property
    def substeps(self) -> int:
        """Number of integration sub-steps per control period."""
        return round(self.control_period / self.integration_step)

    @property
    def steps(self) -> int:
        """Number of control steps in `duration`."""
        return math.floor(self.duration / self.control_period + 1e-9)


@dataclass(frozen=True, eq=False)
class Scenario:
    path: Path | None
    name: str
    points: dict[str, np.ndarray]  # name -> (3,) [m], file order
    agents: tuple[AgentSpec, ...]  # sorted by id
    gains: Gains
    simulation: SimulationSpec

    def agent(self, agent_id: int) -> AgentSpec:
        for spec in self.agents:
            if spec.id == agent_id:
                return spec
        raise KeyError(agent_id)


def default_scenario_path() -> Path:
    """The paper's section IV scenario, installed as package data (`share/ltl_coord_core/scenarios/`)."""
    return package_share("ltl_coord_core") / "scenarios" / "paper.yaml"


# --------------------------------------------------------------------------- YAML reading


# libyaml's parser when PyYAML was built with it (the pure-Python scanner takes 4-8x longer: about
# 7 ms of a node's start for the paper team, 25 ms for 20 agents); the same safe constructors
if TYPE_CHECKING:
    _SafeLoader = yaml.SafeLoader
else:
    _SafeLoader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _UniqueKeyLoader(_SafeLoader):
    """SafeLoader that refuses duplicate mapping keys (a silent overwrite hides typos)."""


def _construct_unique_mapping(
    loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False
) -> dict[Any, Any]:
    loader.flatten_mapping(node)
    seen: dict[Any, int] = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            hash(key)
        except TypeError:
            continue
        line = key_node.start_mark.line + 1
        if key in seen:
            raise ScenarioError(str(key), f"duplicate key at line {line} (first at line {seen[key]})")
        seen[key] = line
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_unique_mapping)


MAX_SCENARIO_BYTES = 1 << 20
"""Largest scenario file read [bytes] (a generated 1000-agent team is about 250 KB)."""


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file; raises `ScenarioError` naming the key path.

    Only a regular file of at most `MAX_SCENARIO_BYTES` is read."""
    file = Path(path)
    try:
        text = read_input_text(file, MAX_SCENARIO_BYTES)
    except InputFileError as exc:
        raise ScenarioError("", f"cannot read scenario file: {exc.reason}", str(file)) from None
    try:
        return parse_scenario(text, path=file)
    except ScenarioError as exc:
        if exc.path is None:
            exc.path = str(file)
            exc.args = (str(exc),)
        raise


def parse_scenario(text: str, path: Path | None = None) -> Scenario:
    """Validate scenario YAML text (see the module doc); `path` only names the source."""
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)
    except ScenarioError:
        raise
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ScenarioError("", f"YAML syntax error{where}: {exc.problem}") from None
    except yaml.YAMLError as exc:
        raise ScenarioError("", f"YAML error: {exc}") from None
    name_default = path.stem if path is not None else "scenario"
    return _Builder(data, name_default, path).build()


# --------------------------------------------------------------------------- value checks


def _join(base: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{base}[{key}]"
    return f"{base}.{key}" if base else key


def _fmt(value: float) -> str:
    return f"{value:g}"


def _mapping(value: Any, key: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ScenarioError(key, f"must be a mapping, got {_type_name(value)}")
    for k in value:
        if not isinstance(k, str):
            raise ScenarioError(key, f"keys must be strings, got {k!r}")
    return value


def _type_name(value: Any) -> str:
    if value is None:
        return "nothing"
    if isinstance(value, bool):
        return f"boolean {str(value).lower()}"
    if isinstance(value, (int, float)):
        return f"number {value!r}"
    if isinstance(value, str):
        return f"string {value!r}"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "a mapping"
    return type(value).__name__


def _check_keys(
    m: dict[str, Any], key: str, required: tuple[str, ...], optional: tuple[str, ...] = ()
) -> None:
    allowed = required + optional
    for k in m:
        if k not in allowed:
            raise ScenarioError(_join(key, k), f"unknown key (allowed: {', '.join(allowed)})")
    for k in required:
        if k not in m:
            raise ScenarioError(_join(key, k), "required key missing")


def _real(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(key, f"must be a number, got {_type_name(value)}")
    out = float(value)
    if not math.isfinite(out):
        raise ScenarioError(key, f"must be finite, got {value!r}")
    return out


def _positive(value: Any, key: str) -> float:
    out = _real(value, key)
    if out <= 0.0:
        raise ScenarioError(key, f"must be > 0, got {_fmt(out)}")
    return out


def _in_range(value: float, key: str, lo: float, hi: float, unit: str, open_lo: bool = False) -> float:
    """`value` within [lo, hi] (or (lo, hi]); the message states the range and its unit."""
    if open_lo and lo == 0.0 and value <= 0.0:
        raise ScenarioError(key, f"must be > 0, got {_fmt(value)}")
    if not ((lo < value) if open_lo else (lo <= value)) or not value <= hi:
        bracket = "(" if open_lo else "["
        raise ScenarioError(key, f"must be in {bracket}{_fmt(lo)}, {_fmt(hi)}]{unit}, got {_fmt(value)}")
    return value


def _ranged(value: Any, key: str, rng: tuple[float, float, str], open_lo: bool = False) -> float:
    return _in_range(_real(value, key), key, rng[0], rng[1], rng[2], open_lo)


# Physically sensible ranges of every number (lo, hi, unit). Beyond them the dynamics or the
# control law overflow double precision long before the run could say anything useful.
COORDINATE = (-1e4, 1e4, " m")
RADIUS = (0.0, 100.0, " m")
D_CON = (0.0, 1e4, " m")
INERTIA = (1e-3, 1e4, " kg")
FORCE = (-1e6, 1e6, " N")
ACCELERATION = (-1e3, 1e3, " m/s^2")
ALPHA = (0.0, 1e3, " 1/s")
W1 = (-1e4, 1e4, " rad/s")
W2 = (-1e4, 1e4, " rad")
FBAR_SCALE = (0.0, 1e3, "")
GAIN = (0.0, 1e6, "")
DURATION = (0.0, 1e6, " s")
PERIOD = (1e-6, 10.0, " s")
A_HAT0 = (0.0, 1e6, "")
MAX_SUBSTEPS = 10_000
ADAPTATION_LAWS = ("paper", "projection")
# Default a_bar_i: in the paper run a_hat_i reaches 6.7 by t = 1000 s while the true a_i < 2, and
# the held damper of its agents (b_i in (1, 2), R = 17.3 m) allows a_hat_i up to 10.1-21; 8 keeps
# the projection's inner edge (0.9 x 8 = 7.2) above every estimate of those 1000 s.
A_BAR_DEFAULT = 8.0
A_BAR_STABLE_FRACTION = 0.9  # default at most this fraction of the largest stable a_bar
UINT32_MAX = 2**32 - 1
PRIORITY = (-(2**31), 2**31 - 1, "")


def _integer(value: Any, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(key, f"must be an integer, got {_type_name(value)}")
    return int(value)


def _vec3(value: Any, key: str, rng: tuple[float, float, str] = COORDINATE) -> np.ndarray:
    if not isinstance(value, list) or len(value) != 3:
        raise ScenarioError(
            key,
            f"must be a list of 3 numbers [x, y, z], got {_type_name(value)}"
            + (f" of length {len(value)}" if isinstance(value, list) else ""),
        )
    out = np.array([_ranged(v, _join(key, k), rng) for k, v in enumerate(value)], dtype=float)
    out.setflags(write=False)
    return out


def _string(value: Any, key: str) -> str:
    if not isinstance(value, str):
        raise ScenarioError(key, f"must be a string, got {_type_name(value)}")
    return value


def _random_range(value: dict[str, Any], key: str) -> tuple[float, float]:
    _check_keys(value, key, ("random",))
    rk = _join(key, "random")
    bounds = value["random"]
    if not isinstance(bounds, list) or len(bounds) != 2:
        raise ScenarioError(rk, f"must be a list [lo, hi], got {_type_name(bounds)}")
    lo = _real(bounds[0], _join(rk, 0))
    hi = _real(bounds[1], _join(rk, 1))
    if not lo < hi:
        raise ScenarioError(rk, f"needs lo < hi, got [{_fmt(lo)}, {_fmt(hi)}]")
    return lo, hi


def _draw_uniform(seed: int, agent_id: int, name: str, lo: float, hi: float) -> float:
    """Uniform draw in [lo, hi) from the stream of (seed, agent id, parameter name)."""
    stream = np.random.SeedSequence(seed, spawn_key=(agent_id, zlib.crc32(name.encode("utf-8"))))
    return float(np.random.default_rng(stream).uniform(lo, hi))


# --------------------------------------------------------------------------- builder

_TOP_REQUIRED = ("points", "agents", "gains", "simulation")
_TOP_OPTIONAL = ("name", "description", "agent_defaults")
_AGENT_REQUIRED = ("id", "priority", "initial_position", "labels", "formula")
_AGENT_DEFAULTABLE = ("radius", "d_con", "inertia", "gravity", "uncertainty", "fbar_scale")
_AGENT_OPTIONAL_DEFAULTABLE = ("a_bar",)  # allowed in agent_defaults, required nowhere
_AGENT_OPTIONAL = ("services",)
_GAIN_KEYS = ("mu_c", "mu", "mu_a", "mu_con", "mu_col", "beta_col_bar", "beta_con_bar")
_SIM_REQUIRED = ("duration", "control_period", "integration_step", "seed")
_SIM_OPTIONAL = ("a_hat0",)
_UNCERTAINTY_KEYS = ("alpha", "w1", "w2")


class _Builder:
    def __init__(self, data: Any, name_default: str, path: Path | None):
        self.data = data
        self.name_default = name_default
        self.path = path
        self._agent_maps: dict[int, tuple[str, dict[str, Any]]] = {}  # id -> (key path, its mapping)

    def build(self) -> Scenario:
        if self.data is None:
            raise ScenarioError("", "scenario file is empty")
        top = _mapping(self.data, "(top level)")
        _check_keys(top, "", _TOP_REQUIRED, _TOP_OPTIONAL)
        name = _string(top["name"], "name") if "name" in top else self.name_default
        if "description" in top:
            _string(top["description"], "description")
        simulation = self._simulation(top["simulation"])
        gains = self._gains(top["gains"])
        points = self._points(top["points"])
        defaults = self._defaults(top.get("agent_defaults", {}))
        agents = self._agents(top["agents"], defaults, points, simulation.seed)
        agents = self._adaptation_bounds(agents, defaults, gains, simulation, points)
        return Scenario(self.path, name, points, agents, gains, simulation)

    # -- sections ------------------------------------------------------------------------

    def _simulation(self, value: Any) -> SimulationSpec:
        key = "simulation"
        m = _mapping(value, key)
        _check_keys(m, key, _SIM_REQUIRED, _SIM_OPTIONAL)
        duration = _ranged(m["duration"], "simulation.duration", DURATION, open_lo=True)
        period = _in_range(
            _positive(m["control_period"], "simulation.control_period"), "simulation.control_period", *PERIOD
        )
        step = _in_range(
            _positive(m["integration_step"], "simulation.integration_step"),
            "simulation.integration_step",
            *PERIOD,
        )
        if abs(period * 1e9 - round(period * 1e9)) > 1e-3:
            # time is kept in whole ns (adaptive sample times, ltl_coord_core.control.sample_time)
            raise ScenarioError(
                "simulation.control_period", f"must be a whole number of nanoseconds, got {period!r} s"
            )
        ratio = period / step
        if step > period * (1 + 1e-12) or abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio):
            raise ScenarioError(
                "simulation.integration_step",
                f"control_period {_fmt(period)} s must be an integer multiple of "
                f"integration_step {_fmt(step)} s",
            )
        if round(ratio) > MAX_SUBSTEPS:
            raise ScenarioError(
                "simulation.integration_step",
                f"control_period / integration_step = {round(ratio)} sub-steps, over the "
                f"limit of {MAX_SUBSTEPS}",
            )
        if duration < period:
            raise ScenarioError(
                "simulation.duration",
                f"must be at least one control_period ({_fmt(period)} s), got {_fmt(duration)}",
            )
        seed = _integer(m["seed"], "simulation.seed")
        if seed < 0:
            raise ScenarioError("simulation.seed", f"must be >= 0, got {seed}")
        if seed > UINT32_MAX:
            raise ScenarioError("simulation.seed", f"must be in [0, {UINT32_MAX}], got {seed}")
        # a_hat_i(t0) >= 0: the adaptive estimate of the paper starts non-negative and only grows
        a_hat0 = _ranged(m.get("a_hat0", 0.0), "simulation.a_hat0", A_HAT0)
        return SimulationSpec(duration, period, step, seed, a_hat0)

    def _gains(self, value: Any) -> Gains:
        key = "gains"
        m = _mapping(value, key)
        _check_keys(m, key, _GAIN_KEYS, ("beta", "adaptation"))
        vals = {k: _ranged(m[k], _join(key, k), GAIN, open_lo=True) for k in _GAIN_KEYS}
        beta = _ranged(m.get("beta", 1.0), "gains.beta", GAIN, open_lo=True)
        law = m.get("adaptation", "projection")
        if law not in ADAPTATION_LAWS:
            raise ScenarioError(
                "gains.adaptation", f"must be one of {', '.join(ADAPTATION_LAWS)}, got {_type_name(law)}"
            )
        return Gains(beta=beta, adaptation=law, **vals)

    def _points(self, value: Any) -> dict[str, np.ndarray]:
        m = _mapping(value, "points")
        if not m:
            raise ScenarioError("points", "at least one point of interest is required")
        return {name: _vec3(pos, _join("points", name)) for name, pos in m.items()}

    def _defaults(self, value: Any) -> dict[str, tuple[Any, str]]:
        m = _mapping(value, "agent_defaults")
        _check_keys(m, "agent_defaults", (), _AGENT_DEFAULTABLE + _AGENT_OPTIONAL_DEFAULTABLE)
        return {k: (v, _join("agent_defaults", k)) for k, v in m.items()}

    def _agents(
        self,
        value: Any,
        defaults: dict[str, tuple[Any, str]],
        points: dict[str, np.ndarray],
        seed: int,
    ) -> tuple[AgentSpec, ...]:
        if not isinstance(value, list):
            raise ScenarioError("agents", f"must be a list of agents, got {_type_name(value)}")
        if not value:
            raise ScenarioError("agents", "at least one agent is required")
        raw = []
        ids: dict[int, int] = {}
        priorities: dict[int, int] = {}
        for index, item in enumerate(value):
            key = _join("agents", index)
            m = _mapping(item, key)
            _check_keys(
                m, key, _AGENT_REQUIRED, _AGENT_DEFAULTABLE + _AGENT_OPTIONAL_DEFAULTABLE + _AGENT_OPTIONAL
            )
            for k in _AGENT_DEFAULTABLE:
                if k not in m and k not in defaults:
                    raise ScenarioError(_join(key, k), "required key missing (not in agent_defaults either)")
            agent_id = _integer(m["id"], _join(key, "id"))
            if agent_id < 1:
                raise ScenarioError(_join(key, "id"), f"must be >= 1, got {agent_id}")
            if agent_id > UINT32_MAX:
                # the messages carry ids as uint32
                raise ScenarioError(
                    _join(key, "id"), f"must be in [1, {UINT32_MAX}] (uint32), got {agent_id}"
                )
            if agent_id in ids:
                raise ScenarioError(
                    _join(key, "id"), f"duplicate agent id {agent_id} (also agents[{ids[agent_id]}])"
                )
            ids[agent_id] = index
            priority = _integer(m["priority"], _join(key, "priority"))
            if not PRIORITY[0] <= priority <= PRIORITY[1]:
                raise ScenarioError(
                    _join(key, "priority"), f"must be in [{PRIORITY[0]}, {PRIORITY[1]}], got {priority}"
                )
            if priority in priorities:
                raise ScenarioError(
                    _join(key, "priority"),
                    f"agent {agent_id}: priority {priority} already used by agent "
                    f"{priorities[priority]} (priorities must be distinct)",
                )
            priorities[priority] = agent_id
            raw.append((index, key, m, agent_id, priority))
        rank = {p: r + 1 for r, p in enumerate(sorted(priorities))}
        specs = [
            self._agent(index, key, m, agent_id, rank[priority], defaults, points, seed)
            for index, key, m, agent_id, priority in raw
        ]
        specs.sort(key=lambda a: a.id)
        keys = {agent_id: key for _, key, _, agent_id, _ in raw}
        self._agent_maps = {agent_id: (key, m) for _, key, m, agent_id, _ in raw}
        _check_sensing_radii(specs, keys)
        _check_assumption_2(specs, keys)
        return tuple(specs)

    def _agent(
        self,
        index: int,
        key: str,
        m: dict[str, Any],
        agent_id: int,
        priority: int,
        defaults: dict[str, tuple[Any, str]],
        points: dict[str, np.ndarray],
        seed: int,
    ) -> AgentSpec:
        def field(name: str) -> tuple[Any, str]:
            if name in m:
                return m[name], _join(key, name)
            return defaults[name]

        radius = _ranged(*field("radius"), RADIUS, open_lo=True)
        d_con = _ranged(*field("d_con"), D_CON, open_lo=True)
        position = _vec3(m["initial_position"], _join(key, "initial_position"))
        inertia = self._inertia(*field("inertia"), agent_id, seed)
        gravity_value, gravity_key = field("gravity")
        gravity = self._gravity(gravity_value, gravity_key, inertia)
        alpha, w1, w2 = self._uncertainty(*field("uncertainty"), agent_id, seed)
        fbar_scale = _ranged(*field("fbar_scale"), FBAR_SCALE, open_lo=True)
        labels = self._labels(m["labels"], _join(key, "labels"), points)
        label_services = frozenset().union(*labels.values()) if labels else frozenset()
        if "services" in m:
            skey = _join(key, "services")
            services = self._service_list(m["services"], skey)
            for point, provided in labels.items():
                missing = sorted(provided - services)
                if missing:
                    raise ScenarioError(
                        _join(_join(key, "labels"), point),
                        f"service {missing[0]!r} is not in services of agent {agent_id}",
                    )
        else:
            services = label_services
        formula = _string(m["formula"], _join(key, "formula"))
        self._check_formula(formula, _join(key, "formula"), agent_id, services)
        inertia.setflags(write=False)
        gravity.setflags(write=False)
        return AgentSpec(
            id=agent_id,
            priority=priority,
            radius=radius,
            d_con=d_con,
            initial_position=position,
            inertia=inertia,
            gravity=gravity,
            alpha=alpha,
            w1=w1,
            w2=w2,
            fbar_scale=fbar_scale,
            labels=labels,
            services=services,
            formula=formula,
        )

    def _adaptation_bounds(
        self,
        agents: tuple[AgentSpec, ...],
        defaults: dict[str, tuple[Any, str]],
        gains: Gains,
        sim: SimulationSpec,
        points: dict[str, np.ndarray],
    ) -> tuple[AgentSpec, ...]:
        """Each agent's a_bar_i under the projection law, checked (module doc); None under eq. (4)."""
        if gains.adaptation == "paper":
            for key, m in self._agent_maps.values():
                if "a_bar" in m:
                    raise ScenarioError(
                        _join(key, "a_bar"), "gains.adaptation: paper has no bound; remove the key"
                    )
            if "a_bar" in defaults:
                raise ScenarioError(
                    defaults["a_bar"][1], "gains.adaptation: paper has no bound; remove the key"
                )
            return agents
        # workspace size R [m]: the farthest point of interest or initial position from the origin
        places = [*points.values(), *(a.initial_position for a in agents)]
        radius = max(float(np.linalg.norm(p)) for p in places)
        out = []
        for spec in agents:
            key, m = self._agent_maps[spec.id]
            if "a_bar" in m:
                given, where = m["a_bar"], _join(key, "a_bar")
            else:
                given, where = defaults.get("a_bar", (None, _join(key, "a_bar")))
            alpha_max = self._alpha_max(spec, m, defaults)
            a_bar = _adaptation_bound(spec, given, where, gains, sim, radius, alpha_max)
            out.append(dataclasses.replace(spec, a_bar=a_bar))
        return tuple(out)

    def _alpha_max(self, spec: AgentSpec, m: dict[str, Any], defaults: dict[str, tuple[Any, str]]) -> float:
        """The scenario's own bound on alpha_i: the value, or the upper end of its random range."""
        value = m["uncertainty"] if "uncertainty" in m else defaults["uncertainty"][0]
        alpha = value["alpha"]
        if isinstance(alpha, dict):
            return float(alpha["random"][1])
        return spec.alpha

    # -- agent fields ----------------------------------------------------------------------

    def _inertia(self, value: Any, key: str, agent_id: int, seed: int) -> np.ndarray:
        if isinstance(value, dict):
            lo, hi = _random_range(value, key)
            if lo <= 0.0:
                raise ScenarioError(
                    _join(key, "random"), f"inertia range must be positive, got lo = {_fmt(lo)}"
                )
            _in_range(lo, _join(_join(key, "random"), 0), *INERTIA)
            _in_range(hi, _join(_join(key, "random"), 1), *INERTIA)
            return _draw_uniform(seed, agent_id, "inertia", lo, hi) * np.eye(3)
        if isinstance(value, list):
            if len(value) != 3 or not all(isinstance(row, list) and len(row) == 3 for row in value):
                raise ScenarioError(key, "must be a scalar, a 3x3 list of rows or {random: [lo, hi]}")
            matrix = np.array(
                [
                    [
                        _ranged(x, f"{key}[{r}][{c}]", (-INERTIA[1], INERTIA[1], INERTIA[2]))
                        for c, x in enumerate(row)
                    ]
                    for r, row in enumerate(value)
                ]
            )
            if not np.allclose(matrix, matrix.T, rtol=1e-12, atol=1e-12):
                raise ScenarioError(key, f"agent {agent_id}: B_i must be symmetric")
            smallest = float(np.linalg.eigvalsh(matrix)[0])
            if smallest <= 0.0:
                raise ScenarioError(
                    key,
                    f"agent {agent_id}: B_i must be positive definite, smallest eigenvalue is {smallest:.6g}",
                )
            if smallest < INERTIA[0]:
                raise ScenarioError(
                    key,
                    f"agent {agent_id}: smallest eigenvalue of B_i is {smallest:.6g}, "
                    f"below the smallest inertia {_fmt(INERTIA[0])} kg",
                )
            return matrix
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(
                key, f"must be a scalar, a 3x3 list of rows or {{random: [lo, hi]}}, got {_type_name(value)}"
            )
        b = _real(value, key)
        if b <= 0.0:
            raise ScenarioError(
                key, f"agent {agent_id}: B_i = b I_3 must be positive definite, got b = {_fmt(b)}"
            )
        _in_range(b, key, *INERTIA)
        return b * np.eye(3)

    def _gravity(self, value: Any, key: str, inertia: np.ndarray) -> np.ndarray:
        if isinstance(value, dict):
            _check_keys(value, key, ("acceleration",))
            acc = _vec3(value["acceleration"], _join(key, "acceleration"), ACCELERATION)
            # g_i = B_i a_g [N]: gravity force of an agent of inertia B_i
            return np.asarray(inertia @ acc, dtype=np.float64)
        return np.array(_vec3(value, key, FORCE))

    def _uncertainty(self, value: Any, key: str, agent_id: int, seed: int) -> tuple[float, float, float]:
        m = _mapping(value, key)
        _check_keys(m, key, _UNCERTAINTY_KEYS)
        out = []
        for name in _UNCERTAINTY_KEYS:
            k = _join(key, name)
            v = m[name]
            rng = {"alpha": ALPHA, "w1": W1, "w2": W2}[name]
            if isinstance(v, dict):
                lo, hi = _random_range(v, k)
                if name == "alpha" and lo < 0.0:
                    raise ScenarioError(_join(k, "random"), f"alpha range must be >= 0, got lo = {_fmt(lo)}")
                _in_range(lo, _join(_join(k, "random"), 0), *rng)
                _in_range(hi, _join(_join(k, "random"), 1), *rng)
                x = _draw_uniform(seed, agent_id, name, lo, hi)
            else:
                x = _real(v, k)
                if name == "alpha" and x < 0.0:
                    raise ScenarioError(k, f"must be >= 0 (Assumption 1), got {_fmt(x)}")
                _in_range(x, k, *rng)
            out.append(x)
        return out[0], out[1], out[2]

    def _service_list(self, value: Any, key: str) -> frozenset[str]:
        if not isinstance(value, list):
            raise ScenarioError(key, f"must be a list of service names, got {_type_name(value)}")
        names = [_string(v, _join(key, i)) for i, v in enumerate(value)]
        for i, name in enumerate(names):
            if not name:
                raise ScenarioError(_join(key, i), "service name must not be empty")
            if name in names[:i]:
                raise ScenarioError(_join(key, i), f"duplicate service {name!r}")
        return frozenset(names)

    def _labels(self, value: Any, key: str, points: dict[str, np.ndarray]) -> dict[str, frozenset[str]]:
        m = _mapping(value, key)
        out = {}
        for point, services in m.items():
            pk = _join(key, point)
            if point not in points:
                raise ScenarioError(pk, f"unknown point {point!r} (defined: {', '.join(points)})")
            out[point] = self._service_list(services, pk)
        return out

    def _check_formula(self, formula: str, key: str, agent_id: int, services: frozenset[str]) -> None:
        from ltl_coord_core.ltl.errors import LtlSyntaxError
        from ltl_coord_core.ltl.parser import parse_ltl
        from ltl_coord_core.ltl.syntax import atoms

        try:
            tree = parse_ltl(formula)
        except LtlSyntaxError as exc:
            raise ScenarioError(key, f"agent {agent_id}: {exc}") from None
        unknown = sorted(atoms(tree) - services)
        if unknown:
            raise ScenarioError(
                key,
                f"agent {agent_id}: proposition {unknown[0]!r} is not a service of this agent "
                f"(services: {', '.join(sorted(services)) or 'none'})",
            )


def _adaptation_bound(
    spec: AgentSpec,
    given: Any,
    key: str,
    gains: Gains,
    sim: SimulationSpec,
    radius: float,
    alpha_max: float,
) -> float:
    """a_bar_i: `given` (None: the default) checked against a_hat0, the uncertainty bound and
    the held damper's stable range at the workspace size `radius` [m] (module doc)."""
    from ltl_coord_core.control.adaptation import LAYER

    low = sim.a_hat0
    b_min = float(np.linalg.eigvalsh(spec.inertia)[0])
    # held damper of eq. (3): (a_bar fbar_scale R + mu) T / b_i < 2  =>  a_bar < stable
    margin = 2.0 * b_min / sim.control_period - gains.mu
    stable = margin / (spec.fbar_scale * radius) if radius > 0 else math.inf
    # Lyapunov argument of the projection: a_i <= a_in = low + (1 - LAYER) (a_bar - low)
    a_max = alpha_max / spec.fbar_scale
    needed = low + (a_max - low) / (1.0 - LAYER) if a_max > low else low
    if given is None:
        a_bar = min(A_BAR_DEFAULT, A_BAR_STABLE_FRACTION * stable)
        what = (
            f"agent {spec.id}: the default a_bar = {a_bar:.6g} (min({_fmt(A_BAR_DEFAULT)}, "
            f"{A_BAR_STABLE_FRACTION} x the largest stable {stable:.6g}))"
        )
        hint = "; set a_bar or gains.adaptation: paper"
    else:
        a_bar = _real(given, key)
        what = f"agent {spec.id}: a_bar = {_fmt(a_bar)}"
        hint = ""
    if not a_bar > low:
        raise ScenarioError(key, f"{what} must be above simulation.a_hat0 = {_fmt(low)}{hint}")
    if a_bar < needed:
        raise ScenarioError(
            key,
            f"{what} leaves the uncertainty bound a_i <= alpha / fbar_scale = {a_max:.6g} above the "
            f"projection's inner edge; needs a_bar >= {needed:.6g}{hint}",
        )
    if not a_bar < stable:
        raise ScenarioError(
            key,
            f"{what} makes the held damper (a_bar fbar_scale R + mu) T / b_i >= 2 at the workspace "
            f"size R = {radius:.6g} m (b_i = {b_min:.6g} kg); needs a_bar < {stable:.6g}{hint}",
        )
    return a_bar


def _check_sensing_radii(specs: list[AgentSpec], keys: dict[int, str]) -> None:
    """d_con,i > max_j (r_i + r_j): agents can sense each other before they touch."""
    for a in specs:
        worst = max(specs, key=lambda b: (a.radius + b.radius, -b.id))
        bound = a.radius + worst.radius
        if not a.d_con > bound:
            raise ScenarioError(
                _join(keys[a.id], "d_con"),
                f"agent {a.id}: d_con = {_fmt(a.d_con)} m must exceed max_j (r_i + r_j) = "
                f"{_fmt(bound)} m (with agent {worst.id})",
            )


def _check_assumption_2(agents: list[AgentSpec], keys: dict[int, str]) -> None:
    """Assumption 2: collision-free, every initial edge strictly inside d_con, connected."""
    n = len(agents)
    adjacency: dict[int, set[int]] = {a.id: set() for a in agents}
    for i in range(n):
        for j in range(i + 1, n):
            a, b = agents[i], agents[j]
            dist = float(np.linalg.norm(a.initial_position - b.initial_position))
            reach = a.radius + b.radius
            if not dist > reach:
                raise ScenarioError(
                    _join(keys[b.id], "initial_position"),
                    f"agents {a.id} and {b.id} overlap at t0 (Assumption 2): distance "
                    f"{dist:.6g} m <= r_{a.id} + r_{b.id} = {_fmt(reach)} m",
                )
            limit = min(a.d_con, b.d_con)
            if dist == limit:
                raise ScenarioError(
                    _join(keys[b.id], "initial_position"),
                    f"initial edge ({a.id}, {b.id}) is not strictly inside d_con (Assumption 2): "
                    f"distance {dist:.6g} m = min(d_con) {_fmt(limit)} m",
                )
            if dist < limit:
                adjacency[a.id].add(b.id)
                adjacency[b.id].add(a.id)
    start = agents[0].id
    seen = {start}
    stack = [start]
    while stack:
        for nxt in adjacency[stack.pop()]:
            if nxt not in seen:
                seen.add(nxt)
                stack.append(nxt)
    if len(seen) != n:
        rest = sorted(set(adjacency) - seen)
        raise ScenarioError(
            "agents",
            "initial graph is not connected (Assumption 2): agents "
            f"{', '.join(map(str, rest))} cannot be reached from agent {start} "
            "through edges ||x_i - x_j|| <= min(d_con_i, d_con_j)",
        )
