"""Plain-text listing of a TGBA for people: a summary line, then each state's outgoing edges."""

from __future__ import annotations

from ltl_coord_core.ltl.automaton import Buchi
from ltl_coord_core.ltl.labels import guard_text

__all__ = ["to_text"]


def _plural(count: int, word: str) -> str:
    return f"{count} {word}" + ("" if count == 1 else "s")


def to_text(buchi: Buchi, name: str | None = None) -> str:
    head = "TGBA" + (f" for {name}" if name is not None else "")
    summary = ", ".join(
        [
            _plural(buchi.num_states, "state"),
            _plural(len(buchi.edges), "edge"),
            _plural(buchi.num_acc, "acceptance set"),
        ]
    )
    lines = [f"{head}: {summary}", f"propositions: {' '.join(buchi.aps) or '(none)'}"]
    if buchi.num_states > 0:
        lines.append(f"initial state: {buchi.initial}")
    for state in range(buchi.num_states):
        lines.append(f"state {state}:")
        out = buchi.out(state)
        if not out:
            lines.append("  (no edges)")
        for e in out:
            sets = " {" + " ".join(str(i) for i in sorted(e.acc)) + "}" if e.acc else ""
            lines.append(f"  [{guard_text(buchi.aps, e.pos, e.neg)}] -> {e.dst}{sets}")
    return "\n".join(lines) + "\n"
