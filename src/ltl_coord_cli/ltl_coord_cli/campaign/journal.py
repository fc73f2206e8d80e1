"""The campaign's results journal, `<campaign dir>/runs.jsonl`: one fsync'd line per finished run.

Only the campaign's client writes it, a line once the run's outputs (regression scenario, kept run
directory, ROS run directory) are on disk, so every line names a run whose files exist, and a
campaign killed at any moment loses at most the runs still executing. Format (version 1), one JSON
object per line:

- line 1, the header: `{"format": "ltl-coord-campaign-runs", "version": 1, "campaign": {"seed",
  "runs", "duration", "agents", "ros_runs"}, "regressions": DIR}`: what the runs depend on
  (`CampaignOptions`) and where violating scenarios go (an absolute path from `--regressions`, or
  null: `regressions/` in the campaign directory, wherever it is by then);
- `{"session": {"started", "engine"}}` each time a campaign starts or resumes on this directory;
- `{"run": {...}}`: a `RunOutcome` (the fields of campaign.json's `runs_detail` rows);
- `{"ros": {...}}`: a `RosCheck` (the fields of campaign.json's `ros_detail` rows).

A run index appears at most once per kind. A last line without its newline (the client killed while
writing it) is not a result: `open_for_resume` cuts it off and the run executes again.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import IO, Any

from ltl_coord_cli.campaign.ros import RosCheck
from ltl_coord_cli.campaign.run import CampaignOptions, RunOutcome

JOURNAL_FILE = "runs.jsonl"
FORMAT = "ltl-coord-campaign-runs"
VERSION = 1


class JournalError(ValueError):
    """runs.jsonl cannot be read as a campaign journal; the message names the file and line."""


@dataclass(frozen=True)
class Header:
    options: CampaignOptions
    regressions: str | None  # where violating scenarios are saved (None: the campaign directory's)

    def to_json(self) -> dict[str, Any]:
        o = self.options
        return {
            "format": FORMAT,
            "version": VERSION,
            "campaign": {
                "seed": o.seed,
                "runs": o.runs,
                "duration": o.duration,
                "agents": list(o.agents),
                "ros_runs": o.ros_runs,
            },
            "regressions": self.regressions,
        }


@dataclass
class Contents:
    """What a journal holds: its header and the finished runs, by index."""

    header: Header
    runs: dict[int, RunOutcome] = field(default_factory=dict)
    ros: dict[int, RosCheck] = field(default_factory=dict)
    sessions: int = 0
    cut_bytes: int = 0  # length of a half-written last line (not a result)


def _header_of(path: Path, data: Any) -> Header:
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise JournalError(f'{path}:1: not a campaign journal (no "format": "{FORMAT}")')
    if data.get("version") != VERSION:
        raise JournalError(
            f"{path}:1: journal version {data.get('version')!r}, this ltl-coord reads {VERSION}"
        )
    try:
        c = data["campaign"]
        lo, hi = c["agents"]
        options = CampaignOptions(
            int(c["seed"]), int(c["runs"]), float(c["duration"]), (int(lo), int(hi)), int(c["ros_runs"])
        )
        regressions = data["regressions"]
    except (KeyError, TypeError, ValueError) as exc:
        raise JournalError(f"{path}:1: bad header: {type(exc).__name__} {exc}") from None
    if regressions is not None and not isinstance(regressions, str):
        raise JournalError(f'{path}:1: "regressions" must be a path or null, got {regressions!r}')
    return Header(options, regressions)


def read(path: Path) -> Contents:
    """Parse the journal at `path` (JournalError naming the line when it is not one)."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise JournalError(f"cannot read {path}: {exc.strerror}") from None
    cut = 0
    if raw and not raw.endswith(b"\n"):
        cut = len(raw) - (raw.rfind(b"\n") + 1)
        raw = raw[: len(raw) - cut]
    lines = raw.decode("utf-8", errors="replace").splitlines()
    if not lines:
        raise JournalError(f"{path}: empty (no header line)")
    contents: Contents | None = None
    for number, line in enumerate(lines, start=1):
        try:
            data = json.loads(line)
        except json.JSONDecodeError as exc:
            raise JournalError(f"{path}:{number}: not JSON ({exc.msg})") from None
        if contents is None:
            contents = Contents(_header_of(path, data))
            continue
        if not isinstance(data, dict) or len(data) != 1:
            raise JournalError(f'{path}:{number}: expected one of "run", "ros", "session"')
        ((kind, value),) = data.items()
        if kind == "session":
            contents.sessions += 1
            continue
        if kind not in ("run", "ros") or not isinstance(value, dict):
            raise JournalError(f'{path}:{number}: expected one of "run", "ros", "session", got {kind!r}')
        try:
            item = RunOutcome(**value) if kind == "run" else RosCheck(**value)
        except TypeError as exc:
            raise JournalError(f"{path}:{number}: bad {kind} record: {exc}") from None
        table: dict[int, Any] = contents.runs if kind == "run" else contents.ros
        if item.index in table:
            raise JournalError(f"{path}:{number}: {kind} {item.index} a second time")
        if not 0 <= item.index < contents.header.options.runs:
            raise JournalError(f"{path}:{number}: {kind} index {item.index} outside the campaign's runs")
        table[item.index] = item
    assert contents is not None
    contents.cut_bytes = cut
    return contents


def held_runs(path: Path) -> int:
    """The runs the journal at `path` holds on disk (what a stopped campaign kept: a run is kept
    once its line is written, whatever the process did after)."""
    return len(read(path).runs)


def _fsync_dir(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class Journal:
    """The open journal of a campaign: `append` writes one line and fsyncs it."""

    def __init__(self, path: Path, fh: IO[str]) -> None:
        self.path = path
        self._fh = fh

    @classmethod
    def create(cls, path: Path, header: Header) -> Journal:
        """A new journal (FileExistsError if `path` exists: nothing is overwritten)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        fh = open(path, "x", encoding="utf-8")  # noqa: SIM115 (open for the journal's life; `close`)
        journal = cls(path, fh)
        journal._write(header.to_json())
        _fsync_dir(path.parent)
        return journal

    @classmethod
    def open_for_resume(cls, path: Path) -> tuple[Journal, Contents]:
        """The journal at `path` reopened for appending, with what it holds; a half-written last
        line is cut off first."""
        contents = read(path)
        if contents.cut_bytes:
            with open(path, "r+b") as fh:
                fh.truncate(path.stat().st_size - contents.cut_bytes)
                os.fsync(fh.fileno())
        return cls(path, open(path, "a", encoding="utf-8")), contents

    def _write(self, data: dict[str, Any]) -> None:
        self._fh.write(json.dumps(data, allow_nan=False) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def session(self, started: str, engine: str) -> None:
        self._write({"session": {"started": started, "engine": engine}})

    def run(self, outcome: RunOutcome) -> None:
        self._write({"run": asdict(outcome)})

    def ros(self, check: RosCheck) -> None:
        self._write({"ros": asdict(check)})

    def close(self) -> None:
        """Idempotent: a stopped campaign closes it before counting what it holds."""
        self._fh.close()
