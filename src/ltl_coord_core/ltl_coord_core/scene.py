"""The live 3D scene of a team: team state -> scene entities (Foxglove `foxglove.SceneUpdate`, JSON).

Pure (no ROS, no Foxglove import): the Foxglove bridge node feeds it what it sensed on the
observer topics and serves the result; tests feed it arrays.

Entities of one update (ids are stable, so every update replaces the previous one):
- `agent_<id>`: a sphere of diameter 2 r_i at x_i, red while its robot brakes on its failsafe law
  (its commands stopped), else orange when the agent is the active one, blue otherwise, with a
  label `agent <id>` (`agent <id> (braked)` while it brakes);
- `goal`: the active agent's current goal point, a small sphere;
- `points`: the points of interest (cubes) with their names;
- `sensing_edges`: the edge set E(x(t)) of section II, pairs within min(d_con,i, d_con,j), grey;
- `initial_edges`: the edges of E(x(0)), each coloured by its connectivity margin
  1 - ||x_i - x_j|| / min(d_con,i, d_con,j): green far inside, red at the limit.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ltl_coord_core.sim.monitors import communication_edges

FRAME = "world"
LINE_LIST = 2  # foxglove.LinePrimitive type: pairs of points
JsonValue = float | int | str | bool | None | list["JsonValue"] | dict[str, "JsonValue"]
JsonObject = dict[str, JsonValue]

ACTIVE_COLOUR = (1.0, 0.55, 0.0, 0.9)
PASSIVE_COLOUR = (0.2, 0.45, 0.95, 0.75)
BRAKED_COLOUR = (0.9, 0.1, 0.1, 0.9)
GOAL_COLOUR = (1.0, 0.85, 0.1, 1.0)
POINT_COLOUR = (0.95, 0.8, 0.1, 1.0)
SENSING_EDGE_COLOUR = (0.6, 0.6, 0.6, 0.6)
LABEL_COLOUR = (1.0, 1.0, 1.0, 1.0)
Rgba = tuple[float, float, float, float]


@dataclass(frozen=True)
class TeamLayout:
    """What does not change during a run: ids, radii, sensing radii, points, initial edges."""

    ids: tuple[int, ...]
    radii: NDArray[np.float64]  # r_i, (N,) [m]
    d_con: NDArray[np.float64]  # d_con,i, (N,) [m]
    points: dict[str, NDArray[np.float64]]  # name -> (3,) [m]
    initial_edges: tuple[tuple[int, int], ...]  # row pairs (i < j) of E(x(0))

    @staticmethod
    def of(
        ids: tuple[int, ...],
        radii: NDArray[np.float64],
        d_con: NDArray[np.float64],
        points: dict[str, NDArray[np.float64]],
        initial_positions: NDArray[np.float64],
    ) -> TeamLayout:
        """The layout with E(x(0)) computed from the initial positions (N, 3) [m]."""
        d = np.asarray(d_con, dtype=float)
        return TeamLayout(
            ids,
            np.asarray(radii, dtype=float),
            d,
            dict(points),
            communication_edges(np.asarray(initial_positions, dtype=float), d),
        )


@dataclass(frozen=True)
class TeamSnapshot:
    """The team at one instant, as the observer topics tell it."""

    time: float  # simulation time t [s]
    step: int | None  # control step k, when known
    positions: NDArray[np.float64]  # x_i, (N, 3) [m], rows in layout order
    active_id: int | None = None  # the agent whose mode is active, if known
    goal: NDArray[np.float64] | None = None  # the active agent's goal point (3,) [m]
    extra: dict[str, str] = field(default_factory=dict)  # shown as entity metadata
    braked_ids: frozenset[int] = frozenset()  # agents whose robot brakes on its failsafe law


def margin_colour(ratio: float) -> Rgba:
    """Colour of an edge of length ratio ||x_i - x_j|| / min(d_con) [1]: margin 1 - ratio clipped to
    [0, 1]; green at margin 1, red at margin 0 (and beyond the limit)."""
    if not np.isfinite(ratio):
        return (1.0, 0.0, 0.0, 1.0)
    margin = min(max(1.0 - ratio, 0.0), 1.0)
    return (1.0 - margin, margin, 0.0, 1.0)


def _vec(p: NDArray[np.float64]) -> JsonObject:
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


def _colour(c: Rgba) -> JsonObject:
    return {"r": c[0], "g": c[1], "b": c[2], "a": c[3]}


def _pose(p: NDArray[np.float64]) -> JsonObject:
    return {"position": _vec(p), "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}


def _stamp(t: float) -> JsonObject:
    sec, nsec = divmod(round(t * 1e9), 1_000_000_000)  # [s], [ns]
    return {"sec": int(sec), "nsec": int(nsec)}


def _sphere(p: NDArray[np.float64], diameter: float, colour: Rgba) -> JsonObject:
    return {"pose": _pose(p), "size": {"x": diameter, "y": diameter, "z": diameter}, "color": _colour(colour)}


def _text(p: NDArray[np.float64], text: str, size: float = 0.6) -> JsonObject:
    return {
        "pose": _pose(p),
        "billboard": True,
        "font_size": size,
        "scale_invariant": False,
        "color": _colour(LABEL_COLOUR),
        "text": text,
    }


def _entity(snap: TeamSnapshot, entity_id: str, **primitives: list[JsonValue]) -> JsonObject:
    metadata: list[JsonValue] = [{"key": "step", "value": str(snap.step)}] if snap.step is not None else []
    metadata += [{"key": k, "value": v} for k, v in sorted(snap.extra.items())]
    out: JsonObject = {
        "timestamp": _stamp(snap.time),
        "frame_id": FRAME,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": False,
        "metadata": metadata,
    }
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        out[kind] = primitives.get(kind, [])
    return out


def _lines(points: list[NDArray[np.float64]], colours: list[Rgba], thickness: float) -> JsonObject:
    return {
        "type": LINE_LIST,
        "pose": _pose(np.zeros(3)),
        "thickness": thickness,
        "scale_invariant": True,
        "points": [_vec(p) for p in points],
        "color": _colour(colours[0] if colours else LABEL_COLOUR),
        "colors": [_colour(c) for c in colours],
        "indices": [],
    }


def scene_update(layout: TeamLayout, snap: TeamSnapshot) -> JsonObject:
    """The `foxglove.SceneUpdate` (JSON form) showing `snap`; see the module doc for the entities."""
    x = np.asarray(snap.positions, dtype=float)
    if x.shape != (len(layout.ids), 3):
        raise ValueError(f"positions have shape {x.shape}, the team has {len(layout.ids)} agents")
    entities: list[JsonValue] = []
    for r, agent_id in enumerate(layout.ids):
        braked = agent_id in snap.braked_ids
        colour = BRAKED_COLOUR if braked else ACTIVE_COLOUR if agent_id == snap.active_id else PASSIVE_COLOUR
        label_at = x[r] + np.array([0.0, 0.0, float(layout.radii[r]) + 0.5])
        entities.append(
            _entity(
                snap,
                f"agent_{agent_id}",
                spheres=[_sphere(x[r], 2.0 * float(layout.radii[r]), colour)],
                texts=[_text(label_at, f"agent {agent_id}" + (" (braked)" if braked else ""))],
            )
        )
    if snap.goal is not None and snap.active_id is not None:
        entities.append(
            _entity(
                snap,
                "goal",
                spheres=[_sphere(np.asarray(snap.goal), 0.6, GOAL_COLOUR)],
                texts=[
                    _text(
                        np.asarray(snap.goal) + np.array([0.0, 0.0, -0.8]),
                        f"goal of agent {snap.active_id}",
                        0.45,
                    )
                ],
            )
        )
    else:
        entities.append(_entity(snap, "goal"))
    cubes: list[JsonValue] = []
    texts: list[JsonValue] = []
    for name, p in layout.points.items():
        cubes.append(
            {"pose": _pose(p), "size": {"x": 0.5, "y": 0.5, "z": 0.5}, "color": _colour(POINT_COLOUR)}
        )
        texts.append(_text(p + np.array([0.0, 0.0, 0.8]), name))
    entities.append(_entity(snap, "points", cubes=cubes, texts=texts))
    sensing = communication_edges(x, layout.d_con)
    ends = [x[k] for pair in sensing for k in pair]
    entities.append(
        _entity(
            snap,
            "sensing_edges",
            lines=[_lines(ends, [SENSING_EDGE_COLOUR] * len(ends), 1.5)] if ends else [],
        )
    )
    ends, colours = [], []
    for i, j in layout.initial_edges:
        ratio = float(np.linalg.norm(x[i] - x[j]) / min(layout.d_con[i], layout.d_con[j]))
        ends += [x[i], x[j]]
        colours += [margin_colour(ratio)] * 2
    entities.append(_entity(snap, "initial_edges", lines=[_lines(ends, colours, 3.0)] if ends else []))
    return {"deletions": [], "entities": entities}


LOG_INFO = 2  # foxglove.Log level


def log_entry(
    time: float,
    turn: int,
    agent_id: int,
    point: str,
    services: tuple[str, ...],
    position: NDArray[np.float64],
) -> JsonObject:
    """The `foxglove.Log` entry (JSON form) of one goal event at simulation time `time` [s]."""
    p = np.asarray(position, dtype=float)
    return {
        "timestamp": _stamp(time),
        "level": LOG_INFO,
        "name": f"agent_{agent_id}",
        "message": (
            f"turn {turn}: agent {agent_id} reached {point} "
            f"({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) m, services {{{', '.join(sorted(services))}}}"
        ),
        "file": "",
        "line": 0,
    }


def _object(**properties: JsonValue) -> JsonObject:
    return {"type": "object", "properties": dict(properties)}


_NUMBER: JsonObject = {"type": "number"}
_TIME = _object(sec={"type": "integer"}, nsec={"type": "integer"})
_VEC = _object(x=_NUMBER, y=_NUMBER, z=_NUMBER)
_COLOR = _object(r=_NUMBER, g=_NUMBER, b=_NUMBER, a=_NUMBER)
_POSE = _object(position=_VEC, orientation=_object(x=_NUMBER, y=_NUMBER, z=_NUMBER, w=_NUMBER))
_SHAPE = _object(pose=_POSE, size=_VEC, color=_COLOR)


def _array(items: JsonObject) -> JsonObject:
    return {"type": "array", "items": items}


# JSON schemas of the two Foxglove message types the bridge sends as JSON (the fields it fills).
SCENE_UPDATE_SCHEMA: JsonObject = {
    "title": "foxglove.SceneUpdate",
    **_object(
        deletions=_array(_object(timestamp=_TIME, type={"type": "integer"}, id={"type": "string"})),
        entities=_array(
            _object(
                timestamp=_TIME,
                frame_id={"type": "string"},
                id={"type": "string"},
                lifetime=_TIME,
                frame_locked={"type": "boolean"},
                metadata=_array(_object(key={"type": "string"}, value={"type": "string"})),
                arrows=_array(_object()),
                cubes=_array(_SHAPE),
                spheres=_array(_SHAPE),
                cylinders=_array(_object()),
                triangles=_array(_object()),
                models=_array(_object()),
                lines=_array(
                    _object(
                        type={"type": "integer"},
                        pose=_POSE,
                        thickness=_NUMBER,
                        scale_invariant={"type": "boolean"},
                        points=_array(_VEC),
                        color=_COLOR,
                        colors=_array(_COLOR),
                        indices=_array({"type": "integer"}),
                    )
                ),
                texts=_array(
                    _object(
                        pose=_POSE,
                        billboard={"type": "boolean"},
                        font_size=_NUMBER,
                        scale_invariant={"type": "boolean"},
                        color=_COLOR,
                        text={"type": "string"},
                    )
                ),
            )
        ),
    ),
}
LOG_SCHEMA: JsonObject = {
    "title": "foxglove.Log",
    **_object(
        timestamp=_TIME,
        level={"type": "integer"},
        message={"type": "string"},
        name={"type": "string"},
        file={"type": "string"},
        line={"type": "integer"},
    ),
}
