"""Realtime overload rules of the simulator, without ROS: what it does when the team cannot answer
at the pace of the wall clock.

- `HeldAgeBound`: a held command has a bounded age. At t_k the command of agent i answers the
  observation of t_j <= t_k; when t_k - t_j exceeds the bound the simulator applies the agent's
  passive, zero-force command instead (what the agent's own watchdog commands) and counts it.
- `CommandWindow`: per agent, over the last seconds of wall time, how many observations it was
  served (each agent at its own sample times, `team_session`), how many of them its command did
  not answer before the next hold was integrated (missing), how many commands arrived after their
  step (late), how many arrived at all, and how many observations were found lost (no command of
  theirs ever came, and the command of a later one arrived on time: `AnswerLedger`).
- `RealtimePace`: the sim time the wall clock asks for, at a rate that may be lowered during the
  run, with the history of rate changes (the real-time factor reported is the one that happened).
- `OverloadGuard`: the three together with an injected clock; `check` gives the response to an
  overloaded team: `slow` lowers the rate to what the slow agents are measured to answer, and
  raises it again (never above the requested rate, nor 90% of the lowest rate that overloaded) once
  the team keeps up (under 5% missing for a full window, not counting the samples lost on the
  link); `stop` ends the run naming the slow agents. An agent is behind when it misses more than
  `RESPONSE_THRESHOLD` of the observations it was served since the last rate change, not counting
  those found lost on the link (decided once per `MIN_DECISION_STEPS` periods of sim time; before
  the window since the start or the change spans `WINDOW`, only an agent far behind, missing more
  than `FAR_BEHIND_THRESHOLD`, is responded to: a short stall is not); the user is warned above
  `SHARE_THRESHOLD`. A missing command whose successor arrived on time is
  loss, not a slow agent (`AnswerLedger`): an agent that misses as many but only by loss is not
  overloaded, a lower rate would not bring its samples back, so the rate stays and the user is
  told (`Lossy`). Over a lossy link (best-effort realtime traffic) that is the common case; an
  agent that cannot keep up answers late, and what it misses is not shown lost.

An agent that sent nothing in the last `SILENCE` seconds of wall time is silent, not slow (a dead
process, a cut link): lowering the rate would not bring it back, so no decision is taken while an
agent is silent, and the next window starts after it (its silence is not held against it once it
answers again); its held command expires meanwhile and the step-timeout rule names it if it stays
silent. An agent that is only slow answers some of its observations in any such stretch.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

OVERLOAD_RESPONSES = ("slow", "stop")
# `slow` keeps the run going and safe (the rate follows what the team answers) and is what a user
# who asked for "as fast as it goes" wants; `stop` is for runs that are only worth the requested rate.
DEFAULT_RESPONSE = "slow"
SHARE_THRESHOLD = 0.05  # [1] share of missing commands above which the user is warned
# [1] an agent missing more than this share of the steps is behind: `slow` / `stop` respond. Above
# the warning's 5%: a pause of the simulator process on a loaded host (0.1-0.2 s wall, every
# agent misses the steps it catches up) is a few percent of a window and needs no response; a team
# that cannot keep up misses most steps (the paper team at rate 4 on a loaded 2-core host: 67-100%)
RESPONSE_THRESHOLD = 0.2
# [1] ... and one missing more than this share is far behind: answered at the first decision. An
# agent behind by less is answered only once the window since the start (or the last rate change)
# spans `WINDOW`: a process that stalls for a tenth or two of a second early in a run misses 20-40%
# of the first `MIN_DECISION_STEPS` steps and then keeps up, and a rate lowered for that would be
# held below the requested one for the rest of the run (`RAISE_CEILING`)
FAR_BEHIND_THRESHOLD = 0.5
WINDOW = 2.0  # [s] wall: the shares cover this much of the past
BUCKET = 0.1  # [s] wall: granularity of the window
# steps integrated between two decisions (and since the last rate change): a few tenths of a
# second of sim time, so a team far behind is caught before it moved far on held or zero commands
MIN_DECISION_STEPS = 50
DECREASE_MAX = 0.7  # [1] a slow-down lowers the rate at least to this fraction of the current one
DECREASE_MIN = 0.1  # [1] ... and at most to this fraction in one decision
# [1] the new rate asks for at most this fraction of the steps/s the slowest agent answered: its
# answer must come within the period (the tick comes at the due time), with room for jitter
ANSWER_MARGIN = 0.6
INCREASE = 1.25  # [1] factor of a raise after a full window without overload
RAISE_CEILING = 0.9  # [1] a raise stays below this fraction of the lowest rate that overloaded
RATE_FLOOR_FRACTION = 1.0 / 64.0  # [1] the lowest rate `slow` uses, a fraction of the requested one
# [1/s] ... but not fewer steps per second than this (unless the requested rate asks for fewer):
# slower, an agent's commands would come further apart than the step timeout and its watchdog allow
FLOOR_STEPS_PER_SECOND = 2.0
# [s] wall: an agent with no command in this long is silent, not slow (5 buckets; a slow agent
# answers in bursts, and a pause of a loaded host's scheduler is a tenth of a second or two)
SILENCE = 0.5
HELD_AGE_MAX = 0.05  # [s] sim: the longest a command is held before it expires (5 periods of 0.01 s)

BoolArray = NDArray[np.bool_]
FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Int8Array = NDArray[np.int8]


@dataclass(frozen=True)
class HeldAgeBound:
    """Held commands older than `max_age_steps` steps are replaced by the passive zero command."""

    max_age_steps: int

    @classmethod
    def of(cls, max_age: float, period: float) -> HeldAgeBound:
        """From the bound [s] sim and the control period T [s]: whole periods, at least 0."""
        if not (math.isfinite(max_age) and max_age >= 0):
            raise ValueError(f"held command age bound must be >= 0 s, got {max_age!r}")
        return cls(math.floor(max_age / period + 1e-9))

    def expired(self, cmd_step: IntArray, k: int) -> BoolArray:
        """Rows whose held command (of step `cmd_step[r]`, -1 = none yet) is too old at step `k`
        (steps of T: the regular grid)."""
        return (k - cmd_step) > self.max_age_steps

    def expired_at(self, cmd_t_ns: IntArray, t_ns: int, period_ns: int) -> BoolArray:
        """Rows whose held command (answering the observation of `cmd_t_ns[r]` [ns]; -T = none
        yet) is too old at `t_ns` [ns]: its age is over `max_age_steps` periods of `period_ns`."""
        return (t_ns - cmd_t_ns) > self.max_age_steps * period_ns

    def apply(self, u: FloatArray, modes: Int8Array, expired: BoolArray) -> tuple[FloatArray, Int8Array]:
        """Copies of the held `u` (N, 3) [N] and `modes` (N,) with the expired rows passive and zero."""
        u_out = u.copy()
        m_out = modes.copy()
        u_out[expired] = 0.0
        m_out[expired] = 0
        return u_out, m_out


def _zeros(n: int) -> IntArray:
    return np.zeros(n, np.int64)


@dataclass
class _Bucket:
    start: float  # [s] wall
    steps: int
    missing: IntArray
    late: IntArray
    arrivals: IntArray
    served: IntArray
    lost: IntArray
    sim: float = 0.0  # [s] sim integrated

    @classmethod
    def empty(cls, start: float, n: int) -> _Bucket:
        return cls(start, 0, _zeros(n), _zeros(n), _zeros(n), _zeros(n), _zeros(n))


@dataclass(frozen=True)
class WindowStats:
    """Counts over `span` [s] of wall time: `steps` (holds) integrated over `sim` [s] of sim time;
    per agent row `served` (observations it was served whose next hold was integrated), `missing`
    (those its command did not answer by then), `late` (commands that arrived after their step),
    `arrivals` (commands received, late ones included) and `lost` (observations found lost on the
    link, when the on-time command of a later one arrived)."""

    span: float
    steps: int
    missing: IntArray
    late: IntArray
    arrivals: IntArray
    served: IntArray
    lost: IntArray
    sim: float = 0.0

    @property
    def expected(self) -> int:
        """Commands the served observations needed (one per agent per observation)."""
        return int(self.served.sum())

    @property
    def missing_share(self) -> float:
        return float(self.missing.sum()) / self.expected if self.expected else 0.0

    @property
    def late_share(self) -> float:
        return float(self.late.sum()) / self.expected if self.expected else 0.0

    def agent_missing_share(self) -> FloatArray:
        """Per row, the share of its served observations without a command of its own [1]."""
        served = np.maximum(self.served, 1)
        return np.where(self.served > 0, self.missing / served, 0.0)

    def agent_lost_share(self) -> FloatArray:
        """Per row, the share of its served observations found lost on the link [1]."""
        served = np.maximum(self.served, 1)
        return np.where(self.served > 0, self.lost / served, 0.0)

    def agent_overload_share(self) -> FloatArray:
        """Per row, the share of its served observations without a command of its own that were
        not found lost on the link (late, skipped, not answered yet) [1]."""
        served = np.maximum(self.served, 1)
        return np.where(self.served > 0, np.maximum(self.missing - self.lost, 0) / served, 0.0)

    @property
    def overload_share(self) -> float:
        """The team's share of missing commands not found lost on the link [1]."""
        expected = self.expected
        return float(np.maximum(self.missing - self.lost, 0).sum()) / expected if expected else 0.0


