"""`parse_ltl(text) -> Formula`: the LTL reader (lark, LALR, grammar in `grammar.lark`).

Syntax (Spot / ltl2ba compatible):
- atomic propositions: `[a-z_][a-z0-9_]*` (except the keywords `true`, `false`, `xor`), or any text in
  double quotes with `\\"` and `\\\\` escapes (`"r_1"`, `"true"`);
- constants `true` `false` `1` `0`; unary `!` `X` `F` `G` `[]` (= G) `<>` (= F);
- binary, lowest precedence first: `<->` `<=>`; `->` `=>` (right-assoc); `xor` `^`; `|` `||`; `&` `&&`;
  `U` `R` `V` (= R) `W` `M` (right-assoc, all one level); unary operators bind tightest.

Tokenisation rule for juxtaposed operators: proposition names contain no uppercase letters, so every
uppercase letter is an operator token of its own. `GFp0` is `G F p0`, `!GFa` is `!(G(F(a)))`,
`Xp1` is `X p1`, and `aUb` is `a U b`. An uppercase letter that is no operator (`A`, `Y`) is an error;
a proposition with uppercase letters must be quoted (`"Door"`).

Limits: at most `MAX_LENGTH` characters and a syntax tree at most `MAX_DEPTH` levels high.
Every failure is an `LtlSyntaxError` with the position of the offending place.
"""

from __future__ import annotations

import hashlib
import os
import sys
import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import cast

import lark

from ltl_coord_core.ltl.errors import LtlSyntaxError
from ltl_coord_core.ltl.syntax import (
    Always,
    And,
    Atom,
    Equiv,
    Eventually,
    FalseF,
    Formula,
    Implies,
    Next,
    Not,
    Or,
    Release,
    StrongRelease,
    TrueF,
    Until,
    WeakUntil,
    Xor,
)

__all__ = ["parse_ltl", "MAX_LENGTH", "MAX_DEPTH"]

MAX_LENGTH = 10_000
MAX_DEPTH = 200

_TRUE = TrueF()
_FALSE = FalseF()


@dataclass(frozen=True)
class _Part:
    """A parsed subformula with its tree height and the offset where its text starts."""

    formula: Formula
    height: int
    start: int


class _Rejected(Exception):
    """Raised by a parser callback; `parse_ltl` turns it into an `LtlSyntaxError` with the text."""

    def __init__(self, message: str, position: int):
        super().__init__(message)
        self.message = message
        self.position = position


_Item = lark.Token | _Part


def _token(item: _Item) -> lark.Token:
    if not isinstance(item, lark.Token):
        raise TypeError(f"grammar callback expected a token, got {item!r}")
    return item


def _part(item: _Item) -> _Part:
    if not isinstance(item, _Part):
        raise TypeError(f"grammar callback expected a subformula, got {item!r}")
    return item


class _Builder(lark.Transformer[_Part]):
    """LALR callbacks building `_Part`s bottom-up while parsing (no recursion over the tree).

    Stateless, so the one module-level Lark instance can share it between threads. Lark hands each
    callback the rule's children: the kept tokens and the `_Part`s of its subformulas.
    """

    def _make(self, formula: Formula, kids: list[_Part], start: int) -> _Part:
        height = 1 + max((k.height for k in kids), default=0)
        if height > MAX_DEPTH:
            raise _Rejected(f"formula nests deeper than the limit of {MAX_DEPTH} levels", start)
        return _Part(formula, height, start)

    def ap(self, items: list[_Item]) -> _Part:
        (tok,) = map(_token, items)
        return _Part(Atom(str(tok)), 1, tok.start_pos)

    def qap(self, items: list[_Item]) -> _Part:
        (tok,) = map(_token, items)
        raw = str(tok)[1:-1]
        name = _unescape(raw)
        if not name:
            raise _Rejected("empty quoted proposition", tok.start_pos)
        return _Part(Atom(name), 1, tok.start_pos)

    def true(self, items: list[_Item]) -> _Part:
        return _Part(_TRUE, 1, _token(items[0]).start_pos)

    def false(self, items: list[_Item]) -> _Part:
        return _Part(_FALSE, 1, _token(items[0]).start_pos)

    def paren(self, items: list[_Item]) -> _Part:
        lpar, inner = _token(items[0]), _part(items[1])
        return _Part(inner.formula, inner.height, lpar.start_pos)

    def _unary(self, cls: Callable[[Formula], Formula], items: list[_Item]) -> _Part:
        tok, arg = _token(items[0]), _part(items[1])
        return self._make(cls(arg.formula), [arg], tok.start_pos)

    def not_(self, items: list[_Item]) -> _Part:
        return self._unary(Not, items)

    def next_(self, items: list[_Item]) -> _Part:
        return self._unary(Next, items)

    def eventually(self, items: list[_Item]) -> _Part:
        return self._unary(Eventually, items)

    def always(self, items: list[_Item]) -> _Part:
        return self._unary(Always, items)

    def _binary(self, cls: Callable[[Formula, Formula], Formula], items: list[_Item]) -> _Part:
        left, right = map(_part, items)
        return self._make(cls(left.formula, right.formula), [left, right], left.start)

    def equiv(self, items: list[_Item]) -> _Part:
        return self._binary(Equiv, items)

    def implies(self, items: list[_Item]) -> _Part:
        return self._binary(Implies, items)

    def xor(self, items: list[_Item]) -> _Part:
        return self._binary(Xor, items)

    def until(self, items: list[_Item]) -> _Part:
        return self._binary(Until, items)

    def release(self, items: list[_Item]) -> _Part:
        return self._binary(Release, items)

    def weak_until(self, items: list[_Item]) -> _Part:
        return self._binary(WeakUntil, items)

    def strong_release(self, items: list[_Item]) -> _Part:
        return self._binary(StrongRelease, items)

    def and_(self, items: list[_Item]) -> _Part:
        parts = [_part(i) for i in items]
        return self._make(And(tuple(p.formula for p in parts)), parts, parts[0].start)

    def or_(self, items: list[_Item]) -> _Part:
        parts = [_part(i) for i in items]
        return self._make(Or(tuple(p.formula for p in parts)), parts, parts[0].start)


