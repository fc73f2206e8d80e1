"""Subcommands of `ltl-coord`; each verb module defines `add_parser(subparsers)`: argument
parsing and printing only, the work done by `launch/`, `outputs/`, `campaign/`, `bench/` or the core.
`budget_args` and `scenario_arg` are the argument types several verbs share.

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
