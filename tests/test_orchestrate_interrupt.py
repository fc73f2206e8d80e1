"""Ctrl-C while a run is supervised is noted by the handler and raised at the loop's own points."""

from __future__ import annotations

import os
import signal

import pytest

from ltl_coord_cli.launch.interrupt import DeferredInterrupt


def test_a_sigint_is_noted_then_raised_at_the_check_and_the_old_handler_comes_back():
    before = signal.getsignal(signal.SIGINT)
    interrupt = DeferredInterrupt()
    try:
        interrupt.check()  # nothing yet
        os.kill(os.getpid(), signal.SIGINT)  # no KeyboardInterrupt here, where it arrives
        assert interrupt.requested
        with pytest.raises(KeyboardInterrupt):
            interrupt.check()
    finally:
        interrupt.restore()
    assert signal.getsignal(signal.SIGINT) is before
