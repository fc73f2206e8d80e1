"""Remove the Fast DDS shared-memory files that dead processes left in /dev/shm, nothing else.

Fast DDS 2.14 (the shared-memory transport of rmw_fastrtps_cpp) creates, per participant,
- a data segment `fastrtps_<16 hex>` with the lock file `fastrtps_<16 hex>_el`, which the owner
  holds with `flock(LOCK_EX)` for the segment's whole life;
- per listening port `fastrtps_port<N>` with `fastrtps_port<N>_el` (flock LOCK_EX by the port's
  reader; `_sl`, LOCK_SH, when opened shared) and the named semaphore `sem.fastrtps_port<N>_mutex`.
A `kill -9` releases the flocks (the kernel drops them with the process) but leaves the files.

A family (a base name with its `_el`/`_sl` lock files and `sem.<base>_*` semaphores) is removed only
when all of these hold:
1. its name matches exactly `fastrtps_<16 hex>` or `fastrtps_port<digits>` (nothing else is touched);
2. no lock file of the family is flock-held (a live owner or reader holds it; trying
   `flock(LOCK_EX | LOCK_NB)` fails with EWOULDBLOCK);
3. for a port (or any family without a lock file): no live process maps any of its files
   (`/proc/<pid>/maps`) or has one open (`/proc/<pid>/fd`) — writers map a reader's port without
   locking it and keep using that mapping, and port names are reused, so a port still mapped by a
   live peer stays until the peer drops it (its participant lease of the dead one expires). A data
   segment `fastrtps_<16 hex>` is decided by its owner's lock alone: its name is never reused and
   peers that map it (to read the dead writer's buffers) keep their mapping after the unlink;
4. every file of the family was last modified more than `grace` seconds ago (a participant
   starting right now creates the segment a moment before it locks it).
To remove, it takes `flock(LOCK_EX | LOCK_NB)` on each dead family's `_el` file (the lock an owner
holds; a family whose lock is taken meanwhile is kept), re-checks 3 with one fresh scan of /proc
while holding those locks, unlinks the files (the `_el` file last) and releases the locks.

Command line: `python -m ltl_coord_cli.launch.shm_cleanup [--dry-run] [--grace S] [--dir DIR]`.
"""

from __future__ import annotations

import argparse
import errno
import fcntl
import os
import re
import sys
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

SHM_DIR = Path("/dev/shm")
DEFAULT_GRACE = 5.0  # [s]

_BASE = re.compile(r"fastrtps_(?:[0-9a-f]{16}|port[0-9]+)")
_MEMBER = re.compile(rf"(?P<base>{_BASE.pattern})(?P<suffix>|_el|_sl)")
_SEMAPHORE = re.compile(rf"sem\.(?P<base>{_BASE.pattern})_[A-Za-z0-9_]+")
LOCK_SUFFIXES = ("_el", "_sl")


@dataclass
class Family:
    """One Fast DDS object's files in the shm directory."""

    base: str
    files: list[Path] = field(default_factory=list)

    @property
    def lock_files(self) -> list[Path]:
        return [p for p in self.files if p.name in {self.base + s for s in LOCK_SUFFIXES}]


@dataclass(frozen=True)
class CleanupReport:
    removed: tuple[str, ...]  # file names removed
    kept_live: tuple[str, ...]  # family bases kept because a live process holds them
    kept_young: tuple[str, ...]  # family bases kept because they are younger than the grace time


def families(directory: Path = SHM_DIR) -> dict[str, Family]:
    """Fast DDS files grouped by base name; files of any other name are never listed."""
    found: dict[str, Family] = {}
    try:
        names = os.listdir(directory)
    except FileNotFoundError:
        return found
    for name in sorted(names):
        m = _MEMBER.fullmatch(name) or _SEMAPHORE.fullmatch(name)
        if m is None:
            continue
        base = m.group("base")
        found.setdefault(base, Family(base)).files.append(directory / name)
    return found


