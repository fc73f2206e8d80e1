"""Reading a user-named input file with bounds: a regular file only, at most a stated size.

A device (`/dev/zero`), a FIFO or a directory is refused before anything is read (a FIFO is opened
non-blocking so the open itself cannot hang); a file over the limit is refused with the limit in
the message, so no input file can exhaust memory or time before validation starts.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path


class InputFileError(ValueError):
    """The file cannot be used as input: `path` and the `reason` (without the path)."""

    def __init__(self, path: str, reason: str) -> None:
        self.path = path
        self.reason = reason
        super().__init__(f"{path}: {reason}")


def _size_text(size: int) -> str:
    return f"{size / 2**20:g} MiB" if size >= 2**20 else f"{size} bytes"


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "a special file"


def read_input_text(path: str | Path, limit: int) -> str:
    """The UTF-8 text of the regular file `path` of at most `limit` bytes."""
    name = str(path)
    try:
        fd = os.open(name, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise InputFileError(name, exc.strerror or str(exc)) from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise InputFileError(name, f"{_kind(info.st_mode)}, not a regular file")
        if info.st_size > limit:
            raise InputFileError(name, f"{_size_text(info.st_size)}, over the limit of {_size_text(limit)}")
        chunks = []
        total = 0
        while True:  # the file may grow while being read: never read past the limit
            chunk = os.read(fd, min(1 << 16, limit + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
            if total > limit:
                raise InputFileError(name, f"grew over the limit of {_size_text(limit)} while being read")
    except OSError as exc:
        raise InputFileError(name, exc.strerror or str(exc)) from None
    finally:
        os.close(fd)
    try:
        return b"".join(chunks).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputFileError(name, f"not UTF-8 text (byte {exc.start})") from None
