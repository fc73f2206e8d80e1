"""Summary of an MCAP bag (topics, types, counts, duration), as `ros2 bag info` prints it."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from datetime import UTC
from pathlib import Path

# MCAP metadata record in which the recorder names the messages it lost (`lost_messages`: JSON
# topic -> count), written only when it lost some
LOST_METADATA = "ltl_coord_recorder"


def lost_per_topic(lost: dict[str, int]) -> str:
    """`TOPIC n, ...`: what a recorder lost, per topic."""
    return ", ".join(f"{t} {n}" for t, n in sorted(lost.items()))


class BagError(ValueError):
    """The file is missing or not a readable MCAP file."""


@dataclass(frozen=True)
class TopicInfo:
    name: str
    type: str
    count: int
    encoding: str


@dataclass(frozen=True)
class BagInfo:
    path: Path
    size: int  # [bytes]
    start_ns: int
    end_ns: int
    messages: int
    topics: tuple[TopicInfo, ...]
    lost: dict[str, int] = field(default_factory=dict)  # topic -> messages the recorder lost

    @property
    def duration(self) -> float:
        """[s] from the first to the last message (log time)."""
        return max(0, self.end_ns - self.start_ns) / 1e9


def read_bag_info(path: str | Path) -> BagInfo:
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    path = Path(path)
    if path.is_dir():
        raise BagError(f"{path} is a directory; give the .mcap file (e.g. RUN_DIR/run.mcap)")
    if not path.is_file():
        raise BagError(f"{path} does not exist")
    try:
        with open(path, "rb") as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            lost = {
                topic: int(n)
                for record in reader.iter_metadata()
                if record.name == LOST_METADATA
                for topic, n in json.loads(record.metadata.get("lost_messages", "{}")).items()
            }
    except (McapError, ValueError, OSError, EOFError) as exc:
        raise BagError(f"{path} is not a readable MCAP file ({exc})") from None
    if summary is None or summary.statistics is None:
        raise BagError(f"{path} has no MCAP summary section (was the recording finished?)")
    stats = summary.statistics
    topics = []
    for cid, channel in sorted(summary.channels.items(), key=lambda kv: kv[1].topic):
        schema = summary.schemas.get(channel.schema_id)
        topics.append(
            TopicInfo(
                channel.topic,
                schema.name if schema else "",
                stats.channel_message_counts.get(cid, 0),
                channel.message_encoding,
            )
        )
    return BagInfo(
        path,
        path.stat().st_size,
        stats.message_start_time,
        stats.message_end_time,
        stats.message_count,
        tuple(topics),
        lost,
    )


def format_bag_info(info: BagInfo) -> str:
    from datetime import datetime

    def stamp(ns: int) -> str:
        when = datetime.fromtimestamp(ns / 1e9, tz=UTC)
        return f"{when:%b %d %Y %H:%M:%S.%f} UTC ({ns / 1e9:.9f})"

    lines = [
        f"Files:             {info.path.name}",
        f"Bag size:          {info.size / 1024 / 1024:.2f} MiB",
        "Storage id:        mcap",
        f"Duration:          {info.duration:.3f}s",
        f"Start:             {stamp(info.start_ns)}" if info.messages else "Start:             -",
        f"End:               {stamp(info.end_ns)}" if info.messages else "End:               -",
        f"Messages:          {info.messages}",
        "Topic information:",
    ]
    width_t = max((len(t.name) for t in info.topics), default=0)
    width_y = max((len(t.type) for t in info.topics), default=0)
    for t in info.topics:
        lines.append(
            f"  Topic: {t.name:<{width_t}} | Type: {t.type:<{width_y}} | Count: {t.count:>7} | "
            f"Serialization Format: {t.encoding}"
        )
    if info.lost:
        total = sum(info.lost.values())
        lines.append(
            f"Lost by the recorder: {total} ({lost_per_topic(info.lost)}): the bag is incomplete there"
        )
    return "\n".join(lines)
