"""Parser, printer and error reporting of the LTL front end."""

from __future__ import annotations

import glob
import os
import pickle
import re
from typing import ClassVar

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ltl_coord_core.ltl.errors import LtlSyntaxError
from ltl_coord_core.ltl.parser import MAX_DEPTH, MAX_LENGTH, parse_ltl
from ltl_coord_core.ltl.syntax import (
    Always,
    And,
    Atom,
    Equiv,
    Eventually,
    FalseF,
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
    atoms,
    to_string,
)
from ltl_coord_core.package_share import package_share
from ltl_strategies import formulas

PATTERN_DIR = str(package_share("ltl_coord_cli") / "ltl-patterns")
PATTERN_FILES = sorted(glob.glob(os.path.join(PATTERN_DIR, "*.ltl")))
assert len(PATTERN_FILES) == 4, f"the literature pattern files are missing from {PATTERN_DIR}"

a, b, c, d = Atom("a"), Atom("b"), Atom("c"), Atom("d")
p, q = Atom("p"), Atom("q")
p0, p1, p2, p3 = (Atom(f"p{i}") for i in range(4))


@pytest.mark.parametrize(
    "text, tree",
    [
        # the documented precedence examples
        ("a & b U c", And((a, Until(b, c)))),
        ("<>p -> q U p", Implies(Eventually(p), Until(q, p))),
        # juxtaposed unary operators
        ("GFp0", Always(Eventually(p0))),
        ("Xp1", Next(p1)),
        ("!GFa", Not(Always(Eventually(a)))),
        ("G(GF(GFa))", Always(Always(Eventually(Always(Eventually(a)))))),
        ("X!a", Next(Not(a))),
        ("aUb", Until(a, b)),
        ("[]<>a", Always(Eventually(a))),
        ("G p0", Always(p0)),
        # levels, lowest first: <->, ->, xor, |, &, binary temporal, unary
        ("a <-> b -> c", Equiv(a, Implies(b, c))),
        ("a -> b <-> c", Equiv(Implies(a, b), c)),
        ("a -> b -> c", Implies(a, Implies(b, c))),
        ("a xor b -> c", Implies(Xor(a, b), c)),
        ("a | b xor c", Xor(Or((a, b)), c)),
        ("a xor b ^ c", Xor(Xor(a, b), c)),
        ("a & b | c", Or((And((a, b)), c))),
        ("a | b & c", Or((a, And((b, c))))),
        ("a U b & c", And((Until(a, b), c))),
        ("a U b U c", Until(a, Until(b, c))),
        ("a U b R c W d", Until(a, Release(b, WeakUntil(c, d)))),
        ("a M b V c", StrongRelease(a, Release(b, c))),
        ("!a U b", Until(Not(a), b)),
        ("Fa U Gb", Until(Eventually(a), Always(b))),
        ("X a U b", Until(Next(a), b)),
        # n-ary as written, parentheses kept
        ("a & b && c", And((a, b, c))),
        ("a || b | c", Or((a, b, c))),
        ("(a & b) & c", And((And((a, b)), c))),
        ("a & (b & c)", And((a, And((b, c))))),
        ("((a))", a),
        # spellings
        ("a => b", Implies(a, b)),
        ("a <=> b", Equiv(a, b)),
        ("true | false | 1 | 0", Or((TrueF(), FalseF(), TrueF(), FalseF()))),
        ("trueish & xor_1", And((Atom("trueish"), Atom("xor_1")))),
        (
            '"r_1" & "true" & "Door open" & "a\\"b"',
            And((Atom("r_1"), Atom("true"), Atom("Door open"), Atom('a"b'))),
        ),
        ("  a\n  U\tb  ", Until(a, b)),
    ],
)
def test_parse_gives_the_intended_tree(text, tree):
    assert parse_ltl(text) == tree


