"""Set-up of a local cluster's worker processes (a Dask preload, `dask_setup`): Ctrl-C is the client's.

The worker processes of `--jobs` share the campaign's terminal, so Ctrl-C reaches them too; they
ignore it and the campaign's client stops them (cancelling their tasks, closing the cluster) after
it has said what the journal holds. Without this each worker would print its own traceback.
"""

from __future__ import annotations

import signal
import threading
from typing import Any


def dask_setup(worker: Any) -> None:
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
