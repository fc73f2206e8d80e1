"""Realtime, per agent: what became of each observation the simulator sent, from the step numbers.

Realtime per-step traffic is best-effort (`ltl_coord_ros.qos.per_step`): an observation or the
command answering it may be lost on the link and is never resent. The simulator knows the steps of
the observations it sent to each agent, and every command names the step it answers, so each
observation ends in one of:

- on time: its command arrived before the hold from its step was integrated;
- late: its command arrived after that (the agent, its host or the simulator did not keep up);
- lost: no command of it ever came, and the command of a later observation arrived on time. The
  agent was alive and keeping up, so the observation or its command was lost on the link (which
  of the two the simulator cannot tell: the agent answers every observation it receives);
- skipped: no command of it came, and the command of a later one arrived late: an agent that
  cannot keep up takes only the newest observation (its reader keeps the last one), so the ones
  it never took are overload, not loss;
- open: nothing answered it or a later one yet (the last few at the end of a run).

In the binomial model of independent datagram loss with probability p on each of the two host
links a datagram crosses (sender output, receiver input), an observation is lost (it or its
command) with probability 1 - (1 - p)^4.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from numpy.typing import NDArray


class AnswerLedger:
    """Per agent row, the steps of the observations sent and not answered yet, and the counts of
    what became of the others (module doc)."""

    def __init__(self, n: int) -> None:
        self._open: list[deque[int]] = [deque() for _ in range(n)]
        self.on_time: NDArray[np.int64] = np.zeros(n, np.int64)
        self.late: NDArray[np.int64] = np.zeros(n, np.int64)
        self.lost: NDArray[np.int64] = np.zeros(n, np.int64)
        self.skipped: NDArray[np.int64] = np.zeros(n, np.int64)

    def served(self, row: int, step: int) -> None:
        """The observation of `step` was sent to `row` (again: counted once)."""
        q = self._open[row]
        if not q or q[-1] < step:
            q.append(step)

    def answered(self, row: int, step: int, late: bool) -> int:
        """A command of `row` answering `step` arrived (`late`: after its hold was integrated);
        the observations before it still open are now lost (an on-time answer) or skipped (a late
        one). Returns how many were found lost. A step that is not open (a repeat, a resend after
        a restart) changes nothing."""
        q = self._open[row]
        before = 0
        while q and q[0] < step:
            q.popleft()
            before += 1
        if q and q[0] == step:
            q.popleft()
            if late:
                self.late[row] += 1
            else:
                self.on_time[row] += 1
        elif before == 0:
            return 0
        if late:
            self.skipped[row] += before
            return 0
        self.lost[row] += before
        return before

    def open(self, row: int) -> int:
        """Observations of `row` nothing has answered yet."""
        return len(self._open[row])

    def forget(self, row: int) -> None:
        """A restarted agent: the observations its former process had open are not its to answer."""
        self._open[row].clear()