@pytest.mark.parametrize(
    "text, tree",
    [
        # Spot's readings of pattern formulas (checked by hand against spot's precedence table)
        (
            "<>p2 -> (p0 -> (!p2 U (p3 & !p2))) U p2",
            Implies(Eventually(p2), Until(Implies(p0, Until(Not(p2), And((p3, Not(p2))))), p2)),
        ),
        (
            "(GFp1 & GFp0) -> GFp2",
            Implies(And((Always(Eventually(p1)), Always(Eventually(p0)))), Always(Eventually(p2))),
        ),
        (
            "[] (p3 & X<> p4 -> X(<>(p4 & <> p0)))",
            Always(
                Implies(
                    And((p3, Next(Eventually(Atom("p4"))))),
                    Next(Eventually(And((Atom("p4"), Eventually(p0))))),
                )
            ),
        ),
        (
            "!(!(p0 | p1) U p2) & G(p3 -> !(!(p0 | p1) U p2))",
            And((Not(Until(Not(Or((p0, p1))), p2)), Always(Implies(p3, Not(Until(Not(Or((p0, p1))), p2)))))),
        ),
        ("(Xp0 U Xp1) | !X(p0 U p1)", Or((Until(Next(p0), Next(p1)), Not(Next(Until(p0, p1)))))),
        (
            "(G(p1 | X(G p0))) & (G (p2 | X(G !p0)))",
            And((Always(Or((p1, Next(Always(p0))))), Always(Or((p2, Next(Always(Not(p0)))))))),
        ),
    ],
)
def test_pattern_formulas_read_as_spot_does(text, tree):
    assert parse_ltl(text) == tree


def _pattern_lines():
    for path in PATTERN_FILES:
        with open(path) as fh:
            for lineno, line in enumerate(fh, 1):
                if line.strip():
                    yield os.path.basename(path), lineno, line.strip()


def test_every_pattern_formula_parses_and_round_trips():
    lines = list(_pattern_lines())
    assert len(lines) == 114
    for name, lineno, text in lines:
        f = parse_ltl(text)
        assert parse_ltl(to_string(f)) == f, f"{name}:{lineno}"
        assert atoms(f) and all(x.startswith("p") for x in atoms(f)), f"{name}:{lineno}"


@settings(max_examples=300, deadline=None)
@given(formulas(names=("a", "b_2", "true", "Door", 'q"x', "x y")))
def test_to_string_round_trips(f):
    text = to_string(f)
    assert parse_ltl(text) == f


@settings(max_examples=100, deadline=None)
@given(formulas())
def test_formulas_are_hashable_values(f):
    copy = pickle.loads(pickle.dumps(f))
    assert copy == f and hash(copy) == hash(f)
    assert {f: 1}[copy] == 1


def test_printer_parenthesises_nested_nary_and_binary_operands():
    assert to_string(And((And((a, b)), c))) == "(a & b) & c"
    assert to_string(Implies(Implies(a, b), c)) == "(a -> b) -> c"
    assert to_string(Always(Eventually(Or((a, b))))) == "GF(a | b)"
    assert to_string(Atom("true")) == '"true"'


def test_atoms_collects_proposition_names():
    assert atoms(parse_ltl('G(a -> F"r 1") & b U true')) == frozenset({"a", "r 1", "b"})
    assert atoms(parse_ltl("true")) == frozenset()


def test_and_or_need_two_arguments():
    with pytest.raises(ValueError):
        And((a,))
    assert And([a, b]).args == (a, b)


def _error(text: str) -> LtlSyntaxError:
    with pytest.raises(LtlSyntaxError) as info:
        parse_ltl(text)
    return info.value


@pytest.mark.parametrize(
    "text, position, words",
    [
        ("", 0, "empty formula"),
        ("   ", 0, "empty formula"),
        ("a &", 3, "end of formula"),
        ("a b", 2, "'b'"),
        ("(a", 2, "')'"),
        ("a)", 1, "')'"),
        ("a & & b", 4, "'&'"),
        ("G(p0 -> Ap1)", 8, "uppercase"),
        ('a U "r1', 4, "unterminated"),
        ('F ""', 2, "empty quoted"),
        ("a # b", 2, "'#'"),
        ("10", 1, "'0'"),
    ],
)
def test_errors_carry_the_position(text, position, words):
    err = _error(text)
    assert err.position == position
    assert words in err.message
    assert err.text == text


def test_error_message_shows_caret_under_the_column():
    err = _error("G(a -> ) & b")
    lines = str(err).splitlines()
    assert "column 8" in lines[0]
    assert lines[1] == "  G(a -> ) & b"
    assert lines[2] == "  " + " " * 7 + "^"
    assert err.column == 8


