"""The LTL budget options shared by `buchi`, `plan` and `run`: --max-states, --max-edges, --plan-seconds."""

from __future__ import annotations

import argparse
import math

from ltl_coord_cli.errors import CliError


def add_budget_arguments(p: argparse.ArgumentParser) -> None:
    from ltl_coord_core.ltl.budget import DEFAULT_MAX_EDGES, DEFAULT_MAX_STATES, DEFAULT_SECONDS

    p.add_argument(
        "--max-states",
        type=int,
        default=DEFAULT_MAX_STATES,
        metavar="N",
        help=f"LTL budget: most tableau states of one formula (default {DEFAULT_MAX_STATES})",
    )
    p.add_argument(
        "--max-edges",
        type=int,
        default=DEFAULT_MAX_EDGES,
        metavar="N",
        help=f"LTL budget: most tableau edges of one formula (default {DEFAULT_MAX_EDGES})",
    )
    p.add_argument(
        "--plan-seconds",
        type=float,
        default=DEFAULT_SECONDS,
        metavar="S",
        help=f"LTL budget: most wall seconds to translate one formula (default {DEFAULT_SECONDS:g})",
    )


def budget_from_args(args: argparse.Namespace):
    """The `Budget` of the options; CliError naming the option when one is not positive."""
    from ltl_coord_core.ltl.budget import Budget

    for option, value in (("--max-states", args.max_states), ("--max-edges", args.max_edges)):
        if value < 1:
            raise CliError(f"{option} must be a positive integer, got {value}")
    if not (math.isfinite(args.plan_seconds) and args.plan_seconds > 0):
        raise CliError(f"--plan-seconds must be a positive number of seconds, got {args.plan_seconds:g}")
    return Budget(args.max_states, args.max_edges, args.plan_seconds)
