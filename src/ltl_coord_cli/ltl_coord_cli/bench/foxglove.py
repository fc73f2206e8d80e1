"""`ltl-coord bench foxglove`: does the live Foxglove view slow the lockstep run? Measured.

In one invocation, on the same machine state, the distributed lockstep run of the scenario
(default the paper's, `--duration` 100 s) three ways, `--repeats` times each, interleaved:
`none` (no bridge), `bridge` (the Foxglove bridge node running, no client) and `client` (the
bridge with a connected WebSocket client subscribed to every channel it advertises, in a thread
of this process, counting what it receives). Prints steps/s, wall time and the ratio to `none`
per variant, and what the client received (messages, scene updates, MB).

    ltl-coord bench foxglove [SCENARIO] [--duration S] [--repeats R] [--quick] [--out FILE]
"""

from __future__ import annotations

import argparse
import datetime
import json
import socket
import statistics
import struct
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from ltl_coord_cli.bench import processes as procs
from ltl_coord_cli.bench.measure import machine, table
from ltl_coord_cli.bench.messaging import write_json
from ltl_coord_cli.bench.team_run import distributed_run, load

HELP = "lockstep run with and without the Foxglove bridge and a connected client: steps/s"
VARIANTS = ("none", "bridge", "client")
SUBPROTOCOL = "foxglove.sdk.v1"  # the WebSocket subprotocol foxglove-sdk's server accepts


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?", help="scenario YAML (default: the paper scenario)")
    p.add_argument(
        "--duration", type=float, metavar="S", help="simulated time of each run [s] (default 100; --quick 5)"
    )
    p.add_argument("--repeats", type=int, default=1, metavar="R", help="runs of each variant (default 1)")
    p.add_argument("--quick", action="store_true", help="short runs (smoke test)")
    p.add_argument("--out", metavar="FILE", help="also write the figures as JSON to FILE")


@dataclass
class ClientCounts:
    connected: bool = False
    messages: dict[str, int] = field(default_factory=dict)  # topic -> messages received
    bytes: int = 0


class CountingClient(threading.Thread):
    """Connects to ws://host:port (retrying until `stop`), subscribes to every advertised channel
    and counts the message-data frames it receives per topic."""

    def __init__(self, host: str, port: int) -> None:
        super().__init__(daemon=True, name="foxglove-client")
        self.url = f"ws://{host}:{port}"
        self.stop = threading.Event()
        self.counts = ClientCounts()

    def run(self) -> None:
        from websockets.exceptions import ConnectionClosed
        from websockets.sync.client import connect
        from websockets.typing import Subprotocol

        while not self.stop.is_set():
            try:
                with connect(
                    self.url, subprotocols=[Subprotocol(SUBPROTOCOL)], max_size=None, open_timeout=2
                ) as ws:
                    self.counts.connected = True
                    self._receive(ws)
                return
            except (OSError, TimeoutError, ConnectionClosed):
                if self.counts.connected:
                    return  # the bridge went away with the end of the run
                time.sleep(0.05)

    def _receive(self, ws) -> None:
        topics: dict[int, str] = {}
        while not self.stop.is_set():
            try:
                frame = ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "advertise":
                    subs = []
                    for ch in msg["channels"]:
                        topics[ch["id"]] = ch["topic"]
                        subs.append({"id": ch["id"], "channelId": ch["id"]})
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                continue
            (sub_id,) = struct.unpack_from("<I", frame, 1)
            topic = topics.get(sub_id, "?")
            self.counts.messages[topic] = self.counts.messages.get(topic, 0) + 1
            self.counts.bytes += len(frame)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def measure_variant(scenario, variant: str, duration: float, tmp: Path) -> dict:
    port = _free_port()
    bridge = ("127.0.0.1", port) if variant != "none" else None
    client = CountingClient("127.0.0.1", port) if variant == "client" else None
    if client is not None:
        client.start()
    try:
        record = distributed_run(scenario, duration, tmp / f"{variant}-{port}", foxglove=bridge)
    finally:
        if client is not None:
            client.stop.set()
            client.join(timeout=10)
    record["variant"] = variant
    if client is not None:
        record["client_connected"] = client.counts.connected
        record["client_messages"] = sum(client.counts.messages.values())
        record["client_scene_updates"] = client.counts.messages.get("/scene", 0)
        record["client_mb"] = client.counts.bytes / 1e6
    return record


def measure(scenario, duration: float, repeats: int, quick: bool) -> dict:
    record = {
        "kind": "foxglove",
        "started": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "quick": quick,
        "machine": machine(),
        "load_before": procs.load(),
        "scenario": scenario.name,
        "duration": duration,
        "runs": [],
    }
    with tempfile.TemporaryDirectory(prefix="bench-foxglove-") as tmp:
        for _ in range(repeats):
            for variant in VARIANTS:
                record["runs"].append(measure_variant(scenario, variant, duration, Path(tmp)))
    base = [
        r["steps_per_second"] for r in record["runs"] if r["variant"] == "none" and r.get("steps_per_second")
    ]
    summary = []
    for variant in VARIANTS:
        sps = [
            r["steps_per_second"]
            for r in record["runs"]
            if r["variant"] == variant and r.get("steps_per_second")
        ]
        row = {
            "variant": variant,
            "runs": len(sps),
            "steps_per_second": statistics.median(sps) if sps else None,
        }
        if sps and base:
            row["ratio_to_none"] = statistics.median(sps) / statistics.median(base)
        summary.append(row)
    record["summary"] = summary
    record["load_after"] = procs.load()
    return record


def print_record(record: dict) -> None:
    print(
        f"== lockstep run with and without the Foxglove live view: {record['scenario']}, "
        f"{record['duration']:g} s simulated per run =="
    )
    rows = []
    for r in record["runs"]:
        got = (
            f"{r['client_messages']} msgs, {r['client_scene_updates']} scenes, {r['client_mb']:.1f} MB"
            if "client_messages" in r
            else "-"
        )
        rows.append(
            [
                r["variant"],
                "ok" if r.get("ok") else f"FAILED {r.get('cause', '')}",
                f"{r['steps_per_second']:.0f}" if r.get("steps_per_second") else "-",
                f"{r['wall_s']:.2f}" if r.get("wall_s") else "-",
                got,
            ]
        )
    print(table(("variant", "run", "steps/s", "wall [s]", "client received"), rows))
    print(
        table(
            ("variant", "runs", "median steps/s", "ratio to none"),
            [
                [
                    s["variant"],
                    s["runs"],
                    f"{s['steps_per_second']:.0f}" if s["steps_per_second"] else "-",
                    f"{s['ratio_to_none']:.3f}" if "ratio_to_none" in s else "-",
                ]
                for s in record["summary"]
            ],
        )
    )
    print(
        f"(load average {record['load_before']['load_1min']} before, "
        f"{record['load_after']['load_1min']} after, {record['machine']['cores']} cores)"
    )


def run(args: argparse.Namespace) -> int:
    from ltl_coord_cli.errors import CliError

    if args.repeats < 1:
        raise CliError(f"--repeats must be at least 1, got {args.repeats}")
    scenario = load(args.scenario)
    duration = args.duration if args.duration is not None else (5.0 if args.quick else 100.0)
    record = measure(scenario, duration, args.repeats, args.quick)
    print_record(record)
    write_json(args.out, record)
    clients_ok = all(r.get("client_connected") for r in record["runs"] if r["variant"] == "client")
    return 0 if all(r.get("ok") for r in record["runs"]) and clients_ok else 1