class CommandWindow:
    """Missing, late and received commands per agent over the last `window` [s] of wall time, in
    buckets of `bucket` [s]; `cut` starts a new bucket (a rate change: later stats can leave out
    what came before)."""

    def __init__(self, n: int, window: float = WINDOW, bucket: float = BUCKET) -> None:
        if not (window > 0 and 0 < bucket <= window):
            raise ValueError(f"need 0 < bucket <= window, got bucket {bucket!r}, window {window!r}")
        self.n = n
        self.window = window
        self.bucket = bucket
        self._buckets: deque[_Bucket] = deque()

    def _current(self, now: float) -> _Bucket:
        b = self._buckets[-1] if self._buckets else None
        if b is None or now >= b.start + self.bucket:
            b = _Bucket.empty(now, self.n)
            self._buckets.append(b)
        while self._buckets[0].start < now - self.window - self.bucket:
            self._buckets.popleft()
        return b

    def cut(self, now: float) -> None:
        """The next counts go to a bucket that starts at `now`."""
        self._buckets.append(_Bucket.empty(now, self.n))
        self._current(now)

    def step(
        self, now: float, missing: BoolArray, served: BoolArray | None = None, hold: float = 0.0
    ) -> None:
        """One integrated hold of `hold` [s] sim; `served` (N,): rows observed at its start (None:
        every row), `missing` (N,): those of them without a command of that step."""
        b = self._current(now)
        b.steps += 1
        b.sim += hold
        if served is None:
            b.served += 1
            b.missing += missing
        else:
            b.served += served
            b.missing += missing & served

    def arrival(self, now: float, row: int, late: bool, lost: int = 0) -> None:
        """A command of row `row` arrived (`late`: after its step was integrated); `lost`: the
        observations before it it shows were lost on the link."""
        b = self._current(now)
        b.arrivals[row] += 1
        b.lost[row] += lost
        if late:
            b.late[row] += 1

    def first_served(self, now: float) -> FloatArray:
        """[s] wall per row: the start of the oldest bucket within the window that served it
        (inf: none did)."""
        out = np.full(self.n, math.inf)
        for b in self._buckets:
            if b.start >= now - self.window:
                out = np.where((b.served > 0) & ~np.isfinite(out), b.start, out)
        return out

    def stats(self, now: float, since: float = -math.inf) -> WindowStats:
        """Counts of the buckets that started within the window and at or after `since` [s]."""
        lo = max(now - self.window, since)
        chosen = [b for b in self._buckets if b.start >= lo]
        missing, late, arrivals, served, lost = (_zeros(self.n) for _ in range(5))
        steps = 0
        sim = 0.0
        for b in chosen:
            steps += b.steps
            sim += b.sim
            missing += b.missing
            late += b.late
            arrivals += b.arrivals
            served += b.served
            lost += b.lost
        span = max(now - chosen[0].start, 0.0) if chosen else 0.0
        return WindowStats(span, steps, missing, late, arrivals, served, lost, sim)


