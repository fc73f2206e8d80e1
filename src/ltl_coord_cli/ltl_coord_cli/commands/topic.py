"""`ltl-coord topic list|info|echo|hz`: inspect the topics of a live team (like `ros2 topic`).

    ltl-coord topic list [-t]                 topic names (with types)
    ltl-coord topic info NAME                 type, publishers and subscriptions (nodes, QoS)
    ltl-coord topic echo NAME [--once] [--count N] [--csv] [--timeout S]
    ltl-coord topic hz NAME [--window N] [--duration S]

They join the team's ROS_DOMAIN_ID (`--domain` overrides; the run prints its domain id) with the
environment's discovery range (LOCALHOST unless set). `echo` and `hz` subscribe with a QoS
compatible with every publisher: reliable only if all publishers are, transient-local only if all
are (so `echo /events` or `echo /agent_1/plan` shows the history of the run), best-effort
otherwise. `echo` prints each message as YAML followed by `---`; `--csv` prints one line per
message with a header line of flattened field names first.
"""

from __future__ import annotations

import argparse
import csv
import io
import re
import sys
import time

from ltl_coord_cli.errors import CliError
from ltl_coord_cli.launch.ros_graph import (
    add_domain_argument,
    compatible_qos,
    describe_qos,
    observer,
)


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "topic",
        help="inspect the topics of a live team (list, info, echo, hz)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    verbs = p.add_subparsers(dest="verb", metavar="VERB")
    verbs.required = True

    q = verbs.add_parser("list", help="topic names")
    q.add_argument("-t", "--show-types", action="store_true", help="also print each topic's type")
    add_domain_argument(q)
    q.set_defaults(func=run_list)

    q = verbs.add_parser("info", help="type, publishers, subscriptions and their QoS")
    q.add_argument("name", metavar="NAME")
    add_domain_argument(q)
    q.set_defaults(func=run_info)

    q = verbs.add_parser("echo", help="print the messages of a topic")
    q.add_argument("name", metavar="NAME")
    q.add_argument("--once", action="store_true", help="print one message and exit")
    q.add_argument("--count", type=int, metavar="N", help="exit after N messages")
    q.add_argument("--csv", action="store_true", help="one comma-separated line per message")
    q.add_argument(
        "--timeout", type=float, metavar="S", help="exit with status 1 if no message arrived for S seconds"
    )
    add_domain_argument(q)
    q.set_defaults(func=run_echo)

    q = verbs.add_parser("hz", help="message rate of a topic (min/max/std of the intervals)")
    q.add_argument("name", metavar="NAME")
    q.add_argument(
        "--window",
        type=int,
        default=10000,
        metavar="N",
        help="intervals in the sliding window (default 10000)",
    )
    q.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help="stop after S seconds of measuring (default: until Ctrl-C)",
    )
    add_domain_argument(q)
    q.set_defaults(func=run_hz)


# a fully qualified ROS 2 topic name: '/'-separated tokens of letters, digits and '_', none
# starting with a digit (rcl's topic name rules)
_TOPIC_NAME = re.compile(r"(/[A-Za-z_][A-Za-z0-9_]*)+")


def _topic_name(name: str) -> str:
    name = name.strip()
    if not name:
        raise CliError("topic name is empty")
    full = name if name.startswith("/") else "/" + name
    if not _TOPIC_NAME.fullmatch(full):
        raise CliError(
            f"{name!r} is not a valid ROS topic name ('/'-separated tokens of letters, digits "
            "and '_', not starting with a digit)"
        )
    return full


def run_list(args: argparse.Namespace) -> int:
    with observer(args.domain) as obs:
        obs.settle(args.wait)
        for name, types in obs.topics():
            print(f"{name} [{', '.join(types)}]" if args.show_types else name)
    return 0


def _endpoint_lines(kind: str, infos) -> list[str]:
    lines = [f"{kind} count: {len(infos)}"]
    for info in sorted(infos, key=lambda i: (i.node_namespace, i.node_name)):
        node = info.node_namespace.rstrip("/") + "/" + info.node_name
        lines.append(f"  {node}  QoS: {describe_qos(info.qos_profile)}")
    return lines


