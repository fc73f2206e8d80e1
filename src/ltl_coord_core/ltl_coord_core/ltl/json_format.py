"""JSON form of a TGBA (and back): propositions, states, initial state, acceptance sets, edges.

{"name": "GFa", "aps": ["a"], "states": 1, "initial": 0, "acceptance_sets": 1,
 "edges": [{"src": 0, "dst": 0, "pos": ["a"], "neg": [], "acc": [0]}, ...]}
"""

from __future__ import annotations

import json

__all__ = ["to_json_dict", "to_json", "from_json_dict"]


def to_json_dict(buchi, name: str | None = None) -> dict:
    edges = []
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
    out: dict = {}
    if name is not None:
        out["name"] = name
    out.update(
        aps=list(buchi.aps),
        states=buchi.num_states,
        initial=buchi.initial,
        acceptance_sets=buchi.num_acc,
        edges=edges,
    )
    return out


def to_json(buchi, name: str | None = None) -> str:
    return json.dumps(to_json_dict(buchi, name), indent=2) + "\n"


def from_json_dict(data: dict):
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
