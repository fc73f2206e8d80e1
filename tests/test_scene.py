"""The pure scene of the live view (`ltl_coord_core.scene`): entities, edges, margin colours.

Expected values are derived by hand or by brute force over pairs, not by the module's own helpers.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ltl_coord_core.scene import (
    TeamLayout,
    TeamSnapshot,
    log_entry,
    margin_colour,
    scene_update,
)
from ltl_coord_core.sim.monitors import communication_edges


def _layout() -> TeamLayout:
    # three agents on the x axis: 0-1 at 3 m, 1-2 at 4 m, 0-2 at 7 m
    x0 = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [7.0, 0.0, 0.0]])
    return TeamLayout.of(
        (1, 2, 5),
        np.array([0.5, 0.5, 1.0]),
        np.array([5.0, 4.0, 10.0]),
        {"A": np.array([1.0, 2.0, 3.0]), "B": np.array([-1.0, 0.0, 2.0])},
        x0,
    )


def _entity(update: dict, entity_id: str) -> dict:
    matches = [e for e in update["entities"] if e["id"] == entity_id]
    assert len(matches) == 1, entity_id
    return matches[0]


def test_edges_are_the_pairs_within_the_smaller_sensing_radius_brute_force():
    rng = np.random.default_rng(3)
    x = rng.uniform(-6, 6, size=(9, 3))
    d = rng.uniform(2, 8, size=9)
    expected = set()
    for i in range(9):
        for j in range(i + 1, 9):
            if math.dist(x[i], x[j]) <= min(d[i], d[j]):
                expected.add((i, j))
    assert set(communication_edges(x, d)) == expected
    assert 0 < len(expected) < 36  # the draw has edges and non-edges


def test_initial_edges_use_min_dcon():
    # 0-1: 3 <= min(5, 4); 1-2: 4 <= min(4, 10) (on the limit, inclusive); 0-2: 7 > min(5, 10)
    assert _layout().initial_edges == ((0, 1), (1, 2))


@pytest.mark.parametrize(
    "ratio, rgba",
    [
        (0.0, (0.0, 1.0, 0.0, 1.0)),
        (0.25, (0.25, 0.75, 0.0, 1.0)),
        (1.0, (1.0, 0.0, 0.0, 1.0)),
        (1.7, (1.0, 0.0, 0.0, 1.0)),
        (-0.5, (0.0, 1.0, 0.0, 1.0)),
        (math.inf, (1.0, 0.0, 0.0, 1.0)),
    ],
)
def test_margin_colour_green_inside_red_at_the_limit(ratio, rgba):
    assert margin_colour(ratio) == pytest.approx(rgba)


def test_scene_has_agents_at_their_positions_with_their_diameters_and_the_active_one_highlighted():
    layout = _layout()
    x = np.array([[0.5, 0.0, 1.0], [2.0, 1.0, 0.0], [6.0, -1.0, 2.0]])
    snap = TeamSnapshot(time=12.25, step=49, positions=x, active_id=2, goal=np.array([1.0, 2.0, 3.0]))
    update = json.loads(json.dumps(scene_update(layout, snap)))  # what goes over the wire
    colours = {}
    for row, (agent_id, radius) in enumerate([(1, 0.5), (2, 0.5), (5, 1.0)]):
        e = _entity(update, f"agent_{agent_id}")
        sphere = e["spheres"][0]
        assert [sphere["pose"]["position"][k] for k in "xyz"] == pytest.approx(x[row])
        assert sphere["size"] == {"x": 2 * radius, "y": 2 * radius, "z": 2 * radius}
        assert e["timestamp"] == {"sec": 12, "nsec": 250_000_000}
        assert e["frame_id"] == "world"
        assert {"key": "step", "value": "49"} in e["metadata"]
        colours[agent_id] = sphere["color"]
    assert colours[1] == colours[5] != colours[2]
    goal = _entity(update, "goal")["spheres"][0]
    assert [goal["pose"]["position"][k] for k in "xyz"] == [1.0, 2.0, 3.0]
    points = _entity(update, "points")
    assert [c["pose"]["position"] for c in points["cubes"]] == [
        {"x": 1.0, "y": 2.0, "z": 3.0},
        {"x": -1.0, "y": 0.0, "z": 2.0},
    ]
    assert [t["text"] for t in points["texts"]] == ["A", "B"]


def test_edge_lines_join_the_right_agents_and_colour_initial_edges_by_margin():
    layout = _layout()
    # now 0-1 at 2 m (ratio 2/4 = 0.5), 1-2 at 3.6 m (ratio 0.9), 0-2 at 5.6 m > 5: no sensing edge
    x = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [5.6, 0.0, 0.0]])
    update = scene_update(layout, TeamSnapshot(time=1.0, step=None, positions=x))
    sensing = _entity(update, "sensing_edges")["lines"][0]
    assert sensing["type"] == 2  # LINE_LIST
    ends = [p["x"] for p in sensing["points"]]
    assert ends == pytest.approx([0.0, 2.0, 2.0, 5.6])
    initial = _entity(update, "initial_edges")["lines"][0]
    assert [p["x"] for p in initial["points"]] == pytest.approx([0.0, 2.0, 2.0, 5.6])
    reds_greens = [v for c in initial["colors"] for v in (c["r"], c["g"])]
    assert reds_greens == pytest.approx([0.5, 0.5, 0.5, 0.5, 0.9, 0.1, 0.9, 0.1])
    assert not [m for m in _entity(update, "agent_1")["metadata"] if m["key"] == "step"]
    assert _entity(update, "goal")["spheres"] == []  # no active agent known


def test_scene_rejects_positions_of_another_team_size():
    with pytest.raises(ValueError, match="3 agents"):
        scene_update(_layout(), TeamSnapshot(time=0.0, step=0, positions=np.zeros((2, 3))))


def test_log_entry_names_turn_agent_point_and_services():
    entry = log_entry(3.5, 4, 2, "P2", ("s2", "s1"), np.array([1.0, 2.0, 3.0]))
    assert entry["timestamp"] == {"sec": 3, "nsec": 500_000_000}
    assert entry["message"] == "turn 4: agent 2 reached P2 (1.00, 2.00, 3.00) m, services {s1, s2}"
    assert entry["name"] == "agent_2"


def test_timestamps_carry_into_the_seconds():
    # 1.9999999999 s is 2 s to the nanosecond; 0.25 s is exact in binary
    assert log_entry(1.9999999999, 0, 1, "A", (), np.zeros(3))["timestamp"] == {"sec": 2, "nsec": 0}
    assert log_entry(0.25, 0, 1, "A", (), np.zeros(3))["timestamp"] == {"sec": 0, "nsec": 250_000_000}


def test_a_braked_agent_is_red_and_labelled_whatever_its_mode():
    layout = _layout()
    x = np.array([[0.5, 0.0, 1.0], [2.0, 1.0, 0.0], [6.0, -1.0, 2.0]])
    snap = TeamSnapshot(time=1.0, step=100, positions=x, active_id=2, braked_ids=frozenset({2, 5}))
    update = json.loads(json.dumps(scene_update(layout, snap)))
    colour = {a: _entity(update, f"agent_{a}")["spheres"][0]["color"] for a in (1, 2, 5)}
    assert colour[2] == colour[5] == {"r": 0.9, "g": 0.1, "b": 0.1, "a": 0.9}
    assert colour[1] != colour[2]
    assert _entity(update, "agent_5")["texts"][0]["text"] == "agent 5 (braked)"
    assert _entity(update, "agent_1")["texts"][0]["text"] == "agent 1"
