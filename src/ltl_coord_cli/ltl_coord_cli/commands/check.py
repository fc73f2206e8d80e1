"""`ltl-coord check RUN_DIR`: re-verify a finished run from its files alone.

No control code is used: overlaps and initial-edge lengths are recomputed from the recorded
positions, turns and the active agent from the events and modes, services against the plans, and
each plan word against its formula by the LTL semantics; every headline figure of summary.json
is recomputed, the kinematics checked against eq. (1) step by step and, for a `--record` run, the
applied commands against the agents' recorded ones. `--scenario FILE` checks against your own
scenario file (without it the run's copy is used, with a warning: the run could have altered it).
Prints a verdict table; exit status 0 when every check passes, 1 on any violation, 2 when the run
directory is incomplete or malformed.
"""

from __future__ import annotations

import argparse

from ltl_coord_cli.errors import CliError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "check",
        help="independently re-verify a finished run directory",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="run directory written by `ltl-coord run`")
    p.add_argument(
        "--scenario",
        metavar="FILE",
        help="check against this scenario file (default: the run's copy, RUN_DIR/scenario.yaml)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import sys

    from ltl_coord_cli.outputs.checker import CHECKS, format_table, load_checked_run
    from ltl_coord_core.runformat import RunFormatError

    if args.scenario is not None and not args.scenario:
        raise CliError("--scenario: an empty path is not a scenario file")
    try:
        run_files = load_checked_run(args.run_dir, args.scenario)
    except RunFormatError as exc:
        raise CliError(str(exc)) from None
    if run_files.scenario_is_copy:
        print(
            f"ltl-coord check: warning: checking against the run's own copy {run_files.scenario_source}; "
            "pass --scenario FILE to check against your scenario",
            file=sys.stderr,
        )
    results = [check(run_files) for check in CHECKS]
    print(format_table(results))
    return 0 if all(r.ok for r in results) else 1
