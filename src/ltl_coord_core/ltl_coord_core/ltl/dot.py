"""Graphviz (dot) rendering of a TGBA: one node per state, edges labelled `guard {sets}`."""

from __future__ import annotations

from ltl_coord_core.ltl.automaton import Buchi
from ltl_coord_core.ltl.labels import guard_text

__all__ = ["to_dot"]


def _escape(text: str) -> str:
    return text.replace("\\", "\\\\").replace('"', '\\"')


def to_dot(buchi: Buchi, name: str | None = None) -> str:
    """A `digraph` with an arrow from an invisible point into the initial state."""
    title = _escape(name) if name is not None else "TGBA"
    sets = f"{buchi.num_acc} acceptance set" + ("" if buchi.num_acc == 1 else "s")
    lines = [
        f'digraph "{title}" {{',
        "  rankdir=LR;",
        f'  label="{title}\\n{sets}";',
        "  labelloc=t;",
        "  node [shape=circle, fontname=Helvetica];",
        "  edge [fontname=Helvetica];",
    ]
    if buchi.num_states > 0:
        lines.append('  __start [shape=point, label=""];')
        lines.append(f"  __start -> {buchi.initial};")
    for state in range(buchi.num_states):
        lines.append(f'  {state} [label="{state}"];')
    for state in range(buchi.num_states):
        for edge in buchi.out(state):
            label = _escape(guard_text(buchi.aps, edge.pos, edge.neg))
            if edge.acc:
                label += "\\n{" + " ".join(str(i) for i in sorted(edge.acc)) + "}"
            lines.append(f'  {edge.src} -> {edge.dst} [label="{label}"];')
    lines.append("}")
    return "\n".join(lines) + "\n"
