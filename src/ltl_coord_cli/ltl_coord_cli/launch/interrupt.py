"""Ctrl-C while a run is supervised, raised only where the supervision can act on it."""

from __future__ import annotations

import signal
import threading
from typing import Any


class DeferredInterrupt:
    """Ctrl-C (SIGINT) while a run is supervised: the handler only notes it, and `check` raises
    KeyboardInterrupt at the supervision loop's own points. Python's default handler raises it
    wherever the main thread is, also inside rclpy's executor, which it can leave in a state in
    which the observer's shutdown waits for ever. Installed in the main thread only; the previous
    handler is back after `restore` (a second Ctrl-C during the clean-up is noted, not raised)."""

    def __init__(self) -> None:
        self.requested = False
        self._previous: Any = None
        self._installed = threading.current_thread() is threading.main_thread()
        if self._installed:
            self._previous = signal.signal(signal.SIGINT, self._note)

    def _note(self, signum: int, frame: object) -> None:
        self.requested = True

    def check(self) -> None:
        if self.requested:
            raise KeyboardInterrupt

    def restore(self) -> None:
        if self._installed:
            signal.signal(signal.SIGINT, self._previous)
            self._installed = False
