"""`ltl-coord plot RUN_DIR [--out DIR]`: PNG figures of a finished run.

Writes the paper's Figures 1-4 (distance errors md_i gamma_i [N], beta_con of the initial edges,
beta_col of all pairs, a_hat_i) over time and a 3D view of the trajectories with the points of
interest and the goal events, into RUN_DIR/plots/ (or DIR), and prints their paths.
"""

from __future__ import annotations

import argparse

from ltl_coord_cli.errors import CliError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plot",
        help="PNG figures of a run (paper Figs. 1-4, 3D trajectories)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="run directory written by `ltl-coord run`")
    p.add_argument("--out", metavar="DIR", help="where to write the PNGs (default RUN_DIR/plots)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ltl_coord_cli.outputs.plots import plot_run
    from ltl_coord_cli.outputs.run_files import RunDirError

    try:
        paths = plot_run(args.run_dir, args.out)
    except RunDirError as exc:
        raise CliError(str(exc)) from None
    for path in paths:
        print(path)
    return 0
