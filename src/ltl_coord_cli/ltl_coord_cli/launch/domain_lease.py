"""Pick a ROS_DOMAIN_ID that no other ltl-coord run or test session on this host is using.

A lease is an exclusive `flock` on `<lock dir>/domain-<id>.lock`, held for the life of the lease
holder (a pytest session, a `run`). The kernel drops the lock when the process dies, so a crashed
holder never blocks an id for ever. A run's discovery server port is leased the same way
(`<lock dir>/port-<port>.lock`, `acquire_port`).

The lock directory is private to the user: `$LTL_COORD_LOCK_DIR`, else
`$XDG_RUNTIME_DIR/ltl-coord-domains`, else `<tmp>/ltl-coord-domains-<uid>`. It must be a real
directory (not a symlink) owned by the user with mode 0700, or the lease refuses to use it. Lock
files are opened with `O_NOFOLLOW` (a planted symlink is refused, never followed) and a file the
lease did not create is never truncated: the holder's PID is written as one fixed-width line
(`PID_LINE` bytes) over the start of a regular file owned by the user, so the file never shrinks
and a file longer than that line (not a lock file) is left as it is.
"""

from __future__ import annotations

import errno
import fcntl
import os
import stat
import tempfile
from dataclasses import dataclass
from pathlib import Path

# Fast DDS maps domain d to UDP ports 7400 + 250*d (+ participant offsets); ids above 232 overflow
# the port range. Ids below 100 are left to people's own ROS setups.
DEFAULT_RANGE = range(100, 200)
PID_LINE = 11  # [bytes] "<pid right-aligned in 10>\n"


class LeaseError(RuntimeError):
    """The lock directory or a lock file is unsafe or unusable; the message names it."""


def _default_dir() -> Path:
    runtime = os.environ.get("XDG_RUNTIME_DIR", "")
    if runtime and Path(runtime).is_dir():
        return Path(runtime) / "ltl-coord-domains"
    return Path(tempfile.gettempdir()) / f"ltl-coord-domains-{os.getuid()}"


def lock_dir() -> Path:
    """The private lock directory, created 0700 if missing; LeaseError if it is unsafe."""
    path = Path(os.environ.get("LTL_COORD_LOCK_DIR") or _default_dir())
    try:
        os.mkdir(path, 0o700)
    except FileExistsError:
        pass
    except OSError as exc:
        raise LeaseError(f"cannot create the domain lock directory {path}: {exc.strerror}") from None
    info = os.lstat(path)
    if stat.S_ISLNK(info.st_mode) or not stat.S_ISDIR(info.st_mode):
        raise LeaseError(f"domain lock directory {path} is not a directory (a symlink?): refusing it")
    if info.st_uid != os.getuid():
        raise LeaseError(
            f"domain lock directory {path} belongs to uid {info.st_uid}, not to you "
            f"(uid {os.getuid()}): refusing it"
        )
    if stat.S_IMODE(info.st_mode) & 0o077:
        raise LeaseError(
            f"domain lock directory {path} has mode {stat.S_IMODE(info.st_mode):o}, "
            "readable or writable by others (must be 700): refusing it"
        )
    return path


@dataclass
class DomainLease:
    domain_id: int
    _fd: int

    def release(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def _open_lock(path: Path) -> tuple[int, bool]:
    """(fd, created) of the lock file, never following a symlink."""
    flags = os.O_RDWR | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0)
    try:
        return os.open(path, flags | os.O_CREAT | os.O_EXCL, 0o600), True
    except FileExistsError:
        pass
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise LeaseError(f"domain lock file {path} is a symlink: refusing it") from None
        raise LeaseError(f"cannot open domain lock file {path}: {exc.strerror}") from None
    info = os.fstat(fd)
    if not stat.S_ISREG(info.st_mode) or info.st_uid != os.getuid():
        os.close(fd)
        raise LeaseError(f"domain lock file {path} is not a regular file of yours: refusing it")
    return fd, False


def _lease_first(kind: str, candidates: range, usable=lambda n: True) -> tuple[int, int] | None:
    """(number, fd) of the first of `candidates` whose lock `<kind>-<n>.lock` is free and that is
    `usable`, locked; None when there is none."""
    directory = lock_dir()
    for n in candidates:
        fd, created = _open_lock(directory / f"{kind}-{n}.lock")
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        if not usable(n):
            os.close(fd)
            continue
        if created or os.fstat(fd).st_size <= PID_LINE:
            os.pwrite(fd, f"{os.getpid():>10}\n".encode(), 0)
        return n, fd
    return None


def acquire_domain_id(candidates: range = DEFAULT_RANGE) -> DomainLease:
    """Lease the first free id of `candidates`; RuntimeError when all are taken."""
    leased = _lease_first("domain", candidates)
    if leased is not None:
        return DomainLease(*leased)
    raise RuntimeError(
        f"every ROS_DOMAIN_ID in {candidates.start}..{candidates.stop - 1} is leased "
        f"by another ltl-coord run on this host (locks in {lock_dir()})"
    )


@dataclass
class PortLease:
    port: int
    _fd: int

    def release(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def acquire_port(candidates: range, free) -> PortLease:
    """Lease the first port of `candidates` that no other ltl-coord run holds and for which
    `free(port)` is true (nothing else listens on it); RuntimeError when there is none."""
    leased = _lease_first("port", candidates, free)
    if leased is not None:
        return PortLease(*leased)
    raise RuntimeError(
        f"every UDP port in {candidates.start}..{candidates.stop - 1} is in use or leased "
        f"by another ltl-coord run on this host (locks in {lock_dir()})"
    )
