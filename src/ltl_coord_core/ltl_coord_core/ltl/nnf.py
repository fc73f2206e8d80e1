"""Hash-consed LTL formulas in negation normal form, the translator's internal representation.

Operators: constants, literals (an atomic proposition or its negation), n-ary `&`/`|`, `X`, `F`, `G`,
`U`, `R`. Every node is unique (structurally equal nodes are the same object), so identity is
equality and sets of nodes are cheap. `key` is a canonical string: sorting by it gives an order that
does not depend on hashing or on the order nodes were created (the translator is deterministic).

The constructors `mk_*` apply cheap local rewriting rules (Etessami–Holzmann / Somenzi–Bloem):
constant folding, `GGf = Gf`, `FFf = Ff`, `G(a & b) = Ga & Gb` (while `Fa | Fb = F(a | b)` is merged by
`rewrite.simplify`: one eventuality instead of a choice between two), `F(a | e) = Fa | e`,
`true U f = F f`, `false R f = G f`, pure-eventuality and pure-universality absorption
(`F e = e`, `a U e = e` for an eventuality `e`; `G u = u`, `a R u = u` for a universal `u`), and
suspension (`X s = s` for `s` both eventual and universal, e.g. `XGFf = GFf`, `XFGf = FGf`), and
`GF(f & e) = GF f & G e` for an eventuality `e` (`GF(a & F b) = GFa & GFb`), dually
`FG(g | u) = FG g | F u` for a universal `u`.
"""

from __future__ import annotations

from collections.abc import Iterable

TRUE_OP = "t"
FALSE_OP = "f"
AP = "p"
NAP = "!p"
AND = "&"
OR = "|"
NEXT = "X"
EVENTUALLY = "F"
ALWAYS = "G"
UNTIL = "U"
RELEASE = "R"

LITERAL_OPS = frozenset({AP, NAP})


class Node:
    """One NNF formula node. Create nodes only with the `mk_*` functions."""

    __slots__ = ("__weakref__", "args", "eventual", "key", "name", "op", "size", "universal")

    op: str
    args: tuple[Node, ...]
    name: str | None
    key: str
    eventual: bool
    universal: bool
    size: int

    def __repr__(self) -> str:
        return f"Node({self.key})"

    @property
    def ap(self) -> str:
        """The proposition of a literal (`p` or `!p`)."""
        if self.name is None:
            raise ValueError(f"{self.key} is not a literal")
        return self.name

    @property
    def suspendable(self) -> bool:
        """Both a pure eventuality and purely universal (`GFa`, `FGa`): `X s = s`."""
        return self.eventual and self.universal

    @property
    def is_literal(self) -> bool:
        return self.op in LITERAL_OPS


_TABLE: dict[tuple[str, tuple[int, ...], str | None], Node] = {}


def _intern(op: str, args: tuple[Node, ...], name: str | None = None) -> Node:
    ident = (op, tuple(id(a) for a in args), name)
    node = _TABLE.get(ident)
    if node is not None:
        return node
    node = Node()
    node.op = op
    node.args = args
    node.name = name
    node.size = 1 + sum(a.size for a in args)
    if op == TRUE_OP:
        node.key = "1"
    elif op == FALSE_OP:
        node.key = "0"
    elif op in LITERAL_OPS:
        if name is None:
            raise ValueError(f"a literal ({op!r}) needs a proposition name")
        node.key = ("!" if op == NAP else "") + _quoted(name)
    else:
        node.key = op + "(" + ",".join(a.key for a in args) + ")"
    node.eventual, node.universal = _classes(op, args)
    _TABLE[ident] = node
    return node


def _quoted(name: str) -> str:
    """The name in double quotes with `\\` and `"` escaped, so keys of distinct nodes differ."""
    return '"' + name.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _classes(op: str, args: tuple[Node, ...]) -> tuple[bool, bool]:
    """(pure eventuality: F f == f, purely universal: G f == f) by Etessami–Holzmann's rules."""
    if op in (TRUE_OP, FALSE_OP):
        return True, True
    if op in LITERAL_OPS:
        return False, False
    if op in (AND, OR):
        return all(a.eventual for a in args), all(a.universal for a in args)
    if op == NEXT:
        return args[0].eventual, args[0].universal
    if op == EVENTUALLY:
        return True, args[0].universal
    if op == ALWAYS:
        return args[0].eventual, True
    if op == UNTIL:
        left, right = args
        return right.eventual, left.universal and right.universal
    if op == RELEASE:
        left, right = args
        return left.eventual and right.eventual, right.universal
    raise ValueError(f"unknown operator {op!r}")


TRUE = _intern(TRUE_OP, ())
FALSE = _intern(FALSE_OP, ())


def mk_ap(name: str) -> Node:
    return _intern(AP, (), name)


def mk_nap(name: str) -> Node:
    return _intern(NAP, (), name)


def sort_nodes(nodes: Iterable[Node]) -> list[Node]:
    """Nodes in canonical order (by `key`)."""
    return sorted(nodes, key=_key)


def _key(node: Node) -> str:
    return node.key


def _mk_junction(op: str, args: Iterable[Node], unit: Node, zero: Node) -> Node:
    """`op` over `args`: flattened, deduplicated, `unit` dropped, `zero` absorbing (also for a
    literal beside its negation), sorted."""
    items: set[Node] = set()
    for a in args:
        if a is zero:
            return zero
        if a is unit:
            continue
        if a.op == op:
            items.update(a.args)
        else:
            items.add(a)
    for a in items:
        if a.op in LITERAL_OPS and negate(a) in items:
            return zero
    if not items:
        return unit
    if len(items) == 1:
        return next(iter(items))
    return _intern(op, tuple(sort_nodes(items)))


