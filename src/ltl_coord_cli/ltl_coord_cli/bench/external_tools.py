"""Debian's `spin -f` and `lbt` as reference LTL→Büchi translators for the benchmark.

Converters from our syntax trees to Spin's infix syntax (no `X`: this Spin build rejects it) and to
LBT's prefix syntax (propositions renamed `p0, p1, ...`), runners with a time limit, and counters of
states, edges and acceptance sets in their outputs. `W`, `M` and `xor`, missing in one tool or the
other, are expanded: `a W b = b R (a | b)`, `a M b = b U (a & b)`, `a xor b = !(a <-> b)`.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass

from ltl_coord_core.ltl import syntax as s

TOOLS = ("spin", "lbt")


@dataclass(frozen=True)
class ToolResult:
    """One external translation: status `ok`, `timeout`, `unsupported` or `error`."""

    status: str
    states: int | None = None
    edges: int | None = None
    acc_sets: int | None = None
    seconds: float | None = None  # wall time [s]
    detail: str = ""
    cpu_seconds: float | None = None  # process CPU time [s] (our in-process translator only)


def ensure_tools(install: bool, log) -> dict[str, str | None]:
    """Paths of spin and lbt; when missing and `install`, apt-get them first (failure is reported)."""
    found = {t: shutil.which(t) for t in TOOLS}
    missing = [t for t, p in found.items() if p is None]
    if missing and install:
        log(f"installing {' '.join(missing)} with apt-get ...")
        try:
            subprocess.run(["apt-get", "update", "-qq"], check=True, capture_output=True, timeout=600)
            subprocess.run(
                ["apt-get", "install", "-y", "-qq", *missing], check=True, capture_output=True, timeout=600
            )
        except (OSError, subprocess.SubprocessError) as exc:
            stderr = getattr(exc, "stderr", b"") or b""
            log(
                f"could not install {' '.join(missing)} ({exc}; {stderr.decode(errors='replace')[-200:]})"
                "; continuing without them"
            )
        found = {t: shutil.which(t) for t in TOOLS}
    for tool, path in found.items():
        if path is None:
            log(f"{tool} not available: its columns stay empty")
    return found


def tool_versions(paths: dict[str, str | None]) -> dict[str, str]:
    versions = {}
    for tool, path in paths.items():
        if path is None:
            continue
        try:
            out = subprocess.run(
                ["dpkg-query", "-W", "-f", "${Version}", tool], capture_output=True, text=True, timeout=10
            ).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            out = ""
        versions[tool] = out or "unknown"
    return versions


class Unsupported(Exception):
    """The formula uses something the tool cannot read (e.g. `X` for Spin, a quoted name)."""


def to_spin(f: s.Formula) -> str:
    if isinstance(f, s.TrueF):
        return "true"
    if isinstance(f, s.FalseF):
        return "false"
    if isinstance(f, s.Atom):
        if not re.fullmatch(r"[a-z][a-z0-9_]*", f.name) or f.name in ("true", "false"):
            raise Unsupported(f"proposition {f.name!r} is no Spin identifier")
        return f.name
    if isinstance(f, s.Next):
        raise Unsupported("Spin's -f does not accept X")
    if isinstance(f, s.Not):
        return f"!({to_spin(f.arg)})"
    if isinstance(f, s.Eventually):
        return f"<>({to_spin(f.arg)})"
    if isinstance(f, s.Always):
        return f"[]({to_spin(f.arg)})"
    if isinstance(f, (s.And, s.Or)):
        op = " && " if isinstance(f, s.And) else " || "
        return "(" + op.join(to_spin(a) for a in f.args) + ")"
    if not isinstance(f, s.BINARY_TYPES):
        raise Unsupported(f"unknown node {type(f).__name__}")
    left, right = to_spin(f.left), to_spin(f.right)
    if isinstance(f, s.Implies):
        return f"(({left}) -> ({right}))"
    if isinstance(f, s.Equiv):
        return f"(({left}) <-> ({right}))"
    if isinstance(f, s.Xor):
        return f"!(({left}) <-> ({right}))"
    if isinstance(f, s.Until):
        return f"(({left}) U ({right}))"
    if isinstance(f, s.Release):
        return f"(({left}) V ({right}))"
    if isinstance(f, s.WeakUntil):
        return f"(({right}) V (({left}) || ({right})))"
    if isinstance(f, s.StrongRelease):
        return f"(({right}) U (({left}) && ({right})))"
    raise Unsupported(f"unknown node {type(f).__name__}")


def to_lbt(f: s.Formula, names: dict[str, str]) -> str:
    """LBT prefix form; `names` maps each proposition to `p<i>` (filled as propositions appear)."""
    if isinstance(f, s.TrueF):
        return "t"
    if isinstance(f, s.FalseF):
        return "f"
    if isinstance(f, s.Atom):
        return names.setdefault(f.name, f"p{len(names)}")
    unary = {s.Not: "!", s.Next: "X", s.Eventually: "F", s.Always: "G"}
    if isinstance(f, s.UNARY_TYPES):
        return f"{unary[type(f)]} {to_lbt(f.arg, names)}"
    if isinstance(f, (s.And, s.Or)):
        op = "&" if isinstance(f, s.And) else "|"
        args = [to_lbt(a, names) for a in f.args]
        return f"{op} " * (len(args) - 1) + " ".join(args)
    if not isinstance(f, s.BINARY_TYPES):
        raise Unsupported(f"unknown node {type(f).__name__}")
    left, right = to_lbt(f.left, names), to_lbt(f.right, names)
    binary = {s.Implies: "i", s.Equiv: "e", s.Xor: "^", s.Until: "U", s.Release: "V"}
    if type(f) in binary:
        return f"{binary[type(f)]} {left} {right}"
    if isinstance(f, s.WeakUntil):
        return f"V {right} | {left} {right}"
    if isinstance(f, s.StrongRelease):
        return f"U {right} & {left} {right}"
    raise Unsupported(f"unknown node {type(f).__name__}")


_LABEL = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*):\s*$")


def count_never_claim(text: str) -> tuple[int, int]:
    """(states, edges) of a Spin never claim.

    A state is a run of consecutive labels (`accept_init:` followed by `T0_init:` is one state);
    edges are the `goto` options, the `assert` options (Spin's shorthand for a jump to the
    accepting sink) and the sink's implicit `skip` self-loop.
    """
    states = 0
    edges = 0
    previous_was_label = False
    for line in text.splitlines():
        if _LABEL.match(line):
            if not previous_was_label:
                states += 1
            previous_was_label = True
            continue
        previous_was_label = False
        stripped = line.strip()
        if "goto" in stripped or "assert(" in stripped or stripped == "skip":
            edges += 1
    return states, edges


def count_lbt_automaton(text: str) -> tuple[int, int, int]:
    """(states, edges, acceptance sets) of LBT's output: `n k`, then per state
    `id initial sets... -1`, its transitions `dst guard`, and `-1`."""
    lines = [ln.split() for ln in text.splitlines() if ln.strip()]
    if not lines or len(lines[0]) < 2:
        raise ValueError("no LBT header")
    states, acc = int(lines[0][0]), int(lines[0][1])
    edges = 0
    in_state = False
    for tokens in lines[1:]:
        if not in_state:
            in_state = True
            continue
        if tokens == ["-1"]:
            in_state = False
            continue
        edges += 1
    return states, edges, acc


def _run(argv: list[str], stdin: str | None, timeout: float) -> tuple[str, str, float, int]:
    with tempfile.TemporaryDirectory(prefix="ltl-bench-") as cwd:
        t0 = time.perf_counter()
        proc = subprocess.run(argv, input=stdin, capture_output=True, text=True, timeout=timeout, cwd=cwd)
        return proc.stdout, proc.stderr, time.perf_counter() - t0, proc.returncode


def run_spin(path: str, f: s.Formula, timeout: float) -> ToolResult:
    try:
        text = to_spin(f)
    except Unsupported as exc:
        return ToolResult("unsupported", detail=str(exc))
    try:
        out, err, seconds, code = _run([path, "-f", text], None, timeout)
    except subprocess.TimeoutExpired:
        return ToolResult("timeout", seconds=timeout)
    if code != 0 or "never" not in out:
        return ToolResult("error", detail=(err or out).strip()[-200:])
    states, edges = count_never_claim(out)
    return ToolResult("ok", states, edges, 1, seconds)


def run_lbt(path: str, f: s.Formula, timeout: float) -> ToolResult:
    try:
        text = to_lbt(f, {})
    except Unsupported as exc:
        return ToolResult("unsupported", detail=str(exc))
    try:
        out, err, seconds, code = _run([path], text + "\n", timeout)
    except subprocess.TimeoutExpired:
        return ToolResult("timeout", seconds=timeout)
    try:
        states, edges, acc = count_lbt_automaton(out)
    except (ValueError, IndexError):
        return ToolResult("error", detail=(err or out).strip()[-200:])
    if code != 0:
        return ToolResult("error", detail=(err or out).strip()[-200:])
    return ToolResult("ok", states, edges, acc, seconds)
