"""Record every topic of a live team to a ROS 2 bag in MCAP format (the rosbag2 default on Jazzy).

`Recorder(out_path, domain)` joins the team's domain with a hidden node in its own rclpy context,
discovers topics every `discovery_period` seconds and subscribes to each new one (raw CDR
bytes, no re-serialisation) with a QoS compatible with its publishers (ros2cli/rosbag2 rule:
reliable and transient-local only if every publisher offers it, so `/events` and `plan`
histories are recorded). The file follows the MCAP `ros2` profile as rosbag2 writes it: schema = full `.msg`
definition with dependencies (encoding `ros2msg`), message encoding `cdr`, channel metadata
`offered_qos_profiles` (rosbag2 version-9 YAML of the publishers' profiles) and
`topic_type_hash`; log time = receipt time, publish time = the publisher's source timestamp
[ns since the epoch]. Readable by `ros2 bag info FILE`, Foxglove and `mcap_ros2`.

Messages the DDS layer reports lost to a recording subscription (its `message_lost` event: a
reliable writer's KEEP_LAST history replaced them before they reached the recorder) are counted per
topic (`Recorder.lost`) and written into the file's metadata `ltl_coord_recorder` (`lost_messages`,
JSON topic -> count), so a bag that is not complete says so.

    with Recorder(run_dir / "run.mcap", domain=42) as rec:   # starts a background thread
        rec.wait_for_topics(["/events", "/clock"], timeout=10)
        ...                                                   # the run
    print(rec.counts)                                         # topic -> messages written
"""

from __future__ import annotations

import json
import os
import threading
import time
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

from ltl_coord_cli.launch.ros_graph import compatible_qos
from ltl_coord_cli.outputs.bag_info import LOST_METADATA, lost_per_topic
from ltl_coord_ros.msg_definition import MsgDefinitionError, full_definition

if TYPE_CHECKING:
    from rclpy.subscription import Subscription

INFINITE_NS = 2**63 - 1  # RMW_DURATION_INFINITE [ns]
DRAIN_QUIET = 0.3  # [s] without a message before a stopping recorder closes its file
# [s] at most that long draining: a live team never falls quiet (a recording stopped by hand
# takes this long more), a finished run's backlog on a loaded host takes a fraction of it
DRAIN_MAX = 2.0
# [s] the recording thread has to open its file after `start`, and to finish it after `stop` (the
# drain, the file's summary and the node's teardown took 0.6-2.2 s with the paper team live and
# both cores busy)
THREAD_TIMEOUT = 60.0
READER_DEPTH = 20000  # samples queued per topic while the recorder catches up (bursts, load)


class RecorderStuck(RuntimeError):
    """The recording thread did not end after `Recorder.stop`: its file is incomplete."""


def _rmw_time(duration) -> dict[str, int]:
    ns = int(duration.nanoseconds)
    if ns <= 0 or ns >= INFINITE_NS:
        ns = 0 if ns <= 0 else INFINITE_NS
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def offered_qos_yaml(publisher_infos) -> str:
    """The publishers' profiles as rosbag2 (metadata version >= 9) serialises `offered_qos_profiles`."""
    import yaml

    profiles = []
    for info in publisher_infos:
        p = info.qos_profile
        profiles.append(
            {
                "history": p.history.name.lower(),
                "depth": int(p.depth),
                "reliability": p.reliability.name.lower(),
                "durability": p.durability.name.lower(),
                "deadline": _rmw_time(p.deadline),
                "lifespan": _rmw_time(p.lifespan),
                "liveliness": p.liveliness.name.lower(),
                "liveliness_lease_duration": _rmw_time(p.liveliness_lease_duration),
                "avoid_ros_namespace_conventions": bool(p.avoid_ros_namespace_conventions),
            }
        )
    return yaml.safe_dump(profiles, sort_keys=False, default_flow_style=False) if profiles else ""


def _type_hash(publisher_infos) -> str:
    for info in publisher_infos:
        h = getattr(info, "topic_type_hash", None)
        if h is not None and getattr(h, "version", -1) == 1:
            return "RIHS01_" + bytes(h.value).hex()
    return ""


