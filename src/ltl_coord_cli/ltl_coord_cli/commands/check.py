"""`ltl-coord check RUN_DIR`: re-verify a finished run from its files alone.

No control code is used: overlaps and initial-edge lengths are recomputed from the recorded
positions, turns and the active agent from the events and modes, services against the plans, and
each plan word against its formula by the LTL semantics. Prints a verdict table; exit status 0 when
every check passes, 1 on any violation, 2 when the run directory is incomplete.
"""

from __future__ import annotations

import argparse

from ltl_coord_cli.errors import CliError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("check", help="independently re-verify a finished run directory",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", metavar="RUN_DIR", help="run directory written by `ltl-coord run`")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ltl_coord_cli.checker import check_run, format_table
    from ltl_coord_cli.run_files import RunDirError

    try:
        results = check_run(args.run_dir)
    except RunDirError as exc:
        raise CliError(str(exc)) from None
    print(format_table(results))
    return 0 if all(r.ok for r in results) else 1
