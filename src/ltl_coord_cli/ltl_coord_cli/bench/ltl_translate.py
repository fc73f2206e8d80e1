"""Section `translate` of `bench ltl`: our LTL→TGBA translator beside `spin -f` and `lbt`.

Families: `GF p1 & ... & GF pn` (n = 1..12), `F p1 & ... & F pn` (n = 1..10), every formula of the
pattern files and its negation. Per formula: states, edges, acceptance sets and time of each
translator, all measured in this run, each run under the time limit. Spin gets only X-free formulas.
Checked against the translator's targets: GF family < 0.5 s with at most n+1 states; patterns and negations
< 2 s in total; our state count no larger than Spin's on at least 95% of the X-free formulas.
"""

from __future__ import annotations

import argparse
import glob
import os
import time
from pathlib import Path

from ltl_coord_cli.bench.external_tools import (
    ToolResult,
    ensure_tools,
    run_lbt,
    run_spin,
    tool_versions,
)
from ltl_coord_cli.bench.measure import TimeLimitExceeded, table, time_limit
from ltl_coord_cli.errors import CliError
from ltl_coord_core.ltl import syntax as s
from ltl_coord_core.ltl.parser import parse_ltl
from ltl_coord_core.package_share import package_share

TITLE = "LTL -> Büchi translation (ours = TGBA, spin = state-based BA, lbt = state-based GBA)"
# The literature formulas (Spot genltl pattern sets) ship with the tests.
DEFAULT_PATTERNS = package_share("ltl_coord_cli") / "ltl-patterns"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--patterns",
        metavar="DIR",
        default=None,
        help=f"directory of *.ltl pattern files (default {DEFAULT_PATTERNS})",
    )


def gf_conjunction(n: int) -> str:
    return " & ".join(f"GFp{i}" for i in range(1, n + 1))


def f_conjunction(n: int) -> str:
    return " & ".join(f"Fp{i}" for i in range(1, n + 1))


def pattern_formulas(directory: Path) -> list[tuple[str, str]]:
    """(label `file:line`, text) of every formula in the directory's *.ltl files."""
    out = []
    for path in sorted(glob.glob(os.path.join(directory, "*.ltl"))):
        with open(path) as fh:
            for lineno, line in enumerate(fh, 1):
                if line.strip() and not line.lstrip().startswith("#"):
                    out.append((f"{os.path.basename(path)}:{lineno}", line.strip()))
    return out


def _ours(f: s.Formula, timeout: float) -> ToolResult:
    from ltl_coord_core.ltl.translate import translate

    t0 = time.perf_counter()
    c0 = time.process_time()
    try:
        with time_limit(timeout):
            automaton = translate(f)
    except TimeLimitExceeded:
        return ToolResult("timeout", seconds=timeout)
    except (ValueError, RecursionError) as exc:
        return ToolResult("error", detail=str(exc)[:200])
    seconds = time.perf_counter() - t0
    cpu = time.process_time() - c0
    return ToolResult(
        "ok", automaton.num_states, len(automaton.edges), automaton.num_acc, seconds, cpu_seconds=cpu
    )


def _has_next(f: s.Formula) -> bool:
    stack = [f]
    while stack:
        node = stack.pop()
        if isinstance(node, s.Next):
            return True
        stack.extend(s.children(node))
    return False


def _cell(r: ToolResult | None) -> list[object]:
    if r is None:
        return ["", "", "", ""]
    if r.status != "ok":
        return [{"timeout": "t/o", "unsupported": "-", "error": "err"}[r.status], "", "", ""]
    return [r.states, r.edges, r.acc_sets, "" if r.seconds is None else f"{r.seconds * 1e3:.1f}"]


def _row_record(
    family: str, label: str, text: str, results: dict[str, ToolResult | None]
) -> dict[str, object]:
    rec: dict[str, object] = {"family": family, "label": label, "formula": text}
    for tool, r in results.items():
        rec[tool] = (
            None
            if r is None
            else {
                "status": r.status,
                "states": r.states,
                "edges": r.edges,
                "acc_sets": r.acc_sets,
                "time_ms": None if r.seconds is None else round(r.seconds * 1e3, 3),
                "cpu_ms": None if r.cpu_seconds is None else round(r.cpu_seconds * 1e3, 3),
                **({"detail": r.detail} if r.detail else {}),
            }
        )
    return rec