class Recorder:
    """Background recorder of all (or the given) topics into one MCAP file."""

    def __init__(
        self,
        out_path: str | Path,
        domain: int | None = None,
        topics: Iterable[str] | None = None,
        discovery_period: float = 0.2,
    ):
        self.out_path = Path(out_path)
        self.domain = domain
        self.only = set(topics) if topics is not None else None
        self.discovery_period = discovery_period
        self.counts: dict[str, int] = {}
        self.lost: dict[str, int] = {}  # topic -> messages the DDS layer reported lost to us
        self.skipped: dict[str, str] = {}  # topic -> why it is not recorded
        self._channels: dict[str, int] = {}
        self._subscriptions: dict[str, Subscription] = {}
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        self._lock = threading.Lock()

    # ---------------------------------------------------------------- lifecycle
    def start(self) -> None:
        self._thread = threading.Thread(target=self._main, name="ltl-coord-recorder", daemon=True)
        self._thread.start()
        if not self._ready.wait(THREAD_TIMEOUT):
            raise RecorderStuck(f"recorder: {self.out_path} was not opened within {THREAD_TIMEOUT:g} s")
        if self._error is not None:
            raise self._error

    def stop(self) -> dict[str, int]:
        """Drain, close the file; the message count per topic. Returns once the file is finished
        (the drain is bounded by `DRAIN_MAX`); RecorderStuck when the recording thread has not
        ended within `THREAD_TIMEOUT` [s] (the file is then incomplete)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(THREAD_TIMEOUT)
            if self._thread.is_alive():
                raise RecorderStuck(
                    f"recorder: {self.out_path} was not finished within {THREAD_TIMEOUT:g} s of the "
                    "stop; the file is incomplete"
                )
        if self._error is not None:
            raise self._error
        return dict(self.counts)

    def __enter__(self) -> Recorder:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def wait_for_topics(self, names: Iterable[str], timeout: float) -> bool:
        """True once each topic has a recording subscription matched to a publisher."""
        wanted = list(names)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                subs = dict(self._subscriptions)
            if all(n in subs and subs[n].get_publisher_count() > 0 for n in wanted):
                return True
            time.sleep(0.05)
        return False

    # ---------------------------------------------------------------- recording thread
    def _main(self) -> None:
        from mcap.writer import CompressionType, Writer

        from ltl_coord_cli.launch.ros_graph import observer

        try:
            self.out_path.parent.mkdir(parents=True, exist_ok=True)
            with open(self.out_path, "wb") as stream, observer(self.domain, "ltl_coord_recorder") as obs:
                writer = Writer(stream, compression=CompressionType.ZSTD)
                writer.start(profile="ros2", library="ltl-coord recorder (mcap python)")
                writer.add_metadata("rosbag2", {"ROS_DISTRO": os.environ.get("ROS_DISTRO", "jazzy")})
                self._ready.set()
                next_discovery = 0.0
                while not self._stop.is_set():
                    now = time.monotonic()
                    if now >= next_discovery:
                        self._discover(obs, writer)
                        next_discovery = now + self.discovery_period
                    obs.executor.spin_once(timeout_sec=0.02)
                self._drain(obs)
                if self.lost:
                    lost = json.dumps(self.lost, sort_keys=True)
                    writer.add_metadata(LOST_METADATA, {"lost_messages": lost})
                writer.finish()
        except BaseException as exc:  # reported to the caller by start()/stop()
            self._error = exc
            self._ready.set()

    def _drain(self, obs) -> None:
        """What arrived before `stop`: the callbacks until none has run for `DRAIN_QUIET` [s]
        (the publishers of a finished run send nothing more; a fixed wait lost the last steps of
        a lockstep run on a loaded host: under load the queued callbacks take longer than it),
        at most `DRAIN_MAX` [s]."""
        last = -1
        quiet_since = time.monotonic()
        deadline = quiet_since + DRAIN_MAX
        while True:
            obs.executor.spin_once(timeout_sec=0.02)
            now = time.monotonic()
            seen = sum(self.counts.values()) + sum(self.lost.values())
            if seen != last:
                last, quiet_since = seen, now
            # the deadline holds also while messages keep coming (a live team, another publisher)
            if now - quiet_since >= DRAIN_QUIET or now >= deadline:
                return

    def _discover(self, obs, writer) -> None:
        from rclpy.event_handler import SubscriptionEventCallbacks

        from ltl_coord_cli.outputs.message_dict import get_message_class

        for topic, types in obs.topics():
            if topic in self._subscriptions or topic in self.skipped:
                continue
            if self.only is not None and topic not in self.only:
                continue
            publishers = obs.publishers(topic)
            if not publishers:
                continue
            if len(types) != 1:
                self.skipped[topic] = f"several types {types}"
                continue
            type_name = types[0]
            try:
                cls = get_message_class(type_name)
                definition = full_definition(type_name)
            except (ValueError, MsgDefinitionError) as exc:
                self.skipped[topic] = str(exc)
                continue
            schema_id = writer.register_schema(type_name, "ros2msg", definition.encode("utf-8"))
            metadata = {"offered_qos_profiles": offered_qos_yaml(publishers)}
            type_hash = _type_hash(publishers)
            if type_hash:
                metadata["topic_type_hash"] = type_hash
            channel = writer.register_channel(topic, "cdr", schema_id, metadata)
            self.counts[topic] = 0

            on_message = self._writer_callback(writer, topic, channel)
            profile = compatible_qos(publishers, depth=READER_DEPTH)
            events = SubscriptionEventCallbacks(message_lost=self._lost_callback(topic))
            sub = obs.node.create_subscription(
                cls, topic, on_message, profile, raw=True, event_callbacks=events
            )
            with self._lock:
                self._subscriptions[topic] = sub

    def _lost_callback(self, topic: str):
        def on_lost(info) -> None:
            self.note_lost(topic, int(info.total_count_change))

        return on_lost

    def note_lost(self, topic: str, count: int) -> None:
        """`count` more messages of `topic` lost before they reached the recorder."""
        if count > 0:
            self.lost[topic] = self.lost.get(topic, 0) + count

    def lost_report(self) -> str | None:
        """One line naming what the recorder lost, or None when the bag holds everything it was sent."""
        if not self.lost:
            return None
        return (
            f"the recorder lost {sum(self.lost.values())} messages ({lost_per_topic(self.lost)}): it "
            "fell behind the publishers' history; "
            f"{self.out_path} is incomplete there"
        )

    def _writer_callback(self, writer, topic: str, channel: int):
        # two required parameters: rclpy then passes the MessageInfo (source timestamp)
        def on_message(data, info):
            log_time = time.time_ns()
            publish_time = int(info.get("source_timestamp") or log_time) if info else log_time
            self.counts[topic] += 1
            writer.add_message(channel, log_time, data, publish_time, sequence=self.counts[topic])

        return on_message


def team_topics(agent_ids: Iterable[int]) -> list[str]:
    """Every topic a distributed run publishes (see `ltl_coord_ros.qos`)."""
    names = ["/clock", "/events", "/team/poses", "/team/markers", "/monitor"]
    for aid in agent_ids:
        names += [f"/agent_{aid}/{t}" for t in ("observation", "state", "control", "status", "plan")]
    return names


def start_run_recording(
    out_path: str | Path, domain: int, agent_ids: Iterable[int], timeout: float = 30.0
) -> Recorder:
    """A started Recorder whose subscriptions to every team topic are matched (call it once the
    nodes are up and before sim time starts, so the bag holds every step). RuntimeError naming
    the topics still unmatched after `timeout` [s]."""
    recorder = Recorder(out_path, domain)
    recorder.start()
    wanted = team_topics(agent_ids)
    if not recorder.wait_for_topics(wanted, timeout):
        with recorder._lock:
            subs = dict(recorder._subscriptions)
        missing = [t for t in wanted if t not in subs or subs[t].get_publisher_count() == 0]
        recorder.stop()
        raise RuntimeError(f"recorder: no publisher matched within {timeout:g} s on " + ", ".join(missing))
    return recorder
