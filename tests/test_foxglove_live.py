"""`ltl-coord run --foxglove`: the live team over the Foxglove WebSocket protocol, seen by a client.

A plain WebSocket client (the `websockets` package, not foxglove-sdk) speaks the protocol
(subprotocol `foxglove.sdk.v1`: JSON `serverInfo`/`advertise` text frames, `subscribe`, binary
message-data frames: opcode 0x01, uint32 subscription id, uint64 timestamp, payload) to the
bridge of a short distributed run. The scene updates it receives are compared with the
trajectory the simulator wrote: every agent sphere at the run's recorded position at that time.
"""

from __future__ import annotations

import asyncio
import json
import socket
import struct
import time
from pathlib import Path

import numpy as np
import pytest

from cli_run import start_run

pytestmark = pytest.mark.integration

SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA = 0x01


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def _watch(port: int, cli, wanted_scenes: int, deadline: float) -> tuple[dict, list[dict], list[dict]]:
    """(channels by topic, scene updates, log entries) received until `wanted_scenes` scenes came
    and the run ended, or the deadline."""
    import websockets

    while True:  # the bridge starts with the run: retry until it listens
        try:
            ws = await websockets.connect(
                f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], max_size=None, open_timeout=5
            )
            break
        except OSError:
            assert cli.poll() is None, cli.communicate()
            assert time.monotonic() < deadline, "the Foxglove bridge never listened"
            await asyncio.sleep(0.1)
    channels: dict[str, dict] = {}
    subscribed: dict[int, str] = {}
    scenes: list[dict] = []
    logs: list[dict] = []
    async with ws:
        assert ws.subprotocol == SUBPROTOCOL
        while time.monotonic() < deadline:
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=1.0)
            except TimeoutError:
                if cli.poll() is not None and len(scenes) >= wanted_scenes:
                    break
                continue
            except websockets.ConnectionClosed:
                break
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "advertise":
                    new = []
                    for ch in msg["channels"]:
                        channels[ch["topic"]] = ch
                        if ch["topic"] in ("/scene", "/events_log", "/monitor"):
                            sub_id = len(subscribed) + 1
                            subscribed[sub_id] = ch["topic"]
                            new.append({"id": sub_id, "channelId": ch["id"]})
                    if new:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                continue
            assert frame[0] == MESSAGE_DATA, frame[:1]
            sub_id, _log_time = struct.unpack_from("<IQ", frame, 1)
            topic = subscribed[sub_id]
            payload = frame[13:]
            if topic == "/scene":
                scenes.append(json.loads(payload))
            elif topic == "/events_log":
                logs.append(json.loads(payload))
    return channels, scenes, logs


@pytest.fixture(scope="module")
def live_run(tmp_path_factory) -> tuple[Path, dict, list[dict], list[dict]]:
    """A 50 s distributed run (one goal event, at t = 44.5 s) served live and recorded to MCAP:
    (run dir, channels, scene updates, log entries) as the client saw them."""
    port = _free_port()
    out = tmp_path_factory.mktemp("live") / "run"
    cli = start_run(
        "--backend",
        "ros",
        "--duration",
        "50",
        "--out",
        str(out),
        "--quiet",
        "--no-plot",
        "--record",
        "--foxglove",
        f"127.0.0.1:{port}",
    )
    try:
        channels, scenes, logs = asyncio.run(_watch(port, cli, 5, time.monotonic() + 300))
        _, stderr = cli.communicate(timeout=120)
    finally:
        if cli.poll() is None:
            cli.kill()
            cli.communicate()
    assert cli.returncode == 0, stderr
    return out, channels, scenes, logs


