"""Entry point of `scripts/ltl-coord`: argparse front end over the subcommand modules."""

from __future__ import annotations

import argparse
import importlib
import sys

from ltl_coord_cli.commands import COMMANDS
from ltl_coord_cli.errors import CliError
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


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except CliError as exc:
        print(f"ltl-coord {args.command}: error: {exc}", file=sys.stderr)
        return int(exc.code)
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
