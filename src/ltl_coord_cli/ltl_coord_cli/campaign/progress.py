"""The campaign's progress line on stderr: done / total, runs per minute, violations so far, ETA.

On a terminal the line is redrawn in place every `TTY_PERIOD` seconds; otherwise (a log file, a
pipe) one line is printed every `LOG_PERIOD` seconds. Lines about single runs (a violation, an
error, a ROS comparison) and about the cluster (a worker lost) are printed as they happen, on lines
of their own, and the progress line is drawn again below them.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import IO

TTY_PERIOD = 2.0  # [s] wall between two redraws on a terminal
LOG_PERIOD = 60.0  # [s] wall between two lines when stderr is not a terminal
CLEAR = "\r\x1b[K"  # carriage return, erase to the end of the line


def duration_text(seconds: float) -> str:
    s = round(seconds)
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


class Progress:
    """Counts finished runs and prints the progress line when it is due (`tick`)."""

    def __init__(
        self,
        total: int,
        already: int,
        violations: int = 0,
        errors: int = 0,
        stream: IO[str] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.period = TTY_PERIOD if self.tty else LOG_PERIOD
        self.clock = clock
        self.total = total
        self.done = already
        self.session_done = 0
        self.violations = violations
        self.errors = errors
        self.workers: int | None = None
        self.start = clock()
        self.last = self.start
        self._drawn = False

    def run_finished(self, violated: bool, error: bool) -> None:
        self.done += 1
        self.session_done += 1
        self.violations += int(violated)
        self.errors += int(error)

    def line(self) -> str:
        elapsed = self.clock() - self.start
        rate = self.session_done / elapsed * 60.0 if elapsed > 0 else 0.0  # [runs/min]
        remaining = self.total - self.done
        eta = duration_text(remaining / rate * 60.0) if rate > 0 else "n/a"
        workers = f", {self.workers} workers" if self.workers is not None else ""
        return (
            f"campaign: {self.done} / {self.total} runs, {rate:.1f} runs/min, {self.violations} violating, "
            f"{self.errors} errors{workers}, ETA {eta}"
        )

    def tick(self, force: bool = False) -> None:
        now = self.clock()
        if not force and now - self.last < self.period:
            return
        self.last = now
        if self.tty:
            self.stream.write(CLEAR + self.line())
            self._drawn = True
        else:
            self.stream.write(self.line() + "\n")
        self.stream.flush()

    def say(self, text: str) -> None:
        """A line of its own (above the progress line on a terminal)."""
        if self.tty and self._drawn:
            self.stream.write(CLEAR)
            self._drawn = False
        self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        """The final progress line, ended."""
        if self.tty:
            self.stream.write(CLEAR + self.line() + "\n")
            self._drawn = False
        else:
            self.stream.write(self.line() + "\n")
        self.stream.flush()
