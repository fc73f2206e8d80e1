"""`ltl-coord node list [-a]`: the nodes of a live team (like `ros2 node list`).

Joins the team's ROS_DOMAIN_ID (`--domain` overrides) and prints every node's full name, one per
line, sorted. Hidden nodes (name starting with `_`, such as these inspection tools) only with -a.
"""

from __future__ import annotations

import argparse

from ltl_coord_cli.launch.ros_graph import add_domain_argument, observer


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "node",
        help="list the nodes of a live team",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    verbs = p.add_subparsers(dest="verb", metavar="VERB")
    verbs.required = True
    q = verbs.add_parser("list", help="full names of the running nodes")
    q.add_argument("-a", "--all", action="store_true", help="include hidden nodes")
    add_domain_argument(q)
    q.set_defaults(func=run_list)


def run_list(args: argparse.Namespace) -> int:
    with observer(args.domain) as obs:
        obs.settle(args.wait)
        for name in obs.nodes(include_hidden=args.all):
            print(name)
    return 0
