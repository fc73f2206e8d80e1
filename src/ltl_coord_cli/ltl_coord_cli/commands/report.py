"""`ltl-coord report RUN_DIR [--no-animation]`: the animation and the one-page report of a run.

Writes the figures (RUN_DIR/plots/*.png, as `ltl-coord plot`), the time-lapse animation
(RUN_DIR/plots/team.mp4 when ffmpeg is on PATH, else team.gif; `ltl_coord_cli.outputs.animation`) and
RUN_DIR/report.html, self-contained (`ltl_coord_cli.outputs.report`), for an existing run directory.
`ltl-coord run` does the same at the end of every run.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import IO

from ltl_coord_cli.errors import CliError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report",
        help="animation and self-contained HTML report of a run",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="run directory written by `ltl-coord run`")
    p.add_argument("--no-animation", action="store_true", help="do not make the animation")
    p.set_defaults(func=run)


def write_outputs(run_dir: Path, animation: bool, stream: IO[str]) -> Path:
    """Figures, animation (unless `animation` is False) and report of `run_dir`, printing where
    each went; raises RunDirError (a run file is missing) or OSError (ffmpeg, disk)."""
    from ltl_coord_cli.outputs.animation import animate_run
    from ltl_coord_cli.outputs.plots import PLOT_DIR, plot_run
    from ltl_coord_cli.outputs.report import write_report

    paths = plot_run(run_dir)
    print(f"plots: {run_dir / PLOT_DIR}/ ({', '.join(p.name for p in paths)})", file=stream)
    if animation:
        start = time.monotonic()
        anim = animate_run(run_dir)
        size = anim.path.stat().st_size / 1e6
        print(
            f"animation: {anim.path} ({anim.frames} frames, {anim.seconds:.1f} s at "
            f"x{anim.sim_per_second:.0f} time-lapse, {size:.1f} MB, made in "
            f"{time.monotonic() - start:.1f} s)",
            file=stream,
        )
    report = write_report(run_dir)
    print(f"report: {report}", file=stream)
    return report


def outputs_after_run(run_dir: Path, animation: bool, stream: IO[str] | None = None) -> None:
    """For the end of `ltl-coord run`: a failure is one printed line and never fails the run
    (the run directory is the result)."""
    from ltl_coord_cli.outputs.run_files import RunDirError

    stream = sys.stdout if stream is None else stream  # the stream of the moment, not of import time
    try:
        write_outputs(run_dir, animation, stream)
    except (RunDirError, OSError) as exc:
        print(f"report: not written ({exc})", file=stream)


def run(args: argparse.Namespace) -> int:
    from ltl_coord_cli.outputs.run_files import RunDirError

    try:
        write_outputs(Path(args.run_dir), not args.no_animation, sys.stdout)
    except RunDirError as exc:
        raise CliError(str(exc)) from None
    except OSError as exc:
        raise CliError(f"{args.run_dir}: {exc}", code=3) from None
    return 0
