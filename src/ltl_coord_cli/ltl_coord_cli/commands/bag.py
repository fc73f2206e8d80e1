"""`ltl-coord bag info FILE` and `ltl-coord bag record OUT.mcap`: ROS 2 bags in MCAP format.

`info` prints the topics, types, message counts and duration of a bag (like `ros2 bag info`).
`record` records every topic of a live team (ROS_DOMAIN_ID, `--domain` overrides) until Ctrl-C or
`--duration` seconds; `ltl-coord run --record` does the same for the run it starts.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time

from ltl_coord_cli.errors import CliError
from ltl_coord_core.exit_codes import ExitCode


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bag",
        help="ROS 2 bags (MCAP): info, record",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    verbs = p.add_subparsers(dest="verb", metavar="VERB")
    verbs.required = True
    q = verbs.add_parser("info", help="topics, types, counts and duration of a bag")
    q.add_argument("file", metavar="FILE", help="an .mcap file")
    q.set_defaults(func=run_info)
    q = verbs.add_parser("record", help="record every topic of a live team")
    q.add_argument("out", metavar="OUT", help="the .mcap file to write")
    q.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    q.add_argument("--domain", type=int, metavar="ID", help="ROS_DOMAIN_ID of the team")
    q.set_defaults(func=run_record)


def run_info(args: argparse.Namespace) -> int:
    from ltl_coord_cli.outputs.bag_info import BagError, format_bag_info, read_bag_info

    try:
        print(format_bag_info(read_bag_info(args.file)))
    except BagError as exc:
        raise CliError(str(exc)) from None
    return 0


def run_record(args: argparse.Namespace) -> int:
    from ltl_coord_cli.launch.recording import Recorder, RecorderStuck
    from ltl_coord_cli.launch.ros_graph import domain_id

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    # SIGINT and SIGTERM both end the recording cleanly (the file is finished), also when the
    # shell started this process in the background with SIGINT ignored
    signal.signal(signal.SIGINT, interrupt)
    signal.signal(signal.SIGTERM, interrupt)
    recorder = Recorder(args.out, domain_id(args.domain))
    recorder.start()
    try:
        start = time.monotonic()
        while args.duration is None or time.monotonic() - start < args.duration:
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    try:
        counts = recorder.stop()
    except RecorderStuck as exc:
        print(f"ltl-coord bag record: error: {exc}", file=sys.stderr, flush=True)
        # the recording thread is still inside DDS: the interpreter's teardown would abort on it
        os._exit(ExitCode.FAULT)
    print(f"recorded {sum(counts.values())} messages on {len(counts)} topics into {args.out}")
    for topic, why in sorted(recorder.skipped.items()):
        print(f"  not recorded: {topic} ({why})")
    report = recorder.lost_report()
    if report:
        print(f"ltl-coord bag record: warning: {report}", file=sys.stderr)
    return 0