def is_flock_held(path: Path) -> bool:
    """True when some process holds a flock on `path` (we could not take it exclusively)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except FileNotFoundError:
        return False
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                return True
            raise
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    finally:
        os.close(fd)


def _pids() -> Iterator[int]:
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            yield int(entry)


def paths_in_use(directory: Path = SHM_DIR) -> set[str]:
    """Real paths under `directory` that a live process maps or has open (this process excluded)."""
    prefix = str(directory.resolve()) + "/"
    me = os.getpid()
    used: set[str] = set()
    for pid in _pids():
        if pid == me:
            continue
        try:
            with open(f"/proc/{pid}/maps", encoding="utf-8", errors="replace") as maps:
                for line in maps:
                    at = line.find(prefix)
                    if at >= 0:
                        used.add(line[at:].rstrip("\n").removesuffix(" (deleted)"))
        except OSError:
            pass
        try:
            fds = os.listdir(f"/proc/{pid}/fd")
        except OSError:
            continue
        for fd in fds:
            try:
                target = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if target.startswith(prefix):
                used.add(target)
    return used


def _live(family: Family, used: set[str], mine: Path | None = None) -> bool:
    """See the module doc; `mine`: a lock file this process holds itself (not probed)."""
    if any(is_flock_held(p) for p in family.lock_files if p != mine):
        return True
    if family.lock_files and not family.base.startswith("fastrtps_port"):
        # a data segment: its name is a fresh GUID per participant and only the owner writes it;
        # peers that still map it keep their mapping after the unlink (Fast DDS's own rule)
        return False
    return any(str(p.resolve()) in used for p in family.files)


def _young(family: Family, grace: float, now: float) -> bool:
    for p in family.files:
        try:
            st = p.lstat()
        except FileNotFoundError:
            continue
        if now - st.st_mtime < grace:
            return True
    return False


def _take_guard(family: Family, directory: Path) -> int | bool | None:
    """Hold flock(LOCK_EX) on the family's `_el` file: its fd, None (no `_el`), False (held)."""
    try:
        fd = os.open(directory / f"{family.base}_el", os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except FileNotFoundError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        os.close(fd)
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
            return False
        raise
    return fd


def _remove_all(candidates: list[Family], directory: Path) -> tuple[list[str], list[str]]:
    """Unlink the candidates' files under their owners' locks, re-checked by one fresh scan of
    /proc; returns (removed file names, bases that turned live meanwhile)."""
    guarded: list[tuple[Family, int | None]] = []
    turned_live: list[str] = []
    removed: list[str] = []
    try:
        for family in candidates:
            fd = _take_guard(family, directory)
            if fd is False:
                turned_live.append(family.base)
            else:
                guarded.append((family, fd))
        used = paths_in_use(directory)
        for family, fd in guarded:
            guard = directory / f"{family.base}_el"
            if _live(family, used, mine=guard if fd is not None else None):
                turned_live.append(family.base)
                continue
            for p in [p for p in family.files if p != guard] + [p for p in family.files if p == guard]:
                try:
                    p.unlink()
                    removed.append(p.name)
                except FileNotFoundError:
                    pass
    finally:
        for _family, fd in guarded:
            if fd is not None:
                os.close(fd)
    return removed, turned_live


def cleanup(
    directory: Path = SHM_DIR,
    grace: float = DEFAULT_GRACE,
    dry_run: bool = False,
    only: Iterable[str] | None = None,
) -> CleanupReport:
    """Remove every dead Fast DDS family in `directory` (see the module doc for the rule).

    `only`: restrict to these base names (e.g. the families a known-dead process had).
    """
    found = families(directory)
    if only is not None:
        wanted = set(only)
        found = {b: f for b, f in found.items() if b in wanted}
    used = paths_in_use(directory)
    now = time.time()
    removed: list[str] = []
    kept_live: list[str] = []
    kept_young: list[str] = []
    candidates: list[Family] = []
    for base, family in found.items():
        if _live(family, used):
            kept_live.append(base)
        elif _young(family, grace, now):
            kept_young.append(base)
        elif dry_run:
            removed.extend(p.name for p in family.files)
        else:
            candidates.append(family)
    if candidates:
        gone, turned_live = _remove_all(candidates, directory)
        removed.extend(gone)
        kept_live.extend(turned_live)
    return CleanupReport(tuple(removed), tuple(kept_live), tuple(kept_young))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="shm_cleanup", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--dir", default=str(SHM_DIR), help="shared-memory directory (default /dev/shm)")
    p.add_argument(
        "--grace",
        type=float,
        default=DEFAULT_GRACE,
        help=f"keep families younger than this [s] (default {DEFAULT_GRACE:g})",
    )
    p.add_argument("--dry-run", action="store_true", help="list what would be removed")
    a = p.parse_args(argv)
    report = cleanup(Path(a.dir), a.grace, a.dry_run)
    verb = "would remove" if a.dry_run else "removed"
    print(
        f"shm_cleanup: {verb} {len(report.removed)} files; kept {len(report.kept_live)} live and "
        f"{len(report.kept_young)} young families"
    )
    for name in report.removed:
        print(f"  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
