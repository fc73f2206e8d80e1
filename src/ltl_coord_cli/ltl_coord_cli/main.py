"""Entry point of `scripts/ltl-coord`: argparse front end over the subcommand modules.

The top of the package: it may import every layer (the verbs, and the error types of each)."""

from __future__ import annotations

import argparse
import importlib
import sys

from ltl_coord_cli.commands import COMMANDS
from ltl_coord_cli.errors import CliError, one_line
from ltl_coord_core.exit_codes import ExitCode


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ltl-coord",
        description="Decentralized multi-agent coordination under local LTL tasks "
        "(Verginis & Dimarogonas) on ROS 2 Jazzy.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        module = importlib.import_module(f"ltl_coord_cli.commands.{name}")
        module.add_parser(sub)
    return parser


def user_error_types() -> tuple[type[BaseException], ...]:
    """Every exception type that only bad input (a file, a key, an argument) can cause.

    The CLI prints these as one line with exit status 2; anything else is a bug and keeps its
    traceback."""
    from ltl_coord_cli.launch.domain_lease import LeaseError
    from ltl_coord_core.auth.keyfile import KeyFileError
    from ltl_coord_core.ltl.errors import LtlSyntaxError
    from ltl_coord_core.ltl.planner import NoPlanError, PlanInputError
    from ltl_coord_core.ltl.translate import TranslationLimitError
    from ltl_coord_core.runformat import RunFormatError
    from ltl_coord_core.scenario import ScenarioError

    return (
        KeyFileError,
        ScenarioError,
        RunFormatError,
        LtlSyntaxError,
        TranslationLimitError,
        NoPlanError,
        PlanInputError,
        LeaseError,
    )


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand. Every error bad input can cause (`CliError` and the types of
    `user_error_types`) is one line on stderr and exit status 2 (a `CliError` may carry another
    code); any other exception is a bug and propagates with its traceback."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except CliError as exc:
        print(f"ltl-coord {args.command}: error: {exc}", file=sys.stderr)
        return int(exc.code)
    except user_error_types() as exc:
        print(f"ltl-coord {args.command}: error: {one_line(exc)}", file=sys.stderr)
        return ExitCode.USAGE
    except KeyboardInterrupt:
        print(f"ltl-coord {args.command}: interrupted", file=sys.stderr)
        return ExitCode.INTERRUPTED
    except BrokenPipeError:
        return 0


def entry() -> None:
    """The `ltl-coord` console script."""
    sys.exit(main())


if __name__ == "__main__":
    entry()