def run(ctx) -> dict:
    directory = Path(ctx.args.patterns) if ctx.args.patterns else DEFAULT_PATTERNS
    patterns = pattern_formulas(directory)
    if not patterns:
        ctx.log(f"no pattern files in {directory}: the pattern family is skipped")
    tools = ensure_tools(ctx.install, ctx.log)
    gf_max, f_max = (6, 5) if ctx.quick else (12, 10)
    if ctx.quick:
        patterns = patterns[::6]
    families: list[tuple[str, list[tuple[str, str]]]] = [
        ("GF-conjunction", [(f"n={n}", gf_conjunction(n)) for n in range(1, gf_max + 1)]),
        ("F-conjunction", [(f"n={n}", f_conjunction(n)) for n in range(1, f_max + 1)]),
        ("patterns", patterns),
        ("negated patterns", [(label, f"!({text})") for label, text in patterns]),
    ]
    rows: list[dict] = []
    headers = [
        "formula",
        "ours st",
        "ed",
        "acc",
        "ms",
        "spin st",
        "ed",
        "acc",
        "ms",
        "lbt st",
        "ed",
        "acc",
        "ms",
    ]
    for family, items in families:
        if not items:
            continue
        ctx.log(f"{family}: {len(items)} formulas")
        lines = []
        for label, text in items:
            try:
                f = parse_ltl(text)
            except ValueError as exc:
                raise CliError(f"{family} {label}: {exc}") from None
            results: dict[str, ToolResult | None] = {"ours": _ours(f, ctx.timeout)}
            results["spin"] = (
                run_spin(tools["spin"], f, ctx.timeout) if tools["spin"] and not _has_next(f) else None
            )
            results["lbt"] = run_lbt(tools["lbt"], f, ctx.timeout) if tools["lbt"] else None
            rows.append(_row_record(family, label, text, results))
            shown = text if len(text) <= 44 else text[:41] + "..."
            lines.append(
                [
                    f"{label} {shown}"
                    if family != "GF-conjunction" and family != "F-conjunction"
                    else f"{label}"
                ]
                + _cell(results["ours"])
                + _cell(results["spin"])
                + _cell(results["lbt"])
            )
        ctx.out(f"-- {family} --")
        ctx.out(table(headers, lines))
    summary = _summary(rows, gf_max)
    ctx.out("-- summary --")
    for key, value in summary.items():
        ctx.out(f"{key}: {value}")
    return {
        "tools": {t: p for t, p in tools.items()},
        "tool_versions": tool_versions(tools),
        "patterns_dir": str(directory),
        "rows": rows,
        "summary": summary,
    }


def _ok(rec: dict, tool: str) -> bool:
    return rec.get(tool) is not None and rec[tool]["status"] == "ok"


def _summary(rows: list[dict], gf_max: int) -> dict:
    out: dict = {}
    gf = [r for r in rows if r["family"] == "GF-conjunction"]
    if gf:
        ok = [r for r in gf if _ok(r, "ours")]
        out["GF-conjunction max time ours [ms]"] = (
            round(max(r["ours"]["time_ms"] for r in ok), 2) if ok else None
        )
        # On a shared machine wall time includes other jobs' load; CPU time is this process's own.
        out["GF-conjunction max CPU time ours [ms]"] = (
            round(max(r["ours"]["cpu_ms"] for r in ok), 2) if ok else None
        )
        out["GF-conjunction states ours (n=1..)"] = [
            r["ours"]["states"] if _ok(r, "ours") else r["ours"]["status"] for r in gf
        ]
        out["GF-conjunction target met (< 500 ms, <= n+1 states)"] = len(ok) == len(gf) and all(
            r["ours"]["time_ms"] < 500 and r["ours"]["states"] <= n + 1 for n, r in enumerate(gf, 1)
        )
        for tool in ("spin", "lbt"):
            if any(r.get(tool) for r in gf):
                out[f"GF-conjunction {tool} states/status (n=1..)"] = [
                    r[tool]["states"] if _ok(r, tool) else r[tool]["status"] for r in gf
                ]
    pats = [r for r in rows if r["family"] in ("patterns", "negated patterns")]
    if pats:
        ok = [r for r in pats if _ok(r, "ours")]
        total = sum(r["ours"]["time_ms"] for r in ok)
        out["patterns+negations formulas"] = len(pats)
        out["patterns+negations ours failed"] = len(pats) - len(ok)
        out["patterns+negations total time ours [ms]"] = round(total, 1)
        out["patterns+negations total CPU time ours [ms]"] = round(sum(r["ours"]["cpu_ms"] for r in ok), 1)
        out["patterns+negations target met (< 2000 ms total)"] = len(ok) == len(pats) and total < 2000
        for tool in ("spin", "lbt"):
            timed = [r for r in pats if _ok(r, tool)]
            if timed:
                out[f"patterns+negations total time {tool} [ms]"] = round(
                    sum(r[tool]["time_ms"] for r in timed), 1
                )
    compared = [r for r in rows if _ok(r, "ours") and _ok(r, "spin")]
    if compared:
        not_larger = [r for r in compared if r["ours"]["states"] <= r["spin"]["states"]]
        share = len(not_larger) / len(compared)
        out["X-free formulas compared with spin"] = len(compared)
        out["ours states <= spin states"] = f"{len(not_larger)}/{len(compared)} ({share:.1%})"
        out["size target met (>= 95%)"] = share >= 0.95
        out["ours larger than spin"] = [
            f"{r['label']} {r['formula']}: {r['ours']['states']} vs {r['spin']['states']}"
            for r in compared
            if r["ours"]["states"] > r["spin"]["states"]
        ]
        out["ours edges <= spin edges"] = (
            f"{sum(r['ours']['edges'] <= r['spin']['edges'] for r in compared)}/{len(compared)}"
        )
    spin_rows = [r for r in rows if r.get("spin")]
    if spin_rows:
        out["spin timeouts"] = sum(r["spin"]["status"] == "timeout" for r in spin_rows)
    lbt_cmp = [r for r in rows if _ok(r, "ours") and _ok(r, "lbt")]
    if lbt_cmp:
        out["ours states <= lbt states"] = (
            f"{sum(r['ours']['states'] <= r['lbt']['states'] for r in lbt_cmp)}/{len(lbt_cmp)}"
        )
    return out
