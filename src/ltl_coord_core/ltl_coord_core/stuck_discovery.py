"""When a participant should give up on its discovery and join again with a new one.

Under the Fast DDS discovery server (2.14.5, measured on a 2-core host with both cores busy), in
about one start of sixteen one participant never learns some endpoints of another although the server
holds them: an agent matched the simulator's observation and restore writers but not its control
reader for the whole 60 s start-up, and renewing the agent's writer did not help; the run's
observer missed the simulator's start service the same way, while a participant created at that
moment saw everything at once. A participant in that state is replaced by a new one.

`Patience` decides when: the state has lasted `first` [s] without a break; after each renewal the
next one waits twice as long (a team that is merely slow to start, fifty processes on two cores,
is not churned).
"""

from __future__ import annotations

from dataclasses import dataclass

# [s] the first wait in a team (`team_wait`): at least FIRST_WAIT, PER_PARTICIPANT per participant
# in a larger team, whose discovery is slow rather than stuck (50 agents renewing at 10 s under
# load never started)
FIRST_WAIT = 10.0
PER_PARTICIPANT = 0.5


def team_wait(participants: int) -> float:
    """[s] how long a stuck-looking discovery lasts before the first renewal in a team of
    `participants` DDS participants."""
    return max(FIRST_WAIT, PER_PARTICIPANT * participants)


@dataclass
class Patience:
    first: float  # [s] the stuck state lasts before the first renewal
    renewals: int = 0
    _since: float | None = None  # [s] when the current stuck state began

    @property
    def wait(self) -> float:
        """[s] the stuck state must last before the next renewal."""
        return self.first * 2.0**self.renewals

    def due(self, now: float, stuck: bool) -> bool:
        """True when `stuck` has held since `wait` [s] before `now` (the caller renews; counted)."""
        if not stuck:
            self._since = None
            return False
        if self._since is None:
            self._since = now
        if now - self._since < self.wait:
            return False
        self.renewals += 1
        self._since = None
        return True
