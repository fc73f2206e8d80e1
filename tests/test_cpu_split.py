"""The CPU split of a node process (`ltl_coord_ros.cpu_split`): its parts from scripted clocks,
the wrapping of a node's entities, and, on a real lockstep team, parts that add up to what the
operating system counted for the same processes."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import pytest

from ltl_coord_ros import cpu_split


class Clocks:
    """Scripted process and thread clocks [ns]: `spend(thread=, other=)` advances them."""

    def __init__(self) -> None:
        self.thread = 0
        self.process = 0

    def spend(self, thread: int = 0, other: int = 0) -> None:
        self.thread += thread
        self.process += thread + other


def _split(clocks: Clocks) -> cpu_split.CpuSplit:
    return cpu_split.CpuSplit(
        frozenset({"observation"}), thread_clock=lambda: clocks.thread, process_clock=lambda: clocks.process
    )


def test_the_parts_follow_from_where_the_clocks_advanced():
    clocks = Clocks()
    split = _split(clocks)
    clocks.spend(thread=700, other=300)  # start-up: 1000
    published = []

    def publish(msg):
        clocks.spend(thread=40)
        published.append(msg)

    timed_publish = split.wrap_publish(publish)

    def on_observation(msg):
        clocks.spend(thread=100)  # the project's Python
        timed_publish(msg)
        clocks.spend(thread=10)

    timed = split.wrap_callback(on_observation, per_step=True)
    for k in range(3):
        timed(k)
        clocks.spend(thread=25, other=60)  # executor between callbacks; Fast DDS threads
    split.ended()
    clocks.spend(thread=5, other=2)  # shut-down
    record = split.report("/agent_1/agent")
    assert published == [0, 1, 2]
    assert record["parts_ns"] == {
        "startup": 1000,
        "publish": 3 * 40,
        "python": 3 * 110,
        "executor": 3 * 25,
        "dds_threads": 3 * 60,
        "shutdown": 7,
    }
    assert sum(record["parts_ns"].values()) == record["process_ns"] == clocks.process
    assert (record["publishes"], record["callbacks"], record["marked"]) == (3, 3, True)


def test_the_timers_own_cost_is_the_reads_times_the_cost_of_one():
    """A thread clock that costs 7 ns per read: 3 callbacks with a publish each, 12 reads."""
    reads = [0]

    def clock():
        reads[0] += 7
        return reads[0]

    split = cpu_split.CpuSplit(frozenset({"observation"}), thread_clock=clock, process_clock=lambda: 0)
    publish = split.wrap_publish(lambda m: None)
    callback = split.wrap_callback(lambda: publish(None), per_step=True)
    for _ in range(3):
        callback()
    assert split.read_cost_ns() == 7.0
    assert split.report("n")["timers_ns"] == 12 * 7.0


def test_nothing_is_timed_before_the_first_per_step_message():
    clocks = Clocks()
    split = _split(clocks)

    def resume_timer():
        clocks.spend(thread=50)

    timer = split.wrap_callback(resume_timer, per_step=False)
    timer()  # before the first observation: part of the start-up
    observation = split.wrap_callback(lambda: clocks.spend(thread=20), per_step=True)
    observation()
    timer()
    split.ended()
    parts = split.report("n")["parts_ns"]
    assert parts["startup"] == 50
    assert parts["python"] == 70 and parts["executor"] == 0


def test_a_node_that_never_saw_a_step_reports_its_whole_cpu_as_start_up():
    clocks = Clocks()
    split = _split(clocks)
    clocks.spend(thread=30, other=12)
    split.ended()
    record = split.report("n")
    assert not record["marked"]
    assert record["parts_ns"]["startup"] == 42
    assert sum(record["parts_ns"].values()) == 42


class FakeEntity(SimpleNamespace):
    pass


class FakeNode:
    """The surface `instrument` wraps: entity lists and create_* methods."""

    def __init__(self) -> None:
        self.publishers = [FakeEntity(publish=lambda m: None)]
        self.subscriptions = [
            FakeEntity(topic_name="/agent_1/observation", callback=lambda m: None),
            FakeEntity(topic_name="/events", callback=lambda m: None),
        ]
        self.timers = [FakeEntity(callback=lambda: None)]
        self.services = []

    def create_publisher(self, *args, **kwargs):
        return FakeEntity(publish=lambda m: None)

    def create_subscription(self, msg_type, topic, callback, *args, **kwargs):
        return FakeEntity(topic_name=topic, callback=callback)

    def create_timer(self, period, callback, *args, **kwargs):
        return FakeEntity(callback=callback)

    def create_service(self, srv_type, name, callback, *args, **kwargs):
        return FakeEntity(callback=callback)


def test_instrument_wraps_every_entity_and_the_later_ones():
    clocks = Clocks()
    split = _split(clocks)
    node = FakeNode()
    cpu_split.instrument(node, split)
    node.subscriptions[1].callback(None)  # /events: not a per-step topic
    assert split.mark is None
    node.subscriptions[0].callback(None)  # the observation: the mark
    assert split.mark is not None
    node.publishers[0].publish(None)
    node.timers[0].callback()
    late_pub = node.create_publisher("T", "control", 10)
    late_pub.publish(None)
    node.create_timer(0.1, lambda: None).callback()
    node.create_service("S", "start", lambda req, resp: resp).callback(1, 2)
    assert split.publishes == 2
    assert split.callbacks == 1 + 1 + 1 + 1


def test_reports_of_another_format_are_refused(tmp_path):
    (tmp_path / "x.json").write_text(json.dumps({"format": "something", "version": 1}))
    with pytest.raises(ValueError, match=r"x\.json"):
        cpu_split.read_reports(tmp_path)


@pytest.mark.integration
def test_a_lockstep_team_reports_parts_that_add_up_to_what_the_os_counted():
    """Six processes of the paper team, 60 s simulated: each reports, every part is >= 0, and the
    sum of all parts is within 5 % of the CPU the operating system counted for them (what is
    missing is each interpreter's exit after its report)."""
    from ltl_coord_cli.bench import cpu_parts
    from ltl_coord_cli.bench.team_run import load, lockstep_run_with_cpu

    scenario = load(None)
    with cpu_parts.reporting() as directory:
        run = lockstep_run_with_cpu(scenario, 60.0, "serialized", authenticate=True)
        reports = cpu_split.read_reports(Path(directory))
        summary = cpu_parts.summarize(Path(directory), run["steps"])
    assert run["ok"], run
    assert sorted(r["node"] for r in reports) == [f"/agent_{i}/agent" for i in range(1, 6)] + ["/simulator"]
    assert all(r["marked"] for r in reports)
    for r in reports:
        assert all(v >= 0 for v in r["parts_ns"].values()), r
        assert sum(r["parts_ns"].values()) == r["process_ns"]
    # every step: each agent answers once, the simulator takes each command and publishes each observation
    assert summary["publishes_per_step"] >= 10 and summary["callbacks_per_step"] >= 10
    counted = run["cpu_us_per_step"]
    assert summary["parts_total_us"] <= counted
    assert summary["parts_total_us"] >= 0.95 * counted, (summary, counted)


def test_a_report_without_every_part_is_refused(tmp_path):
    record = _split(Clocks()).report("/simulator")
    del record["parts_ns"]["shutdown"]
    (tmp_path / "simulator-1.json").write_text(json.dumps(record))
    with pytest.raises(ValueError, match=r"simulator-1\.json: parts_ns must hold exactly"):
        cpu_split.read_reports(tmp_path)
