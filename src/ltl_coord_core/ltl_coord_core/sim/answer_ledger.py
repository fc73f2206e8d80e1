"""Realtime, per agent: what became of each observation the simulator sent, from the step numbers.

Realtime per-step traffic is best-effort (`ltl_coord_ros.qos.per_step`): an observation or the
command answering it may be lost on the link and is never resent. The simulator knows the steps of
the observations it sent to each agent, and every command names the step it answers, so each
observation ends in one of:

- on time: its command arrived before the hold from its step was integrated;
- late: its command arrived after that (the agent, its host or the simulator did not keep up);
- lost: no command of it ever came, and the command of a later observation arrived on time. The
  agent was alive and keeping up, so the observation or its command was lost on the link. Which of
  the two, the commands' count tells (`Command.commands_sent`: the commands the agent's process
  published, this one included): between two commands received with counts c1 < c2 the agent
  answered c2 - c1 - 1 observations whose commands never came (lost commands); the other lost
  observations of that gap never reached it (lost observations: an agent that keeps up answers
  every observation it receives). A command without a count (0) or with one that does not follow
  the last (a restarted process) leaves its gap's losses lost observations;
- skipped: no command of it came, and the command of a later one arrived late: an agent that
  cannot keep up takes only the newest observation (its reader keeps the last one), so the ones
  it never took are overload, not loss;
- open: nothing answered it or a later one yet (the last few at the end of a run).

In the binomial model of independent datagram loss with probability p on each of the two host
links a datagram crosses (sender output, receiver input), an observation is lost (it or its
command) with probability 1 - (1 - p)^4: the observation itself with q = 1 - (1 - p)^2, its command
(the observation received) with (1 - q) q.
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
        self.lost_commands: NDArray[np.int64] = np.zeros(n, np.int64)  # of `lost`: answered, not received
        self._sent: NDArray[np.int64] = np.zeros(n, np.int64)  # count of the last command received
        self.skipped: NDArray[np.int64] = np.zeros(n, np.int64)

    def served(self, row: int, step: int) -> None:
        """The observation of `step` was sent to `row` (again: counted once)."""
        q = self._open[row]
        if not q or q[-1] < step:
            q.append(step)

    @property
    def lost_observations(self) -> NDArray[np.int64]:
        """Per row, of `lost`: the observations that never reached the agent (module doc)."""
        return self.lost - self.lost_commands

    def answered(self, row: int, step: int, late: bool, sent: int = 0) -> int:
        """A command of `row` answering `step` arrived (`late`: after its hold was integrated;
        `sent`: its `commands_sent`); the observations before it still open are now lost (an
        on-time answer) or skipped (a late one). Returns how many were found lost. A step that is
        not open (a repeat, a resend after a restart) changes nothing."""
        previous = int(self._sent[row])
        if sent > previous:
            self._sent[row] = sent
        # commands the agent published between the last one received and this one
        unseen = sent - previous - 1 if sent > previous else 0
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
        self.lost_commands[row] += min(unseen, before)
        return before

    def open(self, row: int) -> int:
        """Observations of `row` nothing has answered yet."""
        return len(self._open[row])

    def forget(self, row: int) -> None:
        """A restarted agent: the observations its former process had open are not its to answer
        (and its new process counts its commands from 1)."""
        self._open[row].clear()
        self._sent[row] = 0
