"""Subcommands of `ltl-coord`; each module defines `add_parser(subparsers)`.

The order of COMMANDS is the order of `ltl-coord --help`.
"""

COMMANDS = (
    "env",
    "buchi",
    "plan",
    "bench",
    "run",
    "check",
    "plot",
    "report",
    "topic",
    "node",
    "bag",
    "campaign",
    "keys",
)
