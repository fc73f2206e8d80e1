"""`ltl-coord bench <kind>`: benchmarks that print tables of measured figures (and write JSON).

Each kind is a module `ltl_coord_cli.bench.<kind>` defining `HELP`, `add_arguments(parser)` and
`run(args) -> int`; add a kind by writing that module and naming it in `KINDS`.
"""

from __future__ import annotations

import argparse
import importlib

KINDS = (
    "ltl",
    "messaging",
    "startup",
    "control",
    "inprocess",
    "endurance",
    "distributed",
    "process",
    "scaling",
    "foxglove",
    "multihost",
    "campaign",
    "stalls",
    "all",
)


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bench",
        help="run a benchmark and print its figures",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    kinds = p.add_subparsers(dest="kind", metavar="KIND")
    kinds.required = True
    for kind in KINDS:
        module = importlib.import_module(f"ltl_coord_cli.bench.{kind}")
        kp = kinds.add_parser(
            kind,
            help=module.HELP,
            description=module.__doc__,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        module.add_arguments(kp)
        kp.set_defaults(func=module.run)
