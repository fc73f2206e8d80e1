"""JSON form of a TGBA (and back): propositions, states, initial state, acceptance sets, edges.

{"name": "GFa", "aps": ["a"], "states": 1, "initial": 0, "acceptance_sets": 1,
 "edges": [{"src": 0, "dst": 0, "pos": ["a"], "neg": [], "acc": [0]}, ...]}
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, NotRequired, TypedDict

if TYPE_CHECKING:
    from ltl_coord_core.ltl.automaton import Buchi

__all__ = ["BuchiJson", "EdgeJson", "to_json_dict", "to_json", "from_json_dict"]


class EdgeJson(TypedDict):
    src: int
    dst: int
    pos: list[str]
    neg: list[str]
    acc: list[int]


class BuchiJson(TypedDict):
    name: NotRequired[str]
    aps: list[str]
    states: int
    initial: int
    acceptance_sets: int
    edges: list[EdgeJson]


def to_json_dict(buchi: Buchi, name: str | None = None) -> BuchiJson:
    edges: list[EdgeJson] = []
    for state in range(buchi.num_states):
        for e in buchi.out(state):
            edges.append(
                {
                    "src": e.src,
                    "dst": e.dst,
                    "pos": sorted(e.pos),
                    "neg": sorted(e.neg),
                    "acc": sorted(e.acc),
                }
            )
    body: BuchiJson = {
        "aps": list(buchi.aps),
        "states": buchi.num_states,
        "initial": buchi.initial,
        "acceptance_sets": buchi.num_acc,
        "edges": edges,
    }
    # "name" comes first in the file when there is one.
    return body if name is None else {"name": name, **body}


def to_json(buchi: Buchi, name: str | None = None) -> str:
    return json.dumps(to_json_dict(buchi, name), indent=2) + "\n"


def from_json_dict(data: BuchiJson) -> Buchi:
    """Rebuild the `Buchi` from `to_json_dict` output."""
    from ltl_coord_core.ltl.automaton import Buchi, Edge

    edges = tuple(
        Edge(e["src"], e["dst"], frozenset(e["pos"]), frozenset(e["neg"]), frozenset(e["acc"]))
        for e in data["edges"]
    )
    return Buchi(
        aps=tuple(data["aps"]),
        num_states=data["states"],
        initial=data["initial"],
        edges=edges,
        num_acc=data["acceptance_sets"],
    )