def run_info(args: argparse.Namespace) -> int:
    topic = _topic_name(args.name)
    with observer(args.domain) as obs:
        obs.settle(args.wait)
        # endpoints arrive after their node under load: give the publishers the rest of --wait
        deadline = time.monotonic() + args.wait
        while not obs.publishers(topic) and time.monotonic() < deadline:
            obs.spin_for(0.1)
        if obs.publishers(topic):
            obs.settle(min(args.wait, 2.0))
        type_name = obs.topic_type(topic)
        lines = [f"Topic: {topic}", f"Type: {type_name}"]
        lines += _endpoint_lines("Publisher", obs.publishers(topic))
        lines += _endpoint_lines("Subscription", obs.subscriptions(topic))
    print("\n".join(lines))
    return 0


def _wait_for_publishers(obs, topic: str, wait: float):
    deadline = time.monotonic() + wait
    while True:
        infos = obs.publishers(topic)
        if infos:
            obs.spin_for(0.5)  # let the remaining publishers of the topic appear
            return obs.publishers(topic)
        if time.monotonic() >= deadline:
            raise CliError(
                f"no publisher on {topic} in ROS_DOMAIN_ID {obs.domain} after "
                f"{wait:g} s (is the team running? see `ltl-coord topic list`)"
            )
        obs.spin_for(0.05)


def _subscribe(obs, topic: str, wait: float, replay_history: bool, callback):
    from ltl_coord_cli.outputs.message_dict import get_message_class

    infos = _wait_for_publishers(obs, topic, wait)
    type_name = obs.topic_type(topic)
    try:
        cls = get_message_class(type_name)
    except ValueError as exc:
        raise CliError(f"cannot decode {topic}: {exc}") from None
    qos = compatible_qos(infos, replay_history=replay_history)
    obs.node.create_subscription(cls, topic, callback, qos)
    return type_name, qos


def _flatten(value, prefix: str, out: list[tuple[str, object]]) -> None:
    if isinstance(value, dict):
        for key, item in value.items():
            _flatten(item, f"{prefix}.{key}" if prefix else key, out)
    elif isinstance(value, list):
        for n, item in enumerate(value):
            _flatten(item, f"{prefix}.{n}", out)
    else:
        out.append((prefix, value))


def format_yaml(fields: dict) -> str:
    import yaml

    return yaml.safe_dump(fields, sort_keys=False, default_flow_style=False, allow_unicode=True, width=1000)


def format_csv_row(values: list[object]) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="").writerow(values)
    return buffer.getvalue()


def run_echo(args: argparse.Namespace) -> int:
    from ltl_coord_cli.outputs.message_dict import message_to_dict

    topic = _topic_name(args.name)
    limit = 1 if args.once else args.count
    if limit is not None and limit < 1:
        raise CliError(f"--count must be at least 1, got {limit}")
    received = []

    def on_message(msg) -> None:
        received.append(message_to_dict(msg))

    shown = 0
    header_done = False
    with observer(args.domain) as obs:
        _subscribe(obs, topic, args.wait, True, on_message)
        last = time.monotonic()
        while limit is None or shown < limit:
            obs.executor.spin_once(timeout_sec=0.05)
            if not received:
                if args.timeout is not None and time.monotonic() - last > args.timeout:
                    print(
                        f"ltl-coord topic echo: no message on {topic} for {args.timeout:g} s", file=sys.stderr
                    )
                    return 1
                continue
            last = time.monotonic()
            while received and (limit is None or shown < limit):
                fields = received.pop(0)
                if args.csv:
                    flat: list[tuple[str, object]] = []
                    _flatten(fields, "", flat)
                    if not header_done:
                        print(format_csv_row([k for k, _ in flat]))
                        header_done = True
                    print(format_csv_row([v for _, v in flat]))
                else:
                    print(format_yaml(fields) + "---")
                shown += 1
            sys.stdout.flush()
    return 0


def run_hz(args: argparse.Namespace) -> int:
    from ltl_coord_cli.outputs.rate_stats import RateStats

    topic = _topic_name(args.name)
    try:
        stats = RateStats(args.window)
    except ValueError as exc:
        raise CliError(f"--window: {exc}") from None
    with observer(args.domain) as obs:
        _subscribe(obs, topic, args.wait, False, lambda _msg: stats.add(time.monotonic()))
        start = time.monotonic()
        next_report = start + 1.0
        while args.duration is None or time.monotonic() - start < args.duration:
            obs.executor.spin_once(timeout_sec=0.05)
            if time.monotonic() >= next_report:
                next_report += 1.0
                report = stats.report()
                print(report.format() if report else f"no new messages on {topic}", flush=True)
    report = stats.report()
    if report is None:
        print(f"ltl-coord topic hz: fewer than two messages on {topic}", file=sys.stderr)
        return 1
    print(f"final: {report.format()}  messages: {stats.count}")
    return 0
