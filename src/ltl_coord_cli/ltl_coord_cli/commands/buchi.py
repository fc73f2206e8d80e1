"""`ltl-coord buchi`: translate LTL formulas into transition-based generalized Büchi automata.

    ltl-coord buchi 'FORMULA' [--format hoa|dot|json|text] [--stats]
    ltl-coord buchi --from-file F [--format ...] [--stats]

Output formats: `hoa` (HOA v1, the default; a stream of documents each ending with `--END--`),
`dot` (Graphviz), `json` (one object; with --from-file one compact object per line) and `text`.
`--stats` prints one line per formula (states, edges, acceptance sets, translation time) instead
of the automaton; with an explicit `--format` the automaton goes to stdout and the statistics to
stderr. In `--from-file` mode every line is one formula; blank lines and lines starting with `#`
are skipped; all lines are parsed before anything is translated, and any bad line is reported as
`FILE:LINE:COLUMN: message` with exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ltl_coord_cli.commands.budget_args import add_budget_arguments, budget_from_args
from ltl_coord_cli.errors import CliError

if TYPE_CHECKING:
    from ltl_coord_core.ltl.syntax import Formula

MAX_FORMULA_FILE_BYTES = 1 << 20  # [bytes] largest --from-file read

FORMATS = ("hoa", "dot", "json", "text")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "buchi",
        help="translate an LTL formula into a (transition-based generalized) Büchi automaton",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("formula", nargs="?", help="the LTL formula (Spot / ltl2ba syntax), quoted")
    p.add_argument("--format", choices=FORMATS, default=None, help="output format (default: hoa)")
    p.add_argument(
        "--stats",
        action="store_true",
        help="print states, edges, acceptance sets and translation time per formula",
    )
    p.add_argument(
        "--from-file",
        metavar="F",
        help="translate every line of F (one formula per line; '#' comments, blank lines skipped)",
    )
    add_budget_arguments(p)
    p.set_defaults(func=run)


@dataclass(frozen=True)
class Job:
    """One formula to translate: its text, its parsed tree and where it came from."""

    text: str
    formula: Formula
    origin: str


def _parse_jobs(args: argparse.Namespace) -> list[Job]:
    from ltl_coord_core.ltl.errors import LtlSyntaxError
    from ltl_coord_core.ltl.parser import parse_ltl

    if args.from_file is not None and args.formula is not None:
        raise CliError("give either a FORMULA or --from-file F, not both")
    if args.from_file is None:
        if args.formula is None:
            raise CliError("missing FORMULA (or --from-file F)")
        try:
            return [Job(args.formula.strip(), parse_ltl(args.formula), "argument")]
        except LtlSyntaxError as exc:
            raise CliError(f"bad formula: {exc}") from None
    from ltl_coord_core.textfile import InputFileError, read_input_text

    try:
        lines = read_input_text(args.from_file, MAX_FORMULA_FILE_BYTES).splitlines()
    except InputFileError as exc:
        raise CliError(f"cannot read {exc.path}: {exc.reason}") from None
    jobs: list[Job] = []
    problems: list[str] = []
    for lineno, line in enumerate(lines, 1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        try:
            jobs.append(Job(stripped, parse_ltl(line), f"{args.from_file}:{lineno}"))
        except LtlSyntaxError as exc:
            detail = str(exc).split("\n", 1)[1] if "\n" in str(exc) else ""
            problems.append(f"{args.from_file}:{lineno}:{exc.column}: {exc.message}\n{detail}")
    if problems:
        raise CliError(f"{len(problems)} bad line(s) in {args.from_file}:\n" + "\n".join(problems))
    if not jobs:
        raise CliError(f"{args.from_file} holds no formula")
    return jobs


def _render(fmt: str, automaton, name: str, batch: bool) -> str:
    if fmt == "hoa":
        from ltl_coord_core.ltl.hoa import to_hoa

        return to_hoa(automaton, name)
    if fmt == "dot":
        from ltl_coord_core.ltl.dot import to_dot

        return to_dot(automaton, name)
    if fmt == "json":
        from ltl_coord_core.ltl.json_format import to_json, to_json_dict

        if batch:
            return json.dumps(to_json_dict(automaton, name), separators=(",", ":")) + "\n"
        return to_json(automaton, name)
    from ltl_coord_core.ltl.text_format import to_text

    return to_text(automaton, name)


def stats_line(name: str, automaton, seconds: float) -> str:
    """`states N, edges E, acceptance sets K, time T ms: FORMULA`."""
    return (
        f"states {automaton.num_states}, edges {len(automaton.edges)}, "
        f"acceptance sets {automaton.num_acc}, time {seconds * 1e3:.2f} ms: {name}"
    )


def run(args: argparse.Namespace) -> int:
    budget = budget_from_args(args)
    jobs = _parse_jobs(args)
    try:
        from ltl_coord_core.ltl.translate import translate
    except ImportError as exc:
        raise CliError(f"the LTL translator is not available: {exc}") from None
    batch = args.from_file is not None
    fmt = args.format or "hoa"
    show_automaton = args.format is not None or not args.stats
    for job in jobs:
        t0 = time.perf_counter()
        try:
            automaton = translate(job.formula, budget)
        except (ValueError, RecursionError) as exc:
            raise CliError(f"{job.origin}: cannot translate {job.text!r}: {exc}") from None
        seconds = time.perf_counter() - t0
        if show_automaton:
            sys.stdout.write(_render(fmt, automaton, job.text, batch))
        if args.stats:
            stream = sys.stderr if show_automaton else sys.stdout
            print(stats_line(job.text, automaton, seconds), file=stream)
        sys.stdout.flush()
    return 0
