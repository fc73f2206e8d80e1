"""Exit codes of every ltl-coord process (simulator node, agent node, `ltl-coord` CLI): one table."""

from __future__ import annotations

from enum import IntEnum


class ExitCode(IntEnum):
    OK = 0  # the run finished and every invariant held
    VIOLATION = 1  # an invariant broke (collision, connectivity, active count, hybrid conflict)
    USAGE = 2  # a bad argument, parameter or input file (one error line)
    FAULT = 3  # a process did not answer: an agent timed out, the simulator is gone
    INTERRUPTED = 130  # SIGINT / SIGTERM