@dataclass(frozen=True)
class RateChange:
    """From wall time `wall` [s] (since the start) and step `step` (at sim time `t_ns` [ns]) on,
    `rate` [1] sim s per wall s."""

    wall: float
    step: int
    rate: float
    t_ns: int = 0


# [ns] sim: the due time is rounded up within this (a wall time that is a whole number of holds
# away in exact arithmetic may come out a few ulps short)
DUE_TOLERANCE_NS = 1.0


class RealtimePace:
    """Which sim time (and step of T) the wall clock asks for: `rate` sim seconds per wall second
    from the anchor of the latest rate change (a change re-anchors at the time reached, so a team
    that fell behind is not made to catch up). `period` [s] sim per step of T."""

    def __init__(self, rate: float, period: float) -> None:
        if not (math.isfinite(rate) and rate > 0 and period > 0):
            raise ValueError(f"need a positive rate and period, got rate {rate!r}, period {period!r}")
        self.requested = rate
        self.period = period
        self.wall0 = 0.0
        self.changes: list[RateChange] = [RateChange(0.0, 0, rate)]
        self.held_back_ns = 0  # [ns] sim the clock asked for but the run gave up (`hold_back`)

    @property
    def rate(self) -> float:
        return self.changes[-1].rate

    def start(self, now: float) -> None:
        self.wall0 = now

    def target(self, now: float) -> int:
        """The step the clock asks for at wall time `now` [s] (steps of T from the anchor)."""
        c = self.changes[-1]
        return c.step + int((now - self.wall0 - c.wall) * c.rate / self.period + 1e-9)

    def target_ns(self, now: float) -> int:
        """The sim time [ns] the clock asks for at wall time `now` [s]: a hold [t, t + h) is due
        once t + h is not after it."""
        c = self.changes[-1]
        due = math.floor((now - self.wall0 - c.wall) * c.rate * 1e9 + DUE_TOLERANCE_NS)
        return c.t_ns + due - self.held_back_ns

    def hold_back(self, now: float, t_ns: int) -> None:
        """The run stops at sim time `t_ns` [ns] although the clock asks for more at `now` [s]: the
        difference is not caught up later (as after a rate change, a team that fell behind is not
        made to catch up)."""
        self.held_back_ns += max(self.target_ns(now) - t_ns, 0)

    def set_rate(self, now: float, step: int, rate: float, t_ns: int | None = None) -> None:
        """From `now` [s] wall, step `step` at `t_ns` [ns] sim (default: step T, the regular grid)."""
        anchor = round(step * self.period * 1e9) if t_ns is None else int(t_ns)
        self.changes.append(RateChange(now - self.wall0, step, rate, anchor))
        self.held_back_ns = 0

    def sim_time_expected(self, now: float) -> float:
        """[s] sim the rate history asks for by `now`: the integral of the rate over wall time."""
        total = 0.0
        for c, nxt in zip(self.changes, self.changes[1:] + [None]):
            end = (now - self.wall0) if nxt is None else nxt.wall
            total += max(end - c.wall, 0.0) * c.rate
        return total


