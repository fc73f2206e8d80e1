"""The run directory of `ltl-coord run --out DIR`: refused when unsafe, written beside, renamed at the end.

A new (absent or empty) DIR is written in place and holds a `PARTIAL` marker
(`ltl_coord_core.runformat.PARTIAL_MARKER`) until the run finished, so its logs can be followed
live. A non-empty DIR (allowed only with `--overwrite`) stays untouched while the run is written
into `.<name>.partial-<pid>` beside it, with the same marker; `commit` removes the marker and
renames the staging directory over DIR (the old one renamed aside first, then removed). So a run
that dies leaves either the complete old DIR or a clearly marked partial directory, never a mix of
two runs.
"""

from __future__ import annotations

import errno
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from ltl_coord_cli.errors import CliError
from ltl_coord_core.runformat import PARTIAL_MARKER

# errors of writing that the user's choice of --out causes (no space, read-only, no permission)
USER_WRITE_ERRNOS = frozenset(
    {
        errno.ENOSPC,
        errno.EDQUOT,
        errno.EROFS,
        errno.EACCES,
        errno.EPERM,
        errno.ENOTDIR,
        errno.EEXIST,
        errno.EISDIR,
        errno.ENAMETOOLONG,
    }
)


@dataclass(frozen=True)
class StagedRunDir:
    final: Path  # DIR as the user named it
    staging: Path  # where the run is written until `commit`

    def commit(self) -> None:
        """Make the staged run the run directory DIR (atomically replacing an old one)."""
        (self.staging / PARTIAL_MARKER).unlink(missing_ok=True)
        if self.staging == self.final:
            return
        old = None
        if self.final.is_dir() and any(self.final.iterdir()):
            old = self.final.with_name(f".{self.final.name}.old-{os.getpid()}")
            os.replace(self.final, old)
        os.replace(self.staging, self.final)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


def _fail(option: str, path: Path, exc: OSError) -> CliError:
    return CliError(f"{option} {path}: cannot create the run directory: {exc.strerror or exc}")


def stage_run_dir(out: Path, overwrite: bool, option: str = "--out") -> StagedRunDir:
    """Check DIR = `out` and create its staging directory; CliError naming `option` when DIR is a
    file, a non-empty directory without `overwrite`, or cannot be created."""
    if not str(out):
        raise CliError(f"{option}: an empty path is not a run directory")
    if out.exists() or out.is_symlink():
        if not out.is_dir():
            raise CliError(f"{option} {out}: exists and is not a directory")
        if any(out.iterdir()) and not overwrite:
            raise CliError(
                f"{option} {out}: directory is not empty (an earlier run?); pass --overwrite to replace it"
            )
    if not out.name or out.name in (".", ".."):
        raise CliError(f"{option} {out}: name a run directory, not {out.name or '/'!r}")
    fresh = not out.exists() or not any(out.iterdir())
    staging = out if fresh else out.with_name(f".{out.name}.partial-{os.getpid()}")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        if not fresh and staging.exists():
            shutil.rmtree(staging)
        staging.mkdir(mode=0o755, exist_ok=fresh)
        (staging / PARTIAL_MARKER).write_text(
            f"run directory being written by process {os.getpid()}; if this file remains, the run did "
            f"not finish and this directory is incomplete (final name: {out.name})\n",
            encoding="utf-8",
        )
    except OSError as exc:
        raise _fail(option, out, exc) from None
    return StagedRunDir(out, staging)


def write_error(staged: StagedRunDir, exc: OSError) -> CliError | None:
    """A CliError for an OSError the choice of DIR causes while the run is written (None: a bug)."""
    if exc.errno not in USER_WRITE_ERRNOS:
        return None
    return CliError(
        f"--out {staged.final}: writing the run failed: {exc.strerror or exc}; the partial run "
        f"is left in {staged.staging}"
    )