def test_client_sees_channels_schemas_and_scene_matching_the_simulator(live_run):
    out, channels, scenes, logs = live_run
    agent_ids = [1, 2, 3, 4, 5]
    expected = {
        "/scene": ("foxglove.SceneUpdate", "json", "jsonschema"),
        "/events_log": ("foxglove.Log", "json", "jsonschema"),
        "/monitor": ("ltl_coord_msgs/msg/MonitorStatus", "cdr", "ros2msg"),
        "/events": ("ltl_coord_msgs/msg/GoalReached", "cdr", "ros2msg"),
    }
    expected |= {
        f"/agent_{a}/status": ("ltl_coord_msgs/msg/AgentStatus", "cdr", "ros2msg") for a in agent_ids
    }
    expected |= {f"/agent_{a}/plan": ("ltl_coord_msgs/msg/Plan", "cdr", "ros2msg") for a in agent_ids}
    for topic, (schema_name, encoding, schema_encoding) in expected.items():
        ch = channels[topic]
        assert (ch["schemaName"], ch["encoding"], ch["schemaEncoding"]) == (
            schema_name,
            encoding,
            schema_encoding,
        ), topic
        assert ch["schema"].strip(), topic
    assert "float64 min_clearance" in channels["/monitor"]["schema"]
    assert "MSG: geometry_msgs/Point" in channels["/agent_1/status"]["schema"]
    assert json.loads(channels["/scene"]["schema"])["properties"]["entities"]["type"] == "array"

    assert len(scenes) >= 5, f"only {len(scenes)} scene updates"
    with np.load(out / "trajectory.npz") as data:
        t, x, ids = data["time"], data["x"], [int(i) for i in data["agent_ids"]]
    assert ids == agent_ids
    for scene in scenes:
        entities = {e["id"]: e for e in scene["entities"]}
        stamp = entities["agent_1"]["timestamp"]
        when = stamp["sec"] + stamp["nsec"] * 1e-9
        row = int(np.argmin(np.abs(t - when)))
        assert abs(t[row] - when) < 1e-6, f"scene at t = {when} is not a simulator step"
        for col, agent in enumerate(ids):
            p = entities[f"agent_{agent}"]["spheres"][0]["pose"]["position"]
            assert [p["x"], p["y"], p["z"]] == pytest.approx(x[row, col], abs=1e-9), (when, agent)
    times = sorted(
        {e["entities"][0]["timestamp"]["sec"] + e["entities"][0]["timestamp"]["nsec"] * 1e-9 for e in scenes}
    )
    assert times[-1] > times[0]  # the scene moved on with the run
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines() if line.strip()]
    assert len(events) >= 1
    assert [entry["message"].split(" (")[0] for entry in logs] == [
        f"turn {e['turn']}: agent {e['agent']} reached {e['point']}" for e in events
    ]
    for entry, e in zip(logs, events):
        stamp = entry["timestamp"]
        assert stamp["sec"] + stamp["nsec"] * 1e-9 == pytest.approx(e["time"], abs=1e-6)


def test_recorded_bag_opens_in_foxglove_every_channel_has_a_parsing_ros2msg_schema(live_run):
    """`--record` bags as Foxglove reads them: the `ros2` profile, every channel CDR with a
    `ros2msg` schema whose text is non-empty and parses (mcap_ros2 builds a decoder from the text
    alone and decodes the channel's first message with it)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out = live_run[0]
    with open(out / "run.mcap", "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert reader.get_header().profile == "ros2"
        first: dict[int, bytes] = {}
        for _, channel, message in reader.iter_messages():
            first.setdefault(channel.id, message.data)
    assert summary is not None
    topics = {c.topic for c in summary.channels.values()}
    assert {
        "/team/poses",
        "/team/markers",
        "/monitor",
        "/events",
        "/clock",
        "/agent_1/status",
        "/agent_1/state",
        "/agent_1/plan",
        "/agent_5/control",
    } <= topics
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert channel.message_encoding == "cdr", channel.topic
        assert schema.encoding == "ros2msg", channel.topic
        text = schema.data.decode()
        assert text.strip(), channel.topic
        decode = DecoderFactory().decoder_for(channel.message_encoding, schema)  # parses the text
        assert decode is not None, channel.topic
        if channel.id in first:
            assert decode(first[channel.id]) is not None, channel.topic


def test_bad_foxglove_address_is_one_clear_line(tmp_path: Path, capsys):
    from ltl_coord_cli.main import main

    assert main(["run", "--duration", "1", "--out", str(tmp_path / "r"), "--foxglove", "localhost"]) == 2
    assert "--foxglove 'localhost': expected HOST:PORT" in capsys.readouterr().err
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        assert (
            main(["run", "--duration", "1", "--out", str(tmp_path / "r"), "--foxglove", f"127.0.0.1:{port}"])
            == 2
        )
    assert f"cannot listen on 127.0.0.1:{port}" in capsys.readouterr().err
    assert (
        main(["run", "--backend", "inprocess", "--duration", "1", "--out", str(tmp_path / "r"), "--foxglove"])
        == 2
    )
    assert "needs --backend ros" in capsys.readouterr().err
