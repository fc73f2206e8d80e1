"""LTL formula syntax trees: frozen, hashable dataclasses, printing and atom collection.

The node classes follow the pylogics shape. `And`/`Or` are n-ary (at least two arguments) exactly as
the text was written: `a & b & c` is one `And` of three, `(a & b) & c` an `And` inside an `And`.
`to_string(f)` prints a formula that `parse_ltl` reads back to an equal tree.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import TypeVar, dataclass_transform

__all__ = [
    "Formula",
    "TrueF",
    "FalseF",
    "Atom",
    "Not",
    "Next",
    "Eventually",
    "Always",
    "And",
    "Or",
    "Implies",
    "Equiv",
    "Xor",
    "Until",
    "Release",
    "WeakUntil",
    "StrongRelease",
    "UNARY_TYPES",
    "BINARY_TYPES",
    "children",
    "atoms",
    "size",
    "depth",
    "to_string",
    "is_plain_ap_name",
]


_F = TypeVar("_F", bound="Formula")


def _cached_hash(cls: type[_F]) -> type[_F]:
    """Wrap the dataclass-generated `__hash__` so each node computes its hash only once."""
    generated = cls.__hash__

    def __hash__(self: _F) -> int:
        try:
            cached: int = self.__dict__["_hash"]
            return cached
        except KeyError:
            value = generated(self)
            object.__setattr__(self, "_hash", value)
            return value

    cls.__hash__ = __hash__  # type: ignore[method-assign,assignment]  # the per-node cache replaces it
    return cls


@dataclass_transform(frozen_default=True, eq_default=True)
def _node(cls: type[_F]) -> type[_F]:
    return _cached_hash(dataclass(frozen=True, repr=True, eq=True)(cls))


class Formula:
    """Base class of every LTL formula node."""

    __slots__ = ()

    def __str__(self) -> str:
        return to_string(self)

    def __getstate__(self) -> dict[str, object]:
        state = dict(self.__dict__)
        state.pop("_hash", None)
        return state


@_node
class TrueF(Formula):
    """The constant `true`."""


@_node
class FalseF(Formula):
    """The constant `false`."""


@_node
class Atom(Formula):
    """An atomic proposition (a service name)."""

    name: str


@_node
class Not(Formula):
    arg: Formula


@_node
class Next(Formula):
    arg: Formula


@_node
class Eventually(Formula):
    arg: Formula


@_node
class Always(Formula):
    arg: Formula


def _check_nary(node: And | Or, kind: str) -> None:
    if not isinstance(node.args, tuple):
        object.__setattr__(node, "args", tuple(node.args))
    if len(node.args) < 2:
        raise ValueError(f"{kind} needs at least two arguments, got {len(node.args)}")


@_node
class And(Formula):
    args: tuple[Formula, ...]

    def __post_init__(self) -> None:
        _check_nary(self, "And")


@_node
class Or(Formula):
    args: tuple[Formula, ...]

    def __post_init__(self) -> None:
        _check_nary(self, "Or")


@_node
class Implies(Formula):
    left: Formula
    right: Formula


@_node
class Equiv(Formula):
    left: Formula
    right: Formula


@_node
class Xor(Formula):
    left: Formula
    right: Formula


@_node
class Until(Formula):
    """`left U right`: right eventually holds, left holds at every earlier position."""

    left: Formula
    right: Formula


@_node
class Release(Formula):
    """`left R right`: right holds up to and including the first position where left holds."""

    left: Formula
    right: Formula


@_node
class WeakUntil(Formula):
    """`left W right` = `(left U right) | G left`."""

    left: Formula
    right: Formula


@_node
class StrongRelease(Formula):
    """`left M right` = `(left R right) & F left`."""

    left: Formula
    right: Formula


UNARY_TYPES = (Not, Next, Eventually, Always)
BINARY_TYPES = (Implies, Equiv, Xor, Until, Release, WeakUntil, StrongRelease)

_UNARY_SYMBOL = {Not: "!", Next: "X", Eventually: "F", Always: "G"}
_BINARY_SYMBOL = {
    Implies: "->",
    Equiv: "<->",
    Xor: "xor",
    Until: "U",
    Release: "R",
    WeakUntil: "W",
    StrongRelease: "M",
}
_NARY_SYMBOL = {And: "&", Or: "|"}

_PLAIN_AP = re.compile(r"[a-z_][a-z0-9_]*\Z")
_KEYWORDS = frozenset({"true", "false", "xor"})


def is_plain_ap_name(name: str) -> bool:
    """True when `name` can be written without quotes (not a keyword such as `true` or `xor`)."""
    return bool(_PLAIN_AP.match(name)) and name not in _KEYWORDS


def children(f: Formula) -> tuple[Formula, ...]:
    """The direct subformulas of `f`, left to right."""
    if isinstance(f, (And, Or)):
        return f.args
    if isinstance(f, UNARY_TYPES):
        return (f.arg,)
    if isinstance(f, BINARY_TYPES):
        return (f.left, f.right)
    if isinstance(f, (TrueF, FalseF, Atom)):
        return ()
    raise TypeError(f"not an LTL formula: {f!r}")


def _postorder(f: Formula) -> list[Formula]:
    """Every node of `f` (with repetitions), children before parents, without recursion."""
    out: list[Formula] = []
    stack: list[tuple[Formula, bool]] = [(f, False)]
    while stack:
        node, expanded = stack.pop()
        if expanded:
            out.append(node)
            continue
        stack.append((node, True))
        for child in reversed(children(node)):
            stack.append((child, False))
    return out


def atoms(f: Formula) -> frozenset[str]:
    """The names of the atomic propositions occurring in `f`."""
    return frozenset(n.name for n in _postorder(f) if isinstance(n, Atom))


def size(f: Formula) -> int:
    """Number of nodes of the syntax tree (shared subtrees counted once per occurrence)."""
    return len(_postorder(f))


def depth(f: Formula) -> int:
    """Height of the syntax tree: 1 for an atom or constant."""
    height: dict[int, int] = {}
    for node in _postorder(f):
        kids = children(node)
        height[id(node)] = 1 + max((height[id(k)] for k in kids), default=0)
    return height[id(f)]


def _quote(name: str) -> str:
    escaped = name.replace("\\", "\\\\").replace('"', '\\"')
    return f'"{escaped}"'


def to_string(f: Formula) -> str:
    """Print `f` in the parser's syntax, parenthesising every compound operand of a binary operator.

    Unary operators are written next to their operand (`GFa`, `X!b`), constants as `true`/`false`,
    atoms bare when their name is a plain identifier and double-quoted otherwise.
    """
    text: dict[int, str] = {}
    for node in _postorder(f):
        text[id(node)] = _render(node, text)
    return text[id(f)]


def _render(node: Formula, text: dict[int, str]) -> str:
    if isinstance(node, TrueF):
        return "true"
    if isinstance(node, FalseF):
        return "false"
    if isinstance(node, Atom):
        return node.name if is_plain_ap_name(node.name) else _quote(node.name)
    if isinstance(node, UNARY_TYPES):
        return _UNARY_SYMBOL[type(node)] + _operand(node.arg, text)
    if isinstance(node, (And, Or)):
        sep = f" {_NARY_SYMBOL[type(node)]} "
        return sep.join(_operand(a, text) for a in node.args)
    if isinstance(node, BINARY_TYPES):
        op = _BINARY_SYMBOL[type(node)]
        return f"{_operand(node.left, text)} {op} {_operand(node.right, text)}"
    raise TypeError(f"not an LTL formula: {node!r}")


def _operand(node: Formula, text: dict[int, str]) -> str:
    s = text[id(node)]
    if isinstance(node, (TrueF, FalseF, Atom) + UNARY_TYPES):
        return s
    return f"({s})"
