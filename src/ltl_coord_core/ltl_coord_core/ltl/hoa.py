"""HOA v1 (Hanoi Omega-Automata) writer and a small, strict reader for our TGBAs.

Written form (transition-based generalized Büchi, explicit conjunctive labels):

    HOA: v1
    name: "GFa"
    States: 1
    Start: 0
    AP: 1 "a"
    acc-name: Buchi
    Acceptance: 1 Inf(0)
    properties: trans-labels explicit-labels trans-acc
    --BODY--
    State: 0
    [0] 0 {0}
    [!0] 0
    --END--

`acc-name` is `all` (`Acceptance: 0 t`) without acceptance sets, `Buchi` with one and
`generalized-Buchi k` with k. The reader accepts what the writer emits and a little more (header items
in any order, `tool:`/`properties:` ignored, labels that are disjunctions of conjunctions, which it
splits into one edge per disjunct); anything else is a `HoaError` naming the line.
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING

from ltl_coord_core.ltl.labels import hoa_label

if TYPE_CHECKING:
    from ltl_coord_core.ltl.automaton import Buchi, Edge

__all__ = ["to_hoa", "parse_hoa", "parse_hoa_stream", "HoaError"]


class HoaError(ValueError):
    """Malformed or unsupported HOA text; the message names the line."""

    def __init__(self, message: str, line: int):
        super().__init__(f"HOA line {line}: {message}")
        self.line = line


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _acceptance(num_acc: int) -> tuple[str, str]:
    if num_acc == 0:
        return "all", "0 t"
    cond = "&".join(f"Inf({i})" for i in range(num_acc))
    name = "Buchi" if num_acc == 1 else f"generalized-Buchi {num_acc}"
    return name, f"{num_acc} {cond}"


def to_hoa(buchi: Buchi, name: str | None = None) -> str:
    """The automaton as one HOA v1 document ending with `--END--` and a newline."""
    acc_name, acceptance = _acceptance(buchi.num_acc)
    lines = ["HOA: v1"]
    if name is not None:
        lines.append(f"name: {_quote(name)}")
    lines.append(f"States: {buchi.num_states}")
    if buchi.num_states > 0:
        lines.append(f"Start: {buchi.initial}")
    lines.append(" ".join([f"AP: {len(buchi.aps)}"] + [_quote(a) for a in buchi.aps]))
    lines.append(f"acc-name: {acc_name}")
    lines.append(f"Acceptance: {acceptance}")
    lines.append("properties: trans-labels explicit-labels trans-acc")
    lines.append("--BODY--")
    for state in range(buchi.num_states):
        lines.append(f"State: {state}")
        for edge in buchi.out(state):
            text = f"[{hoa_label(buchi.aps, edge.pos, edge.neg)}] {edge.dst}"
            if edge.acc:
                text += " {" + " ".join(str(i) for i in sorted(edge.acc)) + "}"
            lines.append(text)
    lines.append("--END--")
    return "\n".join(lines) + "\n"


_HEADER = re.compile(r"([A-Za-z][A-Za-z0-9_-]*):\s*(.*)\Z")
_STRING = re.compile(r'"((?:[^"\\]|\\.)*)"')
_STATE = re.compile(r"State:\s*(\d+)(?:\s+\"(?:[^\"\\]|\\.)*\")?\s*\Z")
_EDGE = re.compile(r"\[([^\]]*)\]\s*(\d+)\s*(?:\{([\d\s]*)\})?\s*\Z")
_LITERAL = re.compile(r"(!?)\s*(\d+)\Z")
_INF = re.compile(r"Inf\((\d+)\)\Z")


def _unquote(body: str) -> str:
    return re.sub(r"\\(.)", r"\1", body)


def _parse_acceptance(value: str, lineno: int) -> int:
    parts = value.split(None, 1)
    if not parts or not parts[0].isdigit():
        raise HoaError(f"bad Acceptance: {value!r}", lineno)
    count = int(parts[0])
    cond = parts[1].replace(" ", "") if len(parts) > 1 else ""
    if count == 0 and cond == "t":
        return 0
    sets = []
    for term in cond.split("&"):
        m = _INF.match(term)
        if not m:
            raise HoaError(f"only conjunctions of Inf(i) are supported, got {value!r}", lineno)
        sets.append(int(m.group(1)))
    if sorted(sets) != list(range(count)):
        raise HoaError(f"Acceptance must be Inf(0)&...&Inf({count - 1}), got {value!r}", lineno)
    return count


def _parse_label(
    label: str, aps: tuple[str, ...], lineno: int
) -> list[tuple[frozenset[str], frozenset[str]]]:
    guards: list[tuple[frozenset[str], frozenset[str]]] = []
    for disjunct in label.split("|"):
        disjunct = disjunct.strip()
        if disjunct == "f":
            continue
        pos: set[str] = set()
        neg: set[str] = set()
        if disjunct != "t":
            for lit in disjunct.split("&"):
                m = _LITERAL.match(lit.strip())
                if not m:
                    raise HoaError(f"unsupported label literal {lit.strip()!r}", lineno)
                index = int(m.group(2))
                if index >= len(aps):
                    raise HoaError(f"AP index {index} out of range (AP: {len(aps)})", lineno)
                (neg if m.group(1) else pos).add(aps[index])
        guards.append((frozenset(pos), frozenset(neg)))
    return guards


def parse_hoa(text: str) -> Buchi:
    """Read one HOA document (as written by `to_hoa`) back into a `Buchi`."""
    automata = parse_hoa_stream(text)
    if len(automata) != 1:
        raise HoaError(f"expected one automaton, found {len(automata)}", 1)
    return automata[0]


def parse_hoa_stream(text: str) -> list[Buchi]:
    """Read a concatenation of HOA documents, each ending with `--END--`."""
    from ltl_coord_core.ltl.automaton import Buchi, Edge

    result: list[Buchi] = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        if not lines[i].strip():
            i += 1
            continue
        i, automaton = _parse_one(lines, i, Buchi, Edge)
        result.append(automaton)
    return result


def _parse_one(lines: list[str], i: int, buchi_cls: type[Buchi], edge_cls: type[Edge]) -> tuple[int, Buchi]:
    first = lines[i].strip()
    if first != "HOA: v1":
        raise HoaError(f"expected 'HOA: v1', got {first!r}", i + 1)
    i += 1
    num_states = None
    start = None
    aps: tuple[str, ...] | None = None
    num_acc = None
    while True:
        if i >= len(lines):
            raise HoaError("missing --BODY--", i)
        line = lines[i].strip()
        i += 1
        if not line:
            continue
        if line == "--BODY--":
            break
        m = _HEADER.match(line)
        if not m:
            raise HoaError(f"bad header line {line!r}", i)
        key, value = m.groups()
        if key == "States":
            num_states = int(value)
        elif key == "Start":
            if start is not None or not value.strip().isdigit():
                raise HoaError("exactly one single-state Start: is supported", i)
            start = int(value)
        elif key == "AP":
            count, _, rest = value.partition(" ")
            names = tuple(_unquote(s) for s in _STRING.findall(rest))
            if not count.isdigit() or int(count) != len(names):
                raise HoaError(f"AP count does not match the names: {value!r}", i)
            aps = names
        elif key == "Acceptance":
            num_acc = _parse_acceptance(value, i)
        elif key in ("name", "acc-name", "properties", "tool"):
            if key == "properties" and "state-acc" in value.split():
                raise HoaError("state-based acceptance is not supported", i)
        else:
            raise HoaError(f"unsupported header item {key!r}", i)
    if num_states is None or aps is None or num_acc is None:
        raise HoaError("States:, AP: and Acceptance: are required", i)
    if start is None:
        if num_states:
            raise HoaError("Start: is required when there are states", i)
        start = 0
    edges: list[Edge] = []
    state: int | None = None
    seen: set[int] = set()
    while True:
        if i >= len(lines):
            raise HoaError("missing --END--", i)
        line = lines[i].strip()
        i += 1
        if not line:
            continue
        if line == "--END--":
            break
        m = _STATE.match(line)
        if m:
            state = int(m.group(1))
            if state >= num_states or state in seen:
                raise HoaError(f"state {state} out of range or repeated", i)
            seen.add(state)
            continue
        m = _EDGE.match(line)
        if not m or state is None:
            raise HoaError(f"expected 'State: n' or an edge '[label] dst {{sets}}', got {line!r}", i)
        label, dst_text, acc = m.groups()
        dst = int(dst_text)
        if dst >= num_states:
            raise HoaError(f"edge target {dst} out of range", i)
        marks = frozenset(int(x) for x in (acc or "").split())
        if any(x >= num_acc for x in marks):
            raise HoaError(f"acceptance set out of range in {line!r}", i)
        for pos, neg in _parse_label(label, aps, i):
            edges.append(edge_cls(state, dst, pos, neg, marks))
    automaton = buchi_cls(aps=aps, num_states=num_states, initial=start, edges=tuple(edges), num_acc=num_acc)
    return i, automaton
