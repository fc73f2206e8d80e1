"""Bag recording: record a live stand-in team to MCAP, read it back with
two independent decoders (mcap_ros2 from the stored schema text; rclpy from the installed type),
compare counts and values with what the publisher sent; rosbag2-style channel metadata; `bag info`."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from ltl_coord_cli.main import main

ROOT = Path(__file__).resolve().parent.parent
PUBLISHER = ROOT / "tests" / "team_publisher.py"
STATES = 150  # state messages the stand-in sends
# what every rclpy node may publish by itself (its parameter declarations, its log): recorded like
# any topic, but not among what the stand-in sends; whether one arrives depends on how soon the
# recorder matches the new node
ROS_GRAPH_TOPICS = ("/parameter_events", "/rosout")


def bag_counts(out: Path) -> dict[str, int]:
    """Messages per topic in the bag, read with the mcap library."""
    from mcap.reader import make_reader

    counts: dict[str, int] = {}
    with open(out, "rb") as stream:
        for _, channel, _ in make_reader(stream).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    from ltl_coord_cli.launch.recording import Recorder

    out = tmp_path_factory.mktemp("bag") / "run.mcap"
    env = dict(os.environ)
    recorder = Recorder(out, domain=int(os.environ["ROS_DOMAIN_ID"]))
    recorder.start()
    proc = subprocess.Popen(
        [sys.executable, str(PUBLISHER), "--gate", "--count", str(STATES)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        assert proc.stdout.readline().strip() == "ready", proc.stderr.read()
        assert recorder.wait_for_topics(
            ["/events", "/agent_1/plan", "/agent_1/state", "/monitor", "/clock"], timeout=30
        )
        line = proc.stdout.readline()
        assert line.startswith("sent "), line + proc.stderr.read()
        sent = json.loads(line[len("sent ") :])
    finally:
        counts = recorder.stop()
        proc.stdin.close()
        proc.wait(timeout=10)
    return out, sent, counts


def test_counts_match_what_was_sent(recorded):
    _, sent, counts = recorded
    for topic, n in sent.items():
        assert counts[topic] == n, topic


def test_read_back_with_two_decoders(recorded):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rclpy.serialization import deserialize_message

    from ltl_coord_cli.outputs.message_dict import get_message_class, message_to_dict

    out, sent, _ = recorded
    per_topic: dict[str, list] = {}
    with open(out, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            typed = deserialize_message(message.data, get_message_class(schema.name))
            per_topic.setdefault(channel.topic, []).append((decoded, message_to_dict(typed), message))
    assert {t: len(v) for t, v in per_topic.items() if v and t not in ROS_GRAPH_TOPICS} == sent
    for event, _, _ in per_topic.get("/parameter_events", []):
        assert event.node in ("/agent_1/agent", "/simulator"), event.node  # the stand-in's nodes
    states = per_topic["/agent_1/state"]
    assert [typed["step"] for _, typed, _ in states] == list(range(STATES))
    for decoded, typed, message in states:
        # the schema-text decoder and the compiled type agree field by field
        assert decoded.step == typed["step"] and decoded.header.frame_id == "world"
        assert decoded.position.x == typed["position"]["x"] == pytest.approx(0.01 * typed["step"])
        assert message.publish_time <= message.log_time
    events = [typed for _, typed, _ in per_topic["/events"]]
    assert [(e["turn"], e["point"], e["services"]) for e in events] == [
        (0, "c2", ["b1"]),
        (1, "c4", ["m2"]),
        (2, "c4", ["m3"]),
    ]
    (plan,) = [decoded for decoded, _, _ in per_topic["/agent_1/plan"]]
    assert plan.suffix[0].point == "c2" and list(plan.suffix[0].services) == ["b1"]


def test_file_follows_the_ros2_profile_with_rosbag2_metadata(recorded):
    from mcap.reader import make_reader

    out, _, _ = recorded
    with open(out, "rb") as stream:
        reader = make_reader(stream)
        header = reader.get_header()
        summary = reader.get_summary()
    assert header.profile == "ros2"
    channels = {c.topic: c for c in summary.channels.values()}
    qos = {
        t: yaml.safe_load(c.metadata["offered_qos_profiles"])
        for t, c in channels.items()
        if t in ("/events", "/monitor", "/agent_1/state")
    }
    assert (qos["/events"][0]["reliability"], qos["/events"][0]["durability"]) == (
        "reliable",
        "transient_local",
    )
    assert qos["/monitor"][0]["reliability"] == "best_effort"
    assert qos["/agent_1/state"][0]["durability"] == "volatile"
    assert set(qos["/events"][0]) == {
        "history",
        "depth",
        "reliability",
        "durability",
        "deadline",
        "lifespan",
        "liveliness",
        "liveliness_lease_duration",
        "avoid_ros_namespace_conventions",
    }
    schema = summary.schemas[channels["/events"].schema_id]
    text = schema.data.decode()
    assert schema.name == "ltl_coord_msgs/msg/GoalReached"
    assert text.startswith('# "Goal reached" event')
    for dep in ("std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Point"):
        assert f"\n{'=' * 80}\nMSG: {dep}\n" in text


def test_bag_info_prints_topics_types_counts_duration(recorded, capsys):
    out, sent, _ = recorded
    assert main(["bag", "info", str(out)]) == 0
    text = capsys.readouterr().out
    in_bag = bag_counts(out)
    assert {t: n for t, n in in_bag.items() if t not in ROS_GRAPH_TOPICS} == sent
    assert f"Messages:          {sum(in_bag.values())}" in text
    lines = {
        line.split("|")[0].split("Topic:")[1].strip(): line
        for line in text.splitlines()
        if line.strip().startswith("Topic:")
    }
    assert "Type: ltl_coord_msgs/msg/AgentState" in lines["/agent_1/state"]
    assert f"Count: {STATES:>7}" in lines["/agent_1/state"]
    duration = float(text.split("Duration:")[1].split("s")[0])
    # 150 states at 50 Hz span about 3 s
    assert 2.5 < duration < 10.0


def test_bag_info_of_a_bad_file_is_a_clean_error(tmp_path, capsys):
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"not an mcap file")
    assert main(["bag", "info", str(bad)]) == 2
    assert "not a readable MCAP file" in capsys.readouterr().err
    assert main(["bag", "info", str(tmp_path / "missing.mcap")]) == 2
    assert "does not exist" in capsys.readouterr().err


BURST = 20_000  # messages published while the recorder's process is stopped
BURST_DEPTH = 5  # the burst writer's KEEP_LAST history


def test_messages_lost_to_a_stopped_recorder_are_counted_and_reported(tmp_path):
    """The recorder's process is stopped (SIGSTOP) while a reliable KEEP_LAST 5 writer publishes
    20,000 messages: what the writer's history replaced before the recorder took it can never be
    resent. Every message is either in the bag or counted lost (the DDS layer's `message_lost`),
    some are lost, the bag's metadata names them, and the report is one line saying so. The
    recorder is stopped only once it holds the writer's first message: a volatile reader starts
    counting at the first sequence number it hears of, so without it the burst's lost messages
    would be before its start (5 recorded and 0 lost, seen once)."""
    import signal

    from mcap.reader import make_reader

    from ltl_coord_cli.outputs.bag_info import LOST_METADATA, format_bag_info, read_bag_info

    child = ROOT / "tests" / "recorder_child.py"
    topic = "/burst"
    out = tmp_path / "burst.mcap"

    def start(*args: str) -> subprocess.Popen:
        return subprocess.Popen(
            [sys.executable, str(child), *args],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )

    pub = start("publish", topic, str(BURST), str(BURST_DEPTH))
    rec = None
    try:
        rec = start("record", str(out), topic)
        pub.stdin.write("first\n")
        pub.stdin.flush()
        assert pub.stdout.readline().strip() == "primed", pub.stderr.read()
        # the recorder has the writer's first message, so the burst's sequence numbers follow on
        assert rec.stdout.readline().strip() == "ready", rec.stderr.read()
        os.kill(rec.pid, signal.SIGSTOP)
        try:
            pub.stdin.write("go\n")
            pub.stdin.flush()
            assert pub.stdout.readline().strip() == f"sent {BURST}", pub.stderr.read()
        finally:
            os.kill(rec.pid, signal.SIGCONT)
        # the recorder catches up (what the writer still holds, then the gap for the rest) and
        # stops once each message sent is recorded or counted lost
        rec.stdin.write(f"{BURST + 1}\n")
        rec.stdin.close()
        lines = dict(line.split(" ", 1) for line in rec.stdout.read().splitlines())
        assert rec.wait(timeout=60) == 0, rec.stderr.read()
    finally:
        pub.stdin.close()
        pub.wait(timeout=30)
        if rec is not None and rec.poll() is None:
            rec.kill()
    counts = json.loads(lines["counts"])
    lost = json.loads(lines["lost"])
    report = json.loads(lines["report"])
    print(f"recorded {counts[topic]}, lost {lost.get(topic, 0)} of {BURST + 1}")
    assert lost.get(topic, 0) > 0, (counts, lost)
    assert counts[topic] + lost[topic] == BURST + 1, (counts, lost)
    assert bag_counts(out).get(topic, 0) == counts[topic]
    with open(out, "rb") as stream:
        metadata = {m.name: m.metadata for m in make_reader(stream).iter_metadata()}
    assert json.loads(metadata[LOST_METADATA]["lost_messages"]) == lost
    info = read_bag_info(out)
    assert info.lost == lost
    assert f"Lost by the recorder: {lost[topic]} ({topic} {lost[topic]})" in format_bag_info(info)
    assert report is not None and "\n" not in report
    assert f"lost {lost[topic]} messages ({topic} {lost[topic]})" in report and str(out) in report


def test_a_recorder_stopped_while_a_publisher_outpaces_it_has_finished_its_file(tmp_path):
    """A publisher faster than the recorder takes messages (a live team of many topics, an
    outsider) keeps sending while the recorder stops: `stop()` returns only once the file is
    finished, so it reads whole at once, with its summary, and holds what `stop()` counted (the
    drain's bound itself, with messages always queued, is the next test's)."""
    import time

    from mcap.reader import make_reader

    from ltl_coord_cli.launch.recording import Recorder

    topic = "/flood"
    out = tmp_path / "flood.mcap"
    pub = subprocess.Popen(
        [sys.executable, str(ROOT / "tests" / "recorder_child.py"), "flood", topic],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    recorder = Recorder(out, domain=int(os.environ["ROS_DOMAIN_ID"]), topics=[topic])
    try:
        assert pub.stdout.readline().strip() == "sending", pub.stderr.read()
        recorder.start()
        assert recorder.wait_for_topics([topic], timeout=30)
        while recorder.counts.get(topic, 0) < 100:  # the publisher is heard
            assert pub.poll() is None, pub.stderr.read()
            time.sleep(0.05)
        counts = recorder.stop()
        assert pub.poll() is None, "the publisher stopped before the recorder did"
    finally:
        pub.stdin.close()
        pub.wait(timeout=30)
    assert recorder._thread is not None and not recorder._thread.is_alive()
    with open(out, "rb") as stream:
        reader = make_reader(stream)
        assert reader.get_summary() is not None
        assert sum(1 for _ in reader.iter_messages()) == counts[topic] >= 100


SPIN = 2.0**-8  # [s] of the fake clock per spin


class _Flooded:
    """A recording observer whose every spin delivers one more message and takes 2**-8 s of a
    fake clock (exact in binary): the recorder always has something queued (a publisher faster
    than it)."""

    def __init__(self, recorder, clock: list[float]):
        self.recorder, self.clock, self.spins = recorder, clock, 0
        self.executor = self

    def spin_once(self, timeout_sec: float) -> None:
        self.spins += 1
        if self.spins > 100_000:
            raise AssertionError("the drain does not end while messages keep coming")
        self.clock[0] += SPIN  # [s]
        self.recorder.counts["/flood"] += 1


def test_the_drain_ends_at_its_deadline_while_messages_keep_coming(monkeypatch):
    from ltl_coord_cli.launch import recording

    clock = [100.0]
    monkeypatch.setattr(recording.time, "monotonic", lambda: clock[0])
    recorder = recording.Recorder("unused.mcap")
    recorder.counts["/flood"] = 0
    obs = _Flooded(recorder, clock)
    recorder._drain(obs)
    # one spin per SPIN until DRAIN_MAX has passed
    assert obs.spins == recording.DRAIN_MAX / SPIN
