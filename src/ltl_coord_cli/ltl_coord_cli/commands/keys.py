"""`ltl-coord keys new FILE`: a team key file for nodes started by hand."""

from __future__ import annotations

import argparse

from ltl_coord_core.auth.keyfile import TeamKey, write_key_file


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "keys",
        help="make a team key file (message authentication of nodes started by hand)",
        description="Team key files: every node of a team started by hand takes the same one as "
        "its team_key_file parameter; `ltl-coord run` makes a fresh one for every run itself.",
    )
    actions = p.add_subparsers(dest="action", metavar="ACTION")
    actions.required = True
    new = actions.add_parser(
        "new",
        help="write a new key and run nonce to FILE (mode 0600; an existing FILE is never overwritten)",
        description="Write a new random team key and run nonce to FILE, readable by its owner only. "
        "Make a new file for every run: messages recorded in a run made with another file are "
        "refused, those of a run made with the same file are not.",
    )
    new.add_argument("file", metavar="FILE", help="the key file to create")
    new.set_defaults(func=run_new)


def run_new(args: argparse.Namespace) -> int:
    key = TeamKey.new()
    write_key_file(args.file, key)
    print(f"wrote team key file {args.file} (mode 0600, run nonce {key.run_nonce.hex()})")
    return 0
