"""Pick a ROS_DOMAIN_ID that no other ltl-coord run or test session on this host is using.

A lease is an exclusive `flock` on `<lock dir>/domain-<id>.lock`, held for the life of the lease
holder (a pytest session, a `run`). The kernel drops the lock when the process dies, so a crashed
holder never blocks an id for ever.
"""

from __future__ import annotations

import fcntl
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

# Fast DDS maps domain d to UDP ports 7400 + 250*d (+ participant offsets); ids above 232 overflow
# the port range. Ids below 100 are left to people's own ROS setups.
DEFAULT_RANGE = range(100, 200)


def lock_dir() -> Path:
    path = Path(os.environ.get("LTL_COORD_LOCK_DIR", Path(tempfile.gettempdir()) / "ltl-coord-domains"))
    path.mkdir(parents=True, exist_ok=True)
    return path


@dataclass
class DomainLease:
    domain_id: int
    _fd: int

    def release(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def acquire_domain_id(candidates: range = DEFAULT_RANGE) -> DomainLease:
    """Lease the first free id of `candidates`; RuntimeError when all are taken."""
    directory = lock_dir()
    for domain_id in candidates:
        fd = os.open(directory / f"domain-{domain_id}.lock", os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        return DomainLease(domain_id, fd)
    raise RuntimeError(f"every ROS_DOMAIN_ID in {candidates.start}..{candidates.stop - 1} is leased "
                       f"by another ltl-coord run on this host (locks in {directory})")