def _unescape(raw: str) -> str:
    out: list[str] = []
    i = 0
    while i < len(raw):
        ch = raw[i]
        if ch == "\\" and i + 1 < len(raw):
            out.append(raw[i + 1])
            i += 2
        else:
            out.append(ch)
            i += 1
    return "".join(out)


_GRAMMAR_LOCK = threading.Lock()
_LARK: lark.Lark | None = None


def _grammar() -> str:
    return resources.files("ltl_coord_core.ltl").joinpath("grammar.lark").read_text()


def parser_cache_file(grammar: str | None = None) -> Path:
    """Where `write_parser_cache` puts lark's analysed LALR tables of `grammar` (default: the
    packaged one): the package's `__pycache__`, beside the .pyc files of the same trust, named by
    the grammar, lark's version and Python's, so any change of those names another file."""
    text = _grammar() if grammar is None else grammar
    key = hashlib.sha256(f"{text}\0{lark.__version__}\0{sys.version}".encode()).hexdigest()[:20]
    return Path(__file__).resolve().parent / "__pycache__" / f"grammar.lark.{key}.cache"


def _build_lark(grammar: str, cache: Path | None) -> lark.Lark:
    """The LALR parser of `grammar`; with `cache` (a file lark wrote): its tables loaded from it
    (lark checks the grammar's and its own version's hash in the file, and rebuilds on mismatch)."""
    # lark 1.x names the lexer "basic"; the older stubs installed beside it still say "standard".
    return lark.Lark(
        grammar,
        parser="lalr",
        lexer="basic",  # type: ignore[arg-type, unused-ignore]
        start="start",
        transformer=_Builder(),
        cache=str(cache) if cache is not None else False,
    )


def write_parser_cache(target: Path | None = None) -> Path:
    """Write lark's cache of the packaged grammar to `target` (default `parser_cache_file()`;
    scripts/setup does, with the .pyc files), atomically: every node reading it at start skips the
    grammar analysis (about 40 ms of CPU per process). Returns the file."""
    target = parser_cache_file() if target is None else target
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f"{target.name}.{os.getpid()}.tmp")
    try:
        _build_lark(_grammar(), tmp)
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)
    return target


def _lark() -> lark.Lark:
    """The module's one Lark LALR parser (built on first use, from the cache `write_parser_cache`
    wrote when there is one: not written here unless lark finds it unreadable, so the nodes of a
    team starting together only read it; the tree is built by `_Builder`)."""
    global _LARK
    with _GRAMMAR_LOCK:
        if _LARK is None:
            grammar = _grammar()
            cache = parser_cache_file(grammar)
            _LARK = _build_lark(grammar, cache if cache.is_file() else None)
        return _LARK


_TOKEN_NAMES = {
    "AP": "a proposition",
    "QAP": "a quoted proposition",
    "TRUE": "'true'",
    "FALSE": "'false'",
    "ONE": "'1'",
    "ZERO": "'0'",
    "_XOR_WORD": "'xor'",
    "_CARET": "'^'",
    "_EQUIV": "'<->'",
    "_IMPLIES": "'->'",
    "_OR": "'|'",
    "_AND": "'&'",
    "_UNTIL": "'U'",
    "_RELEASE": "'R'",
    "_WEAK": "'W'",
    "_STRONG": "'M'",
    "NOT": "'!'",
    "NEXT": "'X'",
    "EVENTUALLY": "'F'",
    "ALWAYS": "'G'",
    "LPAR": "'('",
    "_RPAR": "')'",
    "$END": "end of formula",
}
_OPERAND_TOKENS = frozenset({"AP", "QAP", "TRUE", "FALSE", "ONE", "ZERO", "LPAR", "NOT"})
_BINARY_TOKENS = frozenset(
    {"_EQUIV", "_IMPLIES", "_XOR_WORD", "_CARET", "_OR", "_AND", "_UNTIL", "_RELEASE", "_WEAK", "_STRONG"}
)


