"""Fuzz of the LTL parser with bad input: random byte/unicode strings and mutated valid
formulas from the pattern files (share/ltl_coord_cli/ltl-patterns/). `parse_ltl` either returns a formula that prints and
reads back to the same tree, or raises `LtlSyntaxError` with a position inside the text and a
renderable message: never another exception, never a hang (hypothesis per-example deadline).

The default test draws about 1000 examples; the `slow` one at least 10^4.
"""

from __future__ import annotations

from datetime import timedelta

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ltl_coord_core.ltl.errors import LtlSyntaxError
from ltl_coord_core.ltl.parser import MAX_DEPTH, MAX_LENGTH, parse_ltl
from ltl_coord_core.ltl.syntax import to_string
from ltl_coord_core.package_share import package_share

PATTERNS = tuple(
    line.strip()
    for path in sorted((package_share("ltl_coord_cli") / "ltl-patterns").glob("*.ltl"))
    for line in path.read_text(encoding="utf-8").splitlines()
    if line.strip() and not line.lstrip().startswith("#")
)

# Pieces that stress the lexer and the grammar: every operator spelling, brackets, quotes and
# escapes, keywords, digits, uppercase non-operators, whitespace and control characters, non-ASCII.
TOKENS = (
    "!",
    "X",
    "F",
    "G",
    "U",
    "R",
    "V",
    "W",
    "M",
    "[]",
    "<>",
    "&",
    "&&",
    "|",
    "||",
    "->",
    "=>",
    "<->",
    "<=>",
    "^",
    "xor",
    "true",
    "false",
    "1",
    "0",
    "(",
    ")",
    "[",
    "]",
    "<",
    ">",
    "-",
    "=",
    '"',
    '\\"',
    "\\\\",
    "\\",
    '""',
    "p0",
    "a_b",
    "_",
    "A",
    "Y",
    "Door",
    "9x",
    " ",
    "\t",
    "\n",
    "\r",
    "\x00",
    "\x7f",
    "\u00e9",
    "\u2192",
    "\u25a1",
    "\U0001f600",
    "\ud800",
    "\ufeff",
)


@st.composite
def mutated(draw) -> str:
    """A valid pattern formula edited 1-6 times (delete, insert, duplicate, swap, truncate, nest)."""
    text = draw(st.sampled_from(PATTERNS))
    for _ in range(draw(st.integers(1, 6))):
        n = len(text)
        i = draw(st.integers(0, n))
        j = draw(st.integers(i, n))
        op = draw(
            st.sampled_from(
                ("delete", "insert", "replace", "duplicate", "swap", "truncate", "nest", "random")
            )
        )
        if op == "delete":
            text = text[:i] + text[j:]
        elif op == "insert":
            text = text[:i] + draw(st.sampled_from(TOKENS)) + text[i:]
        elif op == "replace":
            text = text[:i] + draw(st.sampled_from(TOKENS)) + text[j:]
        elif op == "duplicate":
            text = text[:j] + text[i:j] + text[j:]
        elif op == "swap":
            text = text[i:j] + text[:i] + text[j:]
        elif op == "truncate":
            text = text[:i]
        elif op == "nest":
            # depth around the parser's limit: k prefix operators or k parentheses
            k = draw(st.integers(MAX_DEPTH - 5, MAX_DEPTH + 5) | st.integers(0, 3 * MAX_DEPTH))
            if draw(st.booleans()):
                text = draw(st.sampled_from(("!", "X ", "G", "F", "[]", "<>"))) * k + "(" + text + ")"
            else:
                text = "(" * k + text + ")" * draw(st.sampled_from((k, max(0, k - 1), k + 1)))
        else:
            text = text[:i] + draw(st.text(max_size=8)) + text[j:]
    return text


def _decoded(raw: bytes) -> st.SearchStrategy[str]:
    return st.sampled_from(
        (
            raw.decode("latin-1"),
            raw.decode("utf-8", errors="replace"),
            raw.decode("utf-8", errors="surrogateescape"),
        )
    )


RANDOM_BYTES = st.binary(max_size=200).flatmap(_decoded)
RANDOM_UNICODE = st.text(alphabet=st.characters(blacklist_categories=()), max_size=200)  # surrogates too
TOKEN_SOUP = st.lists(st.sampled_from(TOKENS), max_size=40).map("".join)
LONG = st.tuples(st.sampled_from(PATTERNS), st.integers(MAX_LENGTH // 40, MAX_LENGTH // 10 + 2)).map(
    lambda pk: " & ".join([f"({pk[0]})"] * pk[1])
)  # straddles MAX_LENGTH
INPUTS = RANDOM_BYTES | RANDOM_UNICODE | TOKEN_SOUP | mutated() | LONG


def check_parse(text: str) -> None:
    """The fuzz property: a formula that round-trips, or an LtlSyntaxError inside the text."""
    try:
        formula = parse_ltl(text)
    except LtlSyntaxError as err:
        assert 0 <= err.position <= len(text)
        assert err.text == text
        assert isinstance(str(err), str) and err.message in str(err)
        return
    assert parse_ltl(to_string(formula)) == formula


_COMMON = dict(
    deadline=timedelta(seconds=2),
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
)


def test_patterns_themselves_parse():
    assert len(PATTERNS) >= 100
    for text in PATTERNS:
        check_parse(text)
        parse_ltl(text)  # valid inputs stay valid: no error at all


@settings(max_examples=1000, **_COMMON)
@given(INPUTS)
def test_fuzz_parser_raises_only_ltl_syntax_error(text):
    check_parse(text)


_SLOW_COUNT = [0]


@pytest.mark.slow
@settings(max_examples=12_000, **_COMMON)
@given(INPUTS)
def test_fuzz_parser_long_run(text):
    _SLOW_COUNT[0] += 1
    check_parse(text)


@pytest.mark.slow
def test_fuzz_long_run_drew_at_least_ten_thousand():
    """Runs after the long fuzz (file order): it must have tried >= 10^4 examples."""
    print(f"long fuzz: {_SLOW_COUNT[0]} examples")
    assert _SLOW_COUNT[0] >= 10_000