def test_error_in_a_multiline_text_names_the_line():
    err = _error("a &\n(b | )")
    assert (err.line, err.column) == (2, 6)
    assert "line 2, column 6" in str(err)
    assert str(err).splitlines()[1:] == ["  (b | )", "       ^"]


def test_long_formula_error_shows_a_window_around_the_caret():
    text = "a & " * 100 + "& b"
    err = _error(text)
    shown, caret = str(err).splitlines()[1:]
    assert len(shown) < 100
    assert shown[caret.index("^")] == "&"


def test_size_limits_are_stated():
    err = _error("a | " * (MAX_LENGTH // 4) + "b")
    assert str(MAX_LENGTH) in err.message
    err = _error("X" * (MAX_DEPTH + 5) + "a")
    assert str(MAX_DEPTH) in err.message
    deep_until = " U ".join(["a"] * (MAX_DEPTH + 1))
    assert str(MAX_DEPTH) in _error(deep_until).message
    assert parse_ltl("X" * (MAX_DEPTH - 1) + "a") is not None
    assert parse_ltl("(" * 500 + "a" + ")" * 500) == a


def test_error_is_a_value_error_and_pickles():
    err = _error("a &")
    assert isinstance(err, ValueError)
    again = pickle.loads(pickle.dumps(err))
    assert (again.position, again.text, str(again)) == (err.position, err.text, str(err))


@pytest.mark.parametrize("text", ["a &", "a b", "a $ b", "X " * 300 + "a", 'a & ""'])
def test_error_pickles_with_its_context_and_traceback_as_dask_sends_it(text):
    """Dask pickles a task's exception with its traceback, cause and context (tblib's reducers,
    installed for every exception class defined when `distributed` is imported): a campaign worker
    hands a scenario's syntax error back so. lark's own exception holds the parser's local
    callbacks, so the error must not keep it as its context."""
    from tblib import pickling_support

    err = _error(text)
    pickling_support.install(err)
    again = pickle.loads(pickle.dumps(err))
    assert (again.position, again.text, str(again)) == (err.position, err.text, str(err))
    assert err.__context__ is None and err.__cause__ is None


@given(st.text(alphabet='ab!&|()UXFG<->[] "', max_size=20))
@settings(max_examples=300, deadline=None)
def test_parser_never_raises_anything_but_syntax_errors(text):
    try:
        parse_ltl(text)
    except LtlSyntaxError as err:
        assert 0 <= err.position <= len(text)


class _Reference:
    """A hand-written precedence-climbing reader of the documented syntax, independent of the lark
    grammar: the oracle for "every formula parses to the intended tree"."""

    TOKEN = re.compile(
        r'\s+|<->|<=>|->|=>|&&|\|\||\[\]|<>|[&|!()^]|"(?:[^"\\\n]|\\.)*"|[a-z_][a-z0-9_]*|[A-Z]|[01]'
    )
    LEVELS: ClassVar = [  # lowest first: (operators, associativity, node)
        ({"<->", "<=>"}, "right", Equiv),
        ({"->", "=>"}, "right", Implies),
        ({"xor", "^"}, "left", Xor),
        ({"|", "||"}, "nary", Or),
        ({"&", "&&"}, "nary", And),
        ({"U", "R", "V", "W", "M"}, "right", None),
    ]
    TEMPORAL: ClassVar = {"U": Until, "R": Release, "V": Release, "W": WeakUntil, "M": StrongRelease}
    UNARY: ClassVar = {"!": Not, "X": Next, "F": Eventually, "<>": Eventually, "G": Always, "[]": Always}

    def __init__(self, text):
        self.toks, i = [], 0
        while i < len(text):
            m = self.TOKEN.match(text, i)
            if not m:
                raise SyntaxError(i)
            if not m.group().isspace():
                self.toks.append(m.group())
            i = m.end()
        self.k = 0

    def peek(self):
        return self.toks[self.k] if self.k < len(self.toks) else None

    def take(self):
        tok = self.peek()
        if tok is None:
            raise SyntaxError("end")
        self.k += 1
        return tok

    def parse(self):
        f = self.level(0)
        if self.peek() is not None:
            raise SyntaxError(self.peek())
        return f

    def level(self, n):
        if n == len(self.LEVELS):
            return self.unary()
        ops, assoc, node = self.LEVELS[n]
        left = self.level(n + 1)
        if assoc == "nary":
            args = [left]
            while self.peek() in ops:
                self.take()
                args.append(self.level(n + 1))
            return node(tuple(args)) if len(args) > 1 else left
        if assoc == "left":
            while self.peek() in ops:
                self.take()
                left = node(left, self.level(n + 1))
            return left
        if self.peek() in ops:
            op = self.take()
            cls = node or self.TEMPORAL[op]
            return cls(left, self.level(n))
        return left

    def unary(self):
        tok = self.take()
        if tok in self.UNARY:
            return self.UNARY[tok](self.unary())
        if tok == "(":
            f = self.level(0)
            if self.take() != ")":
                raise SyntaxError(")")
            return f
        if tok in ("true", "1"):
            return TrueF()
        if tok in ("false", "0"):
            return FalseF()
        if tok.startswith('"') and len(tok) > 2:
            return Atom(re.sub(r"\\(.)", r"\1", tok[1:-1]))
        if re.fullmatch(r"[a-z_][a-z0-9_]*", tok) and tok != "xor":
            return Atom(tok)
        raise SyntaxError(tok)


def _reference(text):
    try:
        return _Reference(text).parse()
    except SyntaxError:
        return None


def _ours_or_none(text):
    try:
        return parse_ltl(text)
    except LtlSyntaxError:
        return None


def test_every_pattern_formula_gives_the_reference_tree():
    for name, lineno, text in _pattern_lines():
        assert parse_ltl(text) == _reference(text), f"{name}:{lineno}: {text}"


TOKENS = [
    "a",
    "b",
    "c",
    "!",
    "X",
    "F",
    "G",
    "[]",
    "<>",
    "U",
    "R",
    "V",
    "W",
    "M",
    "&",
    "&&",
    "|",
    "||",
    "->",
    "=>",
    "<->",
    "<=>",
    "xor",
    "^",
    "(",
    "(",
    ")",
    ")",
    "true",
    "0",
    '"q r"',
]


@settings(max_examples=1500, deadline=None)
@given(st.lists(st.sampled_from(TOKENS), min_size=1, max_size=14))
def test_random_token_strings_agree_with_the_reference_reader(tokens):
    text = " ".join(tokens)
    assert _ours_or_none(text) == _reference(text)


@settings(max_examples=300, deadline=None)
@given(
    st.lists(
        st.sampled_from(["a", "b", "!", "X", "F", "G", "U", "W", "&", "|", "(", ")"]), min_size=1, max_size=12
    )
)
def test_unspaced_token_strings_agree_with_the_reference_reader(tokens):
    text = "".join(tokens)
    assert _ours_or_none(text) == _reference(text)


CACHED_CASES = [
    "G F (r1 & X (g1 & X (m1 & X b1)))",
    'a U (b R !c) -> X "q 1" <-> F G d',
    "(a W b) M (c ^ d) xor true | 0",
    "a & & b",  # rejected: the same error either way
    "G (",
]


def _parse_or_error(parser, text):
    try:
        return parser.parse(text).formula
    except Exception as exc:  # the parser's own rejection, compared by type and text
        return (type(exc).__name__, str(exc))


def test_parser_tables_from_the_cache_parse_as_the_analysed_grammar(tmp_path):
    """A parser loaded from `write_parser_cache`'s file gives the same trees and the same
    rejections as one built from the grammar (lark's analysis done afresh)."""
    from ltl_coord_core.ltl import parser as ltl_parser

    grammar = ltl_parser._grammar()
    target = ltl_parser.write_parser_cache(tmp_path / "grammar.cache")
    assert target.is_file() and not list(tmp_path.glob("*.tmp"))
    fresh = ltl_parser._build_lark(grammar, None)
    cached = ltl_parser._build_lark(grammar, target)
    for text in CACHED_CASES:
        assert _parse_or_error(cached, text) == _parse_or_error(fresh, text)
    assert parse_ltl(CACHED_CASES[0]) == _parse_or_error(fresh, CACHED_CASES[0])


def test_parser_cache_is_named_by_the_grammar():
    from ltl_coord_core.ltl import parser as ltl_parser

    grammar = ltl_parser._grammar()
    assert ltl_parser.parser_cache_file(grammar) == ltl_parser.parser_cache_file()
    assert ltl_parser.parser_cache_file(grammar + "\n// changed\n") != ltl_parser.parser_cache_file()