def _open_parens(text: str, pos: int) -> int:
    """Number of '(' left open before `pos` (quoted propositions skipped)."""
    depth = 0
    quoted = False
    i = 0
    while i < pos:
        ch = text[i]
        if quoted:
            if ch == "\\":
                i += 1
            elif ch == '"':
                quoted = False
        elif ch == '"':
            quoted = True
        elif ch == "(":
            depth += 1
        elif ch == ")":
            depth -= 1
        i += 1
    return depth


def _expected(names: Iterable[str], text: str, pos: int) -> str:
    """Readable list of what the parser would have accepted at `pos`.

    LALR default reductions make lark's expected sets too wide (a ')' outside any parenthesis),
    so the closing parenthesis and the end of the formula are decided from the text itself.
    """
    names = set(names) - {"_RPAR", "$END"}
    if names & _BINARY_TOKENS or not names:
        names.add("_RPAR" if _open_parens(text, pos) > 0 else "$END")
    parts: list[str] = []
    if names & _OPERAND_TOKENS:
        parts.append("an operand (proposition, constant, unary operator or '(')")
        names -= _OPERAND_TOKENS | {"NEXT", "EVENTUALLY", "ALWAYS"}
    if names & _BINARY_TOKENS:
        parts.append("a binary operator")
        names -= _BINARY_TOKENS
    parts.extend(sorted(_TOKEN_NAMES.get(n, n) for n in names))
    return " or ".join(parts) if parts else "something else"


def _describe_token(tok: lark.Token) -> str:
    if tok.type == "$END":
        return "end of formula"
    if tok.type in ("AP", "QAP"):
        return f"proposition {str(tok)!r}"
    return f"{str(tok)!r}"


def _describe_char(text: str, pos: int) -> str:
    ch = text[pos]
    if ch == '"':
        return "unterminated quoted proposition (or a newline inside quotes)"
    if ch.isalpha() and ch.isupper():
        return (
            f"unexpected character {ch!r}: uppercase letters are operators (X F G U R V W M); "
            "write propositions in lowercase or in double quotes"
        )
    return f"unexpected character {ch!r}"


def parse_ltl(text: str) -> Formula:
    """Parse `text` into a syntax tree; raise `LtlSyntaxError` (with position) on bad input."""
    if not isinstance(text, str):
        raise TypeError(f"parse_ltl expects a str, got {type(text).__name__}")
    if len(text) > MAX_LENGTH:
        raise LtlSyntaxError(
            f"formula too long: {len(text)} characters (the limit is {MAX_LENGTH})", MAX_LENGTH, text
        )
    if not text.strip():
        raise LtlSyntaxError("empty formula", 0, text)
    try:
        # With a transformer, LALR parsing returns the transformer's result for the start rule.
        part = cast(_Part, _lark().parse(text))
    except (_Rejected, lark.exceptions.LarkError) as exc:
        error = _syntax_error(exc, text)
    else:
        return part.formula
    # Raised outside the handler, so it carries no `__context__`: lark's exception holds the parser
    # state (local callbacks), which pickling with the context (tblib's, as Dask installs) cannot.
    raise error


def _syntax_error(exc: Exception, text: str) -> LtlSyntaxError:
    """The `LtlSyntaxError` that names the place of lark's (or a callback's) rejection."""
    if isinstance(exc, _Rejected):
        return LtlSyntaxError(exc.message, exc.position, text)
    if isinstance(exc, lark.exceptions.UnexpectedCharacters):
        return LtlSyntaxError(_describe_char(text, exc.pos_in_stream), exc.pos_in_stream, text)
    if isinstance(exc, lark.exceptions.UnexpectedEOF):
        return LtlSyntaxError(
            f"unexpected end of formula, expected {_expected(exc.expected, text, len(text))}",
            len(text),
            text,
        )
    if isinstance(exc, lark.exceptions.UnexpectedToken):
        # lark sets `token` in an untyped __init__; the older stubs beside it do not declare it.
        tok: lark.Token = exc.token  # type: ignore[attr-defined, unused-ignore]
        pos = len(text) if tok.type == "$END" else tok.start_pos
        expected = _expected(exc.expected, text, pos)
        if tok.type == "$END":
            message = f"unexpected end of formula, expected {expected}"
        else:
            message = f"unexpected {_describe_token(tok)}, expected {expected}"
        return LtlSyntaxError(message, pos, text)
    return LtlSyntaxError(f"cannot parse formula: {exc}", 0, text)