def mk_and(args: Iterable[Node]) -> Node:
    """Conjunction: flattened, deduplicated, constants folded, `a & !a = false`, sorted."""
    return _mk_junction(AND, args, TRUE, FALSE)


def mk_or(args: Iterable[Node]) -> Node:
    """Disjunction: flattened, deduplicated, constants folded, `a | !a = true`, sorted."""
    return _mk_junction(OR, args, FALSE, TRUE)


def mk_next(arg: Node) -> Node:
    if arg.suspendable:
        return arg
    return _intern(NEXT, (arg,))


def mk_eventually(arg: Node) -> Node:
    if arg.eventual:
        return arg
    if arg.op == OR and any(a.eventual for a in arg.args):
        rest = [a for a in arg.args if not a.eventual]
        return mk_or([mk_eventually(mk_or(rest))] + [a for a in arg.args if a.eventual])
    if arg.op == UNTIL:
        return mk_eventually(arg.args[1])
    if arg.op == NEXT:
        return mk_next(mk_eventually(arg.args[0]))
    if arg.op == ALWAYS and arg.args[0].op == OR and any(a.universal for a in arg.args[0].args):
        # FG(g | u) = FG g | F u for a universal u (dual of GF(f & e) = GF f & G e)
        parts = arg.args[0].args
        rest = [a for a in parts if not a.universal]
        later = [mk_eventually(a) for a in parts if a.universal]
        return mk_or([mk_eventually(mk_always(mk_or(rest)))] + later)
    if arg.op == AND and any(a.suspendable for a in arg.args):
        rest = [a for a in arg.args if not a.suspendable]
        return mk_and([mk_eventually(mk_and(rest))] + [a for a in arg.args if a.suspendable])
    return _intern(EVENTUALLY, (arg,))


def mk_always(arg: Node) -> Node:
    if arg.universal:
        return arg
    if arg.op == AND:
        return mk_and(mk_always(a) for a in arg.args)
    if arg.op == RELEASE:
        return mk_always(arg.args[1])
    if arg.op == NEXT:
        return mk_next(mk_always(arg.args[0]))
    if arg.op == EVENTUALLY and arg.args[0].op == AND and any(a.eventual for a in arg.args[0].args):
        # GF(f & e) = GF f & G e for an eventuality e (G e = GF e): GF(a & F b) = GF a & GF b
        parts = arg.args[0].args
        rest = [a for a in parts if not a.eventual]
        always = [mk_always(a) for a in parts if a.eventual]
        return mk_and([mk_always(mk_eventually(mk_and(rest)))] + always)
    if arg.op == OR and any(a.suspendable for a in arg.args):
        rest = [a for a in arg.args if not a.suspendable]
        return mk_or([mk_always(mk_or(rest))] + [a for a in arg.args if a.suspendable])
    return _intern(ALWAYS, (arg,))


def mk_until(left: Node, right: Node) -> Node:
    if right is TRUE or right is FALSE or left is FALSE or right.eventual or left is right:
        return right
    if left is TRUE:
        return mk_eventually(right)
    if right.op == UNTIL and right.args[0] is left:
        return right
    return _intern(UNTIL, (left, right))


def mk_release(left: Node, right: Node) -> Node:
    if right is TRUE or right is FALSE or left is TRUE or right.universal or left is right:
        return right
    if left is FALSE:
        return mk_always(right)
    if right.op == RELEASE and right.args[0] is left:
        return right
    return _intern(RELEASE, (left, right))


_NEGATION: dict[int, Node] = {}


def negate(f: Node) -> Node:
    """The NNF of `!f` (cached)."""
    cached = _NEGATION.get(id(f))
    if cached is not None:
        return cached
    op = f.op
    if op == TRUE_OP:
        result = FALSE
    elif op == FALSE_OP:
        result = TRUE
    elif op == AP:
        result = mk_nap(f.ap)
    elif op == NAP:
        result = mk_ap(f.ap)
    elif op == AND:
        result = mk_or(negate(a) for a in f.args)
    elif op == OR:
        result = mk_and(negate(a) for a in f.args)
    elif op == NEXT:
        result = mk_next(negate(f.args[0]))
    elif op == EVENTUALLY:
        result = mk_always(negate(f.args[0]))
    elif op == ALWAYS:
        result = mk_eventually(negate(f.args[0]))
    elif op == UNTIL:
        result = mk_release(negate(f.args[0]), negate(f.args[1]))
    elif op == RELEASE:
        result = mk_until(negate(f.args[0]), negate(f.args[1]))
    else:
        raise ValueError(f"unknown operator {op!r}")
    _NEGATION[id(f)] = result
    return result


def conjuncts(f: Node) -> tuple[Node, ...]:
    """The top-level conjuncts of `f` (`()` for true)."""
    if f is TRUE:
        return ()
    if f.op == AND:
        return f.args
    return (f,)


def to_text(f: Node) -> str:
    """Readable Spot-style text of a node (for debugging and state names)."""
    op = f.op
    if op == TRUE_OP:
        return "true"
    if op == FALSE_OP:
        return "false"
    if op == AP:
        return f.ap
    if op == NAP:
        return "!" + f.ap
    if op in (AND, OR):
        return "(" + f" {op} ".join(to_text(a) for a in f.args) + ")"
    if op in (NEXT, EVENTUALLY, ALWAYS):
        return op + to_text(f.args[0])
    return "(" + to_text(f.args[0]) + f" {op} " + to_text(f.args[1]) + ")"
