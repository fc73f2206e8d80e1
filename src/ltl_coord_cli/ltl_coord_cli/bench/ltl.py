"""`ltl-coord bench ltl`: the LTL layer's benchmark, in sections.

Sections run in the order of `SECTIONS`; each is a module `ltl_coord_cli.bench.ltl_<name>` defining
`TITLE`, optionally `add_arguments(parser)` for its own options, and `run(ctx: BenchContext) -> dict`
which prints its table(s) through `ctx.log`/`ctx.out` and returns a JSON-able record. Add a section
(e.g. plan time vs number of points) by writing its module and naming it in `SECTIONS`.

    ltl-coord bench ltl [--section NAME ...] [--quick] [--timeout S] [--out FILE] [--no-install]
"""

from __future__ import annotations

import argparse
import datetime
import importlib
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

from ltl_coord_cli.bench.measure import machine
from ltl_coord_cli.errors import CliError

HELP = "LTL→Büchi translation figures beside spin and lbt (and further LTL sections)"
SECTIONS = ("translate", "plan")


@dataclass
class BenchContext:
    """What every section sees: the parsed options and the output streams."""

    args: argparse.Namespace
    quick: bool
    timeout: float
    install: bool
    records: dict = field(default_factory=dict)

    def out(self, text: str = "") -> None:
        """Table text (stdout)."""
        print(text, flush=True)

    def log(self, text: str) -> None:
        """Progress and notes (stderr)."""
        print(f"[bench ltl] {text}", file=sys.stderr, flush=True)


def _section(name: str):
    return importlib.import_module(f"ltl_coord_cli.bench.ltl_{name}")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--section",
        action="append",
        choices=SECTIONS,
        metavar="NAME",
        help=f"run only this section (repeatable; default all: {', '.join(SECTIONS)})",
    )
    p.add_argument("--quick", action="store_true", help="smaller families and a pattern sample")
    p.add_argument(
        "--timeout",
        type=float,
        default=None,
        metavar="S",
        help="time limit per translation and tool run [s] (default 5, with --quick 2)",
    )
    p.add_argument("--out", metavar="FILE", help="also write all figures as JSON to FILE")
    p.add_argument(
        "--no-install", action="store_true", help="do not apt-get missing reference tools (spin, lbt)"
    )
    for name in SECTIONS:
        module = _section(name)
        if hasattr(module, "add_arguments"):
            module.add_arguments(p)


def run(args: argparse.Namespace) -> int:
    timeout = args.timeout if args.timeout is not None else (2.0 if args.quick else 5.0)
    if timeout <= 0:
        raise CliError(f"--timeout must be positive, got {timeout}")
    ctx = BenchContext(args=args, quick=args.quick, timeout=timeout, install=not args.no_install)
    record = {
        "kind": "ltl",
        "started": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "quick": args.quick,
        "timeout_s": timeout,
        "machine": machine(),
        "sections": {},
    }
    for name in args.section or SECTIONS:
        module = _section(name)
        ctx.out(f"== {module.TITLE} ==")
        record["sections"][name] = module.run(ctx)
        ctx.out()
    if args.out:
        try:
            Path(args.out).write_text(json.dumps(record, indent=2) + "\n")
        except OSError as exc:
            raise CliError(f"cannot write {args.out}: {exc.strerror}") from None
        ctx.log(f"wrote {args.out}")
    return 0
