"""The campaign directory: a new campaign's, or an interrupted one's to resume.

A new campaign needs a directory without a journal or a report (nothing is overwritten: a
directory that holds one is refused, naming `--resume`). A resumed campaign takes its options from
the journal's header; an option given again must equal it (a different seed, run count, duration,
team size range, ROS run count or regression directory is refused, naming the difference), since
the runs already held were made with the journal's.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ltl_coord_cli.campaign.journal import JOURNAL_FILE, Contents, Header, Journal, JournalError, read
from ltl_coord_cli.campaign.regressions import REGRESSION_SUBDIR
from ltl_coord_cli.campaign.report import REPORT_FILE
from ltl_coord_cli.campaign.run import CampaignOptions
from ltl_coord_cli.errors import CliError

DEFAULT_SEED = 0
DEFAULT_DURATION = 30.0  # [s] sim
DEFAULT_AGENTS = (2, 8)


@dataclass(frozen=True)
class Requested:
    """The campaign options of the command line; None where the option was not given."""

    seed: int | None = None
    runs: int | None = None
    duration: float | None = None
    agents: tuple[int, int] | None = None
    ros_runs: int | None = None
    regressions: str | None = None


def new_campaign(out_dir: Path, requested: Requested) -> tuple[Journal, Contents]:
    """The journal of a new campaign in `out_dir` (CliError when it holds one already)."""
    for name in (JOURNAL_FILE, REPORT_FILE):
        if (out_dir / name).exists():
            raise CliError(
                f"--out {out_dir}: already holds a campaign ({name}); continue it with "
                f"`ltl-coord campaign --resume {out_dir}` or choose another --out"
            )
    if requested.runs is None:
        raise CliError("--runs is required (or --resume DIR to continue a campaign)")
    options = CampaignOptions(
        DEFAULT_SEED if requested.seed is None else requested.seed,
        requested.runs,
        DEFAULT_DURATION if requested.duration is None else requested.duration,
        DEFAULT_AGENTS if requested.agents is None else requested.agents,
        requested.ros_runs or 0,
    )
    header = Header(options, _absolute(requested.regressions))
    try:
        journal = Journal.create(out_dir / JOURNAL_FILE, header)
    except FileExistsError:
        raise CliError(f"--out {out_dir}: {JOURNAL_FILE} appeared meanwhile; not overwritten") from None
    except OSError as exc:
        raise CliError(f"--out {out_dir}: cannot create {JOURNAL_FILE}: {exc.strerror}") from None
    return journal, Contents(header)


def _absolute(path: str | None) -> str | None:
    return str(Path(path).resolve()) if path is not None else None


def regression_dir(out_dir: Path, header: Header) -> Path:
    """Where the campaign in `out_dir` saves its violating scenarios."""
    return Path(header.regressions) if header.regressions is not None else out_dir / REGRESSION_SUBDIR


def _agents_text(agents: tuple[int, int]) -> str:
    return f"{agents[0]}-{agents[1]}" if agents[0] != agents[1] else str(agents[0])


def _regressions_text(path: str | None) -> str:
    return path if path is not None else f"{REGRESSION_SUBDIR}/ in the campaign directory"


def differences(header: Header, requested: Requested) -> list[str]:
    """The options of `requested` that differ from the journal's, in words."""
    o = header.options
    pairs: list[tuple[str, Any, Any, Callable[[Any], str]]] = [
        ("--seed", requested.seed, o.seed, str),
        ("--runs", requested.runs, o.runs, str),
        ("--duration", requested.duration, o.duration, lambda v: f"{v:g}"),
        ("--agents", requested.agents, o.agents, _agents_text),
        ("--ros-runs", requested.ros_runs, o.ros_runs, str),
        ("--regressions", _absolute(requested.regressions), header.regressions, _regressions_text),
    ]
    return [
        f"{flag} {show(given)} (the campaign's is {show(held)})"
        for flag, given, held, show in pairs
        if given is not None and given != held
    ]


def resume_campaign(out_dir: Path, requested: Requested) -> tuple[Journal, Contents]:
    """The journal of the campaign in `out_dir`, reopened; CliError when there is none, it cannot
    be read, or `requested` differs from it."""
    path = out_dir / JOURNAL_FILE
    if not path.is_file():
        raise CliError(f"--resume {out_dir}: no {JOURNAL_FILE} there (not a campaign directory)")
    try:
        contents = read(path)
    except JournalError as exc:
        raise CliError(f"--resume {out_dir}: {exc}") from None
    diff = differences(contents.header, requested)
    if diff:
        raise CliError(f"--resume {out_dir}: {'; '.join(diff)}: a resumed campaign keeps its options")
    return Journal.open_for_resume(path)


def resume_command(out_dir: Path, scheduler: str | None, jobs: int | None) -> str:
    """The command that continues the campaign in `out_dir` on the same engine."""
    engine = f" --scheduler {scheduler}" if scheduler else (f" --jobs {jobs}" if jobs else "")
    return f"ltl-coord campaign --resume {out_dir}{engine}"