@dataclass(frozen=True)
class Slowed:
    """`slow`: the rate went from `old` to `new` [1]; `agents` were behind (`missing_share` of the
    team's commands missing, `overload_share` of them not by loss on the link)."""

    old: float
    new: float
    agents: tuple[int, ...]
    missing_share: float
    overload_share: float = 0.0


@dataclass(frozen=True)
class Lossy:
    """`agents` missed more than the response's share of their observations (up to
    `missing_share`), but by loss on the link (at least `lost_share` of their observations found
    lost, at most `overload_share` missing otherwise), not overload; the rate stays."""

    agents: tuple[int, ...]
    missing_share: float
    lost_share: float
    overload_share: float


@dataclass(frozen=True)
class Raised:
    """`slow`: the team kept up for a full window; the rate went from `old` to `new` [1]."""

    old: float
    new: float


@dataclass(frozen=True)
class Stop:
    """End the run (exit code 3): `agents` were behind (`stop`, or `slow` at its floor rate)."""

    agents: tuple[int, ...]
    missing_share: float
    reason: str


OverloadAction = Slowed | Raised | Stop | Lossy


@dataclass
class OverloadGuard:
    """The overload rules of one realtime run; times from `clock` [s] (steady wall clock)."""

    ids: Sequence[int]
    period: float  # [s] sim per step
    rate: float  # [1] requested sim seconds per wall second
    response: str
    clock: Callable[[], float]
    held_age: float = HELD_AGE_MAX  # [s] sim
    threshold: float = RESPONSE_THRESHOLD
    far_behind: float = FAR_BEHIND_THRESHOLD
    window: float = WINDOW
    pace: RealtimePace = field(init=False)
    commands: CommandWindow = field(init=False)
    bound: HeldAgeBound = field(init=False)
    expired_commands: int = field(init=False, default=0)
    slowdowns: int = field(init=False, default=0)
    overloaded_agents: tuple[int, ...] = field(init=False, default=())
    lossy_agents: tuple[int, ...] = field(init=False, default=())  # behind on time: lost samples
    _since: float = field(init=False, default=0.0)
    _sim_since: float = field(init=False, default=0.0)  # [s] sim integrated since the last decision
    _ceiling: float = field(init=False, default=math.inf)

    def __post_init__(self) -> None:
        if self.response not in OVERLOAD_RESPONSES:
            raise ValueError(
                f"overload response {self.response!r} is not one of {', '.join(OVERLOAD_RESPONSES)}"
            )
        self.pace = RealtimePace(self.rate, self.period)
        self.commands = CommandWindow(len(self.ids), self.window)
        self.bound = HeldAgeBound.of(self.held_age, self.period)

    @property
    def floor(self) -> float:
        """[1] the lowest rate `slow` goes to."""
        return max(self.rate * RATE_FLOOR_FRACTION, min(self.rate, FLOOR_STEPS_PER_SECOND * self.period))

    def start(self) -> None:
        now = self.clock()
        self.pace.start(now)
        self._since = now

    def target_step(self) -> int:
        return self.pace.target(self.clock())

    def target_ns(self) -> int:
        """[ns] the sim time the clock asks for now."""
        return self.pace.target_ns(self.clock())

    def on_command(self, row: int, late: bool, lost: int = 0) -> None:
        """A command of `row` arrived (`late`: after its step); `lost`: the observations before it
        found lost on the link (`AnswerLedger.answered`)."""
        self.commands.arrival(self.clock(), row, late, lost)

    def on_step(
        self, k: int, u: FloatArray, modes: Int8Array, cmd_step: IntArray
    ) -> tuple[FloatArray, Int8Array]:
        """Step `k` is integrated with the held `u`, `modes` of the commands of steps `cmd_step`:
        counts it (`count_step`) and returns what to apply (`expire`)."""
        self.count_step(k, cmd_step)
        return self.expire(k, u, modes, cmd_step)

    def count_step(
        self, k: int, cmd_step: IntArray, served: BoolArray | None = None, hold: float | None = None
    ) -> None:
        """The hold from step `k` (`hold` [s] sim, default T) is integrated while the held commands
        answer steps `cmd_step`; `served` (default every row): the rows observed at step k. The
        window's missing counts (a served row whose command does not answer step k) and the sim
        time towards the next decision."""
        hold = self.period if hold is None else hold
        self.commands.step(self.clock(), cmd_step != k, served, hold)
        self._sim_since += hold

    def expire(
        self, k: int, u: FloatArray, modes: Int8Array, cmd_step: IntArray
    ) -> tuple[FloatArray, Int8Array]:
        """What to apply over step `k` (steps of T): the held `u`, `modes`, the commands older
        than the bound replaced by the passive zero command (counted)."""
        return self._replace_expired(u, modes, self.bound.expired(cmd_step, k))

    def expire_at(
        self, t_ns: int, u: FloatArray, modes: Int8Array, cmd_t_ns: IntArray, period_ns: int
    ) -> tuple[FloatArray, Int8Array]:
        """`expire` by sim time: over the hold from `t_ns` [ns], the commands answering
        observations of `cmd_t_ns` [ns] (-T: none yet) older than the bound are replaced."""
        return self._replace_expired(u, modes, self.bound.expired_at(cmd_t_ns, t_ns, period_ns))

    def _replace_expired(
        self, u: FloatArray, modes: Int8Array, expired: BoolArray
    ) -> tuple[FloatArray, Int8Array]:
        count = int(np.count_nonzero(expired))
        if not count:
            return u.copy(), modes.copy()
        self.expired_commands += count
        return self.bound.apply(u, modes, expired)

    def shares(self) -> WindowStats:
        """The counts of the last `window` seconds (what the progress line shows)."""
        return self.commands.stats(self.clock())

    def slow_agents(
        self, stats: WindowStats, threshold: float | None = None, *, silent_too: bool = False
    ) -> tuple[int, ...]:
        """Agents missing more than `threshold` (default the response's) of the steps that did send
        commands, and did within the last `SILENCE` seconds (a silent one is the step timeout's);
        `silent_too`: the silent ones as well (whose commands are missing, for the user)."""
        limit = self.threshold if threshold is None else threshold
        share = stats.agent_missing_share()
        slow = [r for r in range(len(self.ids)) if share[r] > limit and stats.arrivals[r] > 0]
        if slow and not silent_too:
            now = self.clock()
            recent = self.commands.stats(now, since=now - SILENCE).arrivals
            slow = [r for r in slow if recent[r] > 0]
        return tuple(int(self.ids[r]) for r in slow)

    def silent_agents(self) -> tuple[int, ...]:
        """Agents served observations throughout the last `SILENCE` [s] (to a bucket) without a
        single command in it. One served for less (the run's first tenths of a second at a high
        rate: its first answer may still be on its way) is not silent yet."""
        now = self.clock()
        recent = self.commands.stats(now, since=now - SILENCE)
        served_long = self.commands.first_served(now) <= now - SILENCE + self.commands.bucket
        return tuple(
            int(self.ids[r])
            for r in range(len(self.ids))
            if recent.served[r] > 0 and recent.arrivals[r] == 0 and served_long[r]
        )

    def check(self, k: int, t_ns: int | None = None) -> OverloadAction | None:
        """The response to the window since the last rate change, if one is due (at step `k`, sim
        time `t_ns` [ns], default k T): evaluated once per `MIN_DECISION_STEPS` periods of sim
        time integrated."""
        if self._sim_since < (MIN_DECISION_STEPS - 1e-6) * self.period:
            return None
        self._sim_since = 0.0
        now = self.clock()
        if self.silent_agents():
            # no judgement while an agent is silent, and its silence is not held against it (nor
            # against the others) once it answers again: the next window starts now
            self._since = now
            self.commands.cut(now)
            return None
        stats = self.commands.stats(now, since=self._since)
        behind = self.slow_agents(stats)
        over = stats.agent_overload_share()
        rows = {int(a): r for r, a in enumerate(self.ids)}
        # missing beyond what was lost on the link: the agent (or its host) cannot keep up; by a
        # little, shown over a whole window, or far behind
        limit = self.threshold if now - self._since >= self.window else max(self.threshold, self.far_behind)
        slow = tuple(a for a in behind if over[rows[a]] > limit)
        # (behind by a little before the window is full: neither, until it is)
        lossy = tuple(a for a in behind if over[rows[a]] <= self.threshold)
        current = self.pace.rate
        if slow:
            self.overloaded_agents = tuple(sorted(set(self.overloaded_agents) | set(slow)))
            share = stats.missing_share
            if self.response == "stop" or current <= self.floor * (1 + 1e-9):
                return Stop(slow, share, self._stop_reason(slow, stats, current))
            new = max(
                self.floor,
                min(current * DECREASE_MAX, max(current * DECREASE_MIN, self._answerable_rate(slow, stats))),
            )
            self._ceiling = min(self._ceiling, current * RAISE_CEILING)
            self._change(now, k, new, t_ns)
            self.slowdowns += 1
            return Slowed(current, new, slow, share, stats.overload_share)
        if (
            current < self.rate
            and now - self._since >= self.window
            and stats.overload_share < SHARE_THRESHOLD
        ):
            new = min(self.rate, self._ceiling, current * INCREASE)
            if new > current * (1 + 1e-9):
                self._change(now, k, new, t_ns)
                return Raised(current, new)
        if lossy:
            self.lossy_agents = tuple(sorted(set(self.lossy_agents) | set(lossy)))
            lost = stats.agent_lost_share()
            missing = stats.agent_missing_share()
            return Lossy(
                lossy,
                max(float(missing[rows[a]]) for a in lossy),
                min(float(lost[rows[a]]) for a in lossy),
                max(float(over[rows[a]]) for a in lossy),
            )
        return None

    def _answerable_rate(self, slow: tuple[int, ...], stats: WindowStats) -> float:
        """[1] the rate at which each slow agent's observations per wall second are ANSWER_MARGIN
        of the commands it answered per second (the lowest of them)."""
        if stats.span <= 0:
            return 0.0
        rates = []
        for a in slow:
            r = list(self.ids).index(a)
            answered = float(stats.arrivals[r]) / stats.span  # [1/s] wall
            # [s] sim per observation it was served (T when every agent is observed every T)
            spacing = stats.sim / stats.served[r] if stats.served[r] and stats.sim > 0 else self.period
            # rate = observations/s x sim s per observation, with the margin
            rates.append(ANSWER_MARGIN * answered * spacing)
        return min(rates)

    def _change(self, now: float, k: int, rate: float, t_ns: int | None = None) -> None:
        self.pace.set_rate(now, k, rate, t_ns)
        self.commands.cut(now)
        self._since = now
        self._sim_since = 0.0

    def _stop_reason(self, slow: tuple[int, ...], stats: WindowStats, rate: float) -> str:
        share = stats.agent_missing_share()
        rows = {int(a): r for r, a in enumerate(self.ids)}
        parts = ", ".join(f"agent_{a} {share[rows[a]]:.0%}" for a in slow)
        floor = "" if self.response == "stop" else f" at the lowest rate {rate:g}"
        lost = stats.agent_lost_share()
        losses = ", ".join(f"{lost[rows[a]]:.0%}" for a in slow)
        return (
            f"{parts} of the last {stats.steps} steps ({stats.span:.2f} s wall) without a command "
            f"of their own, {losses} of them lost on the link (rate {rate:g}{floor}, threshold "
            f"{self.threshold:.0%}): the team does not keep up"
        )

    @property
    def tick_period(self) -> float:
        """[s] wall between two realtime ticks at the current rate: one period. The node starts its
        periodic tick timer at the pace's anchor (the start, a rate change, a hold that was cut
        short), so the ticks come at the due times themselves: a step is integrated the timer's
        latency after it is due, an agent has nearly a whole period to answer, and the simulator
        wakes once per step (a quarter-period tick cost it 12 % of a core more at 100 Hz)."""
        return self.period / self.pace.rate

    def summary(self) -> dict[str, object]:
        """summary.json keys of the overload rules (`rate_changes`: [wall s, step, rate] rows);
        the same keys as `neutral_summary`."""
        rates = [c.rate for c in self.pace.changes]
        return {
            "on_overload": self.response,
            "rate_requested": self.rate,
            "rate_final": self.pace.rate,
            "rate_min": min(rates),
            "rate_changes": [[c.wall, c.step, c.rate] for c in self.pace.changes],
            "slowdowns": self.slowdowns,
            "held_age_max": self.bound.max_age_steps * self.period,
            "expired_commands": self.expired_commands,
            "overloaded_agents": list(self.overloaded_agents),
            "lossy_agents": list(self.lossy_agents),
        }


def neutral_summary() -> dict[str, object]:
    """The overload keys of a run without the realtime rules (lockstep, either backend): no rate
    (None, as the summary's `rate`), no change of it, nothing expired, nobody overloaded."""
    return {
        "on_overload": None,
        "rate_requested": None,
        "rate_final": None,
        "rate_min": None,
        "rate_changes": [],
        "slowdowns": 0,
        "held_age_max": None,
        "expired_commands": 0,
        "overloaded_agents": [],
        "lossy_agents": [],
    }


# summary.json keys of the overload rules, in every run's summary (`neutral_summary` in lockstep)
OVERLOAD_KEYS = tuple(neutral_summary())
