"""The simulator's run policy without ROS: which command is applied at each step, when the run
stops, what a restarted agent gets back, which events are relayed, and the run's outcome.

A :class:`TeamSession` drives one :class:`~ltl_coord_core.sim.stepper.TeamStepper`. The simulator
node turns messages into `Command` samples, calls the session and publishes the step whenever a
call says a new one exists; the in-process run (`ltl_coord_core.sim.inprocess`) offers its agents'
commands and events to the same methods. So both backends apply one set of rules:

- `lockstep`: the state of step k + 1 is integrated only after every agent's command of step k was
  accepted (the barrier); a command of an older step is late, of a later step invalid. The inputs
  u(k) are held for the smallest hold the commands request (`sample_time.team_hold`: the longest
  aligned grid hold T / 2^j not longer than it); the step's hold is saturated when a command says
  its agent's rule was broken even by T / 2^J. An agent
  that does not answer within `step_timeout` [s] of the clock is named and the run stops
  (`ExitCode.FAULT`): no silent hold.
- `realtime`: the stepper advances with the clock and holds each agent's newest command (zero
  before the first). Each agent is observed at the times it asks for: row r, last observed at
  `served_ns[r]`, is next due at `next_ns[r]` = `served_ns[r]` + its newest command's hold
  (T before the first; a request from an earlier observation is cut to the grid hold aligned at
  `served_ns[r]`: the agent's own rule would ask no more), and every hold is
  `team_hold(grid, t, [next_ns[r] - t ...])`: never past a row's next sample nor a multiple of T.
  A hold is integrated once the clock is due at its end. After a shortened hold (< T) a tick
  stops at the first sample time at which some row is due (those rows, `due`, get that step's
  observation), and the clock time it was behind is given up (`RealtimePace.hold_back`): holds
  shorter than the tick (down to T / 2^`TICK_HALVINGS` wall-scaled) slow the run while they last
  instead of skipping an agent's sample. On the regular grid (holds of T) a tick that is behind
  catches up as before, at most `REALTIME_CATCH_UP` holds, and the rows due meanwhile get the
  newest step. A row is missing for an observation when the hold from it is integrated before
  its command of that step came (also when a catch-up went past its sample time, as before);
  late, missing and non-finite commands are counted, and per agent what became of each
  observation sent (`answer_ledger.AnswerLedger`: on time, late, lost on the best-effort link,
  skipped by an agent that did not keep up); an agent silent for `step_timeout` stops
  the run (`ExitCode.FAULT`). The overload rules (`ltl_coord_core.sim.overload.OverloadGuard`)
  decide the pace (which sim time the clock asks for, at a rate `on_overload` = `slow` lowers
  while agents miss more than 20% of their observations and raises once
  they keep up) and `stop` ends the run naming the agents behind (`ExitCode.FAULT`). Which held
  command is applied at a tick is decided in one place, a `CommandPolicy` (default `BoundedHold`:
  the newest command for at most `held_age_max` [s] sim, then the failsafe law that command
  carries, `ltl_coord_core.control.failsafe`: the robot's onboard controller brakes and holds its
  position against its own gravity model; `failsafe` = "zero" keeps the former passive zero-force
  rule for comparison). A command that asks to brake (`Command.brake`: an agent's watchdog) is
  its failsafe law at once, in both modes. The stepper counts the braked holds per agent
  (`failsafe_steps`, `failsafe_intervals`). An invariant that breaks over a hold in which some
  agents' commands were replaced stops the run as a fault (`ExitCode.FAULT`) naming those
  agents, the violation kept in the summary.
- a command that names another agent, or a mode that is not a command, is invalid (counted, dropped).
- an event conflict an agent reports (it could not apply a goal event) is a `hybrid_conflict`
  violation and stops the run (`ExitCode.VIOLATION` through the summary's `ok`).
- resume: a (re)started agent gets its last accepted command back (`Restore`; a fresh start when
  there is none), the run's goal events again, and the current step's state again when it has not
  answered it (the step's timeout restarts, once per step).

The summary (`finish`) adds the same keys for both backends and modes: `SESSION_KEYS`, the
overload keys (`overload.OVERLOAD_KEYS`) with neutral values (`overload.neutral_summary`) in lockstep.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from ltl_coord_core.auth.rejections import Rejections
from ltl_coord_core.clock import Clock
from ltl_coord_core.commands import (
    MODE_ACTIVE,
    MODE_PASSIVE,
    NO_EVENT,
    Command,
    EventConflict,
    Restore,
    restore_of,
)
from ltl_coord_core.control.failsafe import ZERO_LAW, FailsafeLaw
from ltl_coord_core.control.hybrid import GoalEvent
from ltl_coord_core.control.sample_time import team_hold
from ltl_coord_core.exit_codes import ExitCode
from ltl_coord_core.sim import overload
from ltl_coord_core.sim.answer_ledger import AnswerLedger
from ltl_coord_core.sim.monitors import Violation
from ltl_coord_core.sim.stepper import TeamStepper

MODES = ("lockstep", "realtime")
# what replaces an expired held command: the failsafe law it carries, or the former passive zero
FAILSAFE_RULES = ("law", "zero")
FINAL_WAIT = 3.0  # [s] wall: how long the last commands and events may take to arrive
# [s] wall, realtime: the last step's commands are best-effort, so one lost on the link never
# comes; waiting FINAL_WAIT for it made the run 3 s longer (a real-time factor of 0.93 over 40 s
# at 5 % loss, measured), so realtime waits this long at most (20 periods at rate 1)
REALTIME_FINAL_WAIT = 0.2
REALTIME_CATCH_UP = 10  # realtime: at most this many holds integrated per tick
# realtime: the tick period follows the next hold down to T / 2^TICK_HALVINGS (wall = sim / rate),
# so an agent asking for T / 4 near contact is observed on time; with shorter holds a tick still
# integrates up to the first sample time due, so the run is slower than the rate while they last
TICK_HALVINGS = 4
# keys `finish` adds to the stepper's summary, for every backend and mode
SESSION_KEYS = (
    "backend",
    "mode",
    "rate",
    "late_commands",
    "missing_commands",
    "lost_samples",
    "lost_observations",
    "lost_commands",
    "answers_by_agent",
    "invalid_commands",
    "rejected_claims",
    "rejected_messages",
    "handover_steps",
    "handover_overlap_steps",
    "longest_handover_overlap",
    "timed_out_agents",
    "silent_agents",
    "dropped_messages",
    "event_conflicts",
    "real_time_factor",
) + overload.OVERLOAD_KEYS


@dataclass(frozen=True)
class SessionConfig:
    backend: str  # "ros" or "inprocess" (summary key `backend`)
    mode: str = "lockstep"  # one of MODES
    step_timeout: float = 10.0  # [s] wall: lockstep, one answer; realtime, between two commands
    rate: float = 1.0  # [1] sim seconds per wall second (realtime; the requested one)
    final_wait: float = FINAL_WAIT  # [s] wall
    on_overload: str = overload.DEFAULT_RESPONSE  # realtime: one of overload.OVERLOAD_RESPONSES
    held_age_max: float = overload.HELD_AGE_MAX  # [s] sim: realtime, a held command expires after it
    failsafe: str = "law"  # one of FAILSAFE_RULES: what an expired held command becomes


class Notice(NamedTuple):
    """A line for the node's log: level "info", "warn" or "error"."""

    level: str
    text: str


class RelayedEvent(NamedTuple):
    step: int  # control step the event was emitted at
    event: GoalEvent


class Resume(NamedTuple):
    """The answer to one resume request."""

    restore: Restore
    events: list[RelayedEvent]  # to publish again on the event topic (not published again yet)
    resend_state: bool  # publish the current step's state and sensing to that agent again
    notice: Notice | None


@dataclass
class HeldCommands:
    """The newest accepted command of every agent (rows in scenario order)."""

    u: NDArray[np.float64]  # (N, 3) [N]
    modes: NDArray[np.int8]  # (N,)
    step: NDArray[np.int64]  # (N,) step of each command, -1 before the first
    event: NDArray[np.bool_]  # (N,) the command announced a goal event
    wall: NDArray[np.float64]  # (N,) clock time each command was accepted [s] (realtime)
    hold_ns: NDArray[np.int64]  # (N,) the hold each command requests [ns] (0 before the first)
    hold_saturated: NDArray[np.bool_]  # (N,) that request broke its agent's rule (T / 2^J)
    time_ns: NDArray[np.int64]  # (N,) t of the observation each command answers [ns] (0 before)
    laws: list[FailsafeLaw]  # (N,) the failsafe law each command carries (ZERO_LAW before the first)
    brake: NDArray[np.bool_]  # (N,) the command asks for its failsafe law at once

    @classmethod
    def empty(cls, n: int) -> HeldCommands:
        return cls(
            np.zeros((n, 3)),
            np.zeros(n, dtype=np.int8),
            np.full(n, -1, dtype=np.int64),
            np.zeros(n, dtype=bool),
            np.zeros(n),
            np.zeros(n, dtype=np.int64),
            np.zeros(n, dtype=bool),
            np.zeros(n, dtype=np.int64),
            [ZERO_LAW] * n,
            np.zeros(n, dtype=bool),
        )

    def brakes(self, rows: NDArray[np.bool_] | None = None) -> dict[int, FailsafeLaw]:
        """Row -> failsafe law of the rows whose command asks to brake, and of `rows` (N,) (their
        held command expired); a row whose law is the zero force is left out (its u is zero)."""
        want = self.brake if rows is None else (self.brake | rows)
        return {r: self.laws[r] for r in np.flatnonzero(want).tolist() if not self.laws[r].is_zero}


Applied = tuple[NDArray[np.float64], NDArray[np.int8], dict[int, FailsafeLaw]]


class CommandPolicy(Protocol):
    """Realtime: the input (u (N, 3) [N], modes (N,), row -> failsafe law of the rows that brake)
    applied over the hold from step `step` at sim time `t_ns` [ns], integrated at clock time
    `now` [s], from the held commands."""

    def applied(self, held: HeldCommands, step: int, now: float, t_ns: int) -> Applied: ...

    def replaced(self, held: HeldCommands, t_ns: int) -> NDArray[np.bool_]:
        """(N,) the rows whose held command `applied` replaces over the hold from `t_ns` [ns]."""
        ...

    def expired(self, held: HeldCommands, t_ns: int) -> NDArray[np.bool_]:
        """(N,) the rows whose held command is too old to apply at `t_ns` [ns] (none if no bound)."""
        ...


class HoldLatest:
    """Each agent's newest command, however old (zero force, passive, before the first)."""

    def applied(self, held: HeldCommands, step: int, now: float, t_ns: int) -> Applied:
        return held.u.copy(), held.modes.copy(), held.brakes()

    def replaced(self, held: HeldCommands, t_ns: int) -> NDArray[np.bool_]:
        return held.brake.copy()

    def expired(self, held: HeldCommands, t_ns: int) -> NDArray[np.bool_]:
        return np.zeros_like(held.brake)


class BoundedHold:
    """Each agent's newest command while it is at most the guard's age bound old (sim time since
    the observation it answers; T before the first command); older, passive and braking on the
    failsafe law that command carries (what its own watchdog asks for; `rule` "zero": the passive
    zero-force command instead), counted by the guard."""

    def __init__(self, guard: overload.OverloadGuard, period_ns: int, rule: str = "law") -> None:
        if rule not in FAILSAFE_RULES:
            raise ValueError(f"failsafe rule {rule!r} is not one of {', '.join(FAILSAFE_RULES)}")
        self.guard = guard
        self.period_ns = period_ns  # T [ns]
        self.rule = rule

    def applied(self, held: HeldCommands, step: int, now: float, t_ns: int) -> Applied:
        u, modes = self.guard.expire_at(t_ns, held.u, held.modes, self._answered(held), self.period_ns)
        if self.rule == "zero":
            u[held.brake] = 0.0
            modes[held.brake] = 0
            return u, modes, {}
        expired = self.guard.bound.expired_at(self._answered(held), t_ns, self.period_ns)
        modes[held.brake] = 0
        return u, modes, held.brakes(expired)

    def replaced(self, held: HeldCommands, t_ns: int) -> NDArray[np.bool_]:
        return self.expired(held, t_ns) | held.brake

    def expired(self, held: HeldCommands, t_ns: int) -> NDArray[np.bool_]:
        return self.guard.bound.expired_at(self._answered(held), t_ns, self.period_ns)

    def _answered(self, held: HeldCommands) -> NDArray[np.int64]:
        """(N,) t of the observation each held command answers [ns]; -T before the first."""
        return np.where(held.step >= 0, held.time_ns, -self.period_ns)


class Outcome(NamedTuple):
    summary: dict[str, Any]
    exit_code: ExitCode


class TeamSession:
    """See the module doc."""

    def __init__(
        self, stepper: TeamStepper, config: SessionConfig, clock: Clock, policy: CommandPolicy | None = None
    ) -> None:
        if config.mode not in MODES:
            raise ValueError(f"mode {config.mode!r} is not one of {', '.join(MODES)}")
        self.sim = stepper
        self.config = config
        self.clock = clock
        self.lockstep = config.mode == "lockstep"
        # realtime: pace, late/missing window, overload response and held-command age bound
        self.overload = (
            None
            if self.lockstep
            else overload.OverloadGuard(
                stepper.ids,
                stepper.period,
                config.rate,
                config.on_overload,
                clock.now,
                held_age=config.held_age_max,
            )
        )
        default: CommandPolicy = (
            HoldLatest()
            if self.overload is None
            else BoundedHold(self.overload, stepper.period_ns, config.failsafe)
        )
        self.policy: CommandPolicy = policy if policy is not None else default
        n = stepper.n
        self.held = HeldCommands.empty(n)
        # realtime: per row, t [ns] and step of the last observation sent to it (step 0: all), and
        # the rows the newest step's observation is for (`due`; lockstep: every row, every step)
        self.served_ns = np.zeros(n, dtype=np.int64)
        self.served_step = np.zeros(n, dtype=np.int64)
        self.due: list[int] = list(range(n))
        self._next_hold_ns = stepper.period_ns  # realtime: the hold from the current t [ns]
        self.last_cmd: list[Command | None] = [None] * n
        self._answered = 0  # lockstep: agents whose command of the current step was accepted
        self.late_commands = 0
        self.missing_commands = 0
        self.ledger = AnswerLedger(n)  # realtime: per row, what became of each observation sent
        self.invalid_commands = 0
        self.rejected_claims = 0  # goal events the physics contradicts (`TeamStepper.claim_problem`)
        # messages without the team's tag, refused by this process and (as their status says) by
        # each agent: per topic, per reason
        self.rejections = Rejections()
        self.agent_rejections: dict[int, dict[str, dict[str, int]]] = {}
        self.events_received = 0
        self.events: dict[int, RelayedEvent] = {}  # turn -> first copy received
        self._events_republished = 0
        self.dropped_by_agent: dict[int, int] = {}
        self.conflicts_by_agent = [0] * n
        self.event_conflicts = 0
        self.timed_out: list[int] = []
        # realtime, at a step-timeout stop: the other agents already silent for longer than their
        # held commands last (stopped at the same moment, they would time out a step or two later)
        self.silent_too: list[int] = []
        # before time starts: the rows whose process asked to resume, which it does once every
        # per-step endpoint is matched from its side (the simulator's side is its own to check)
        self.ready = [False] * n
        self.started = False
        self.finishing_since: float | None = None
        self.exit_code = ExitCode.OK
        self.wall0 = 0.0
        self.step_wall = 0.0  # clock time the current step was published [s]
        self._timeout_restarted_at = -1  # the step whose timeout a resume restarted (once a step)
        self._notices: list[Notice] = []

    # -- state -------------------------------------------------------------------------------

    @property
    def finishing(self) -> bool:
        return self.finishing_since is not None

    @property
    def turns_completed(self) -> int:
        """AgentState.turns_completed of the current step: lockstep, the events announced in the
        commands of steps < k (the barrier); realtime, the events received."""
        return self.sim.events_emitted if self.lockstep else self.events_received

    def notices(self) -> list[Notice]:
        """The log lines since the last call (not to be changed by the caller)."""
        out = self._notices
        if out:
            self._notices = []
        return out

    def _note(self, level: str, text: str) -> None:
        self._notices.append(Notice(level, text))

    def unready(self) -> list[int]:
        """Agent ids whose process has not asked to resume yet: time starts without them only at the
        risk of its first command being lost (a reliable sample its writer sent before it knew the
        simulator's reader is not delivered)."""
        return [self.sim.ids[r] for r in range(self.sim.n) if not self.ready[r]]

    def start(self) -> None:
        """Time starts: the caller publishes step 0."""
        self.started = True
        self.wall0 = self.step_wall = self.clock.now()
        self.held.wall[:] = self.wall0  # realtime: silence counts from the start
        if self.overload is not None:
            self.overload.start()
            for r in range(self.sim.n):
                self.ledger.served(r, 0)

    def end(self) -> None:
        """No more steps: the run finishes once the last answers and events are in."""
        if self.finishing_since is None:
            self.finishing_since = self.clock.now()

    # -- commands ----------------------------------------------------------------------------

    def offer_command(self, r: int, cmd: Command) -> bool:
        """Row r's command; True when a new step was integrated (the caller publishes it)."""
        sim = self.sim
        if cmd.agent_id != sim.ids[r]:
            self.invalid_commands += 1
            self._note("warn", f"command on agent {sim.ids[r]}'s topic claims agent {cmd.agent_id}: dropped")
            return False
        if not self.started:
            return False
        if cmd.mode != MODE_PASSIVE and cmd.mode != MODE_ACTIVE:
            self.invalid_commands += 1
            self._note("warn", f"command of agent {cmd.agent_id} with mode {cmd.mode}: dropped")
            return False
        if math.isfinite(cmd.a_hat) and cmd.step <= sim.k:
            sim.record_status(r, cmd.step, cmd.mode, cmd.a_hat, cmd.kappa, cmd.plan_index, cmd.goal_distance)
        if self.finishing_since is not None:
            return False
        if self.lockstep:
            return self._admit_lockstep(r, cmd)
        self._admit_realtime(r, cmd)
        return False

    def offer_malformed(self, r: int, reason: str) -> None:
        """A command on row r's topic that could not be decoded."""
        self.invalid_commands += 1
        self._note("warn", f"malformed command on agent {self.sim.ids[r]}'s topic: {reason}")

    def _hold(self, r: int, cmd: Command) -> None:
        held = self.held
        held.u[r] = cmd.u
        held.modes[r] = cmd.mode
        held.step[r] = cmd.step
        held.event[r] = cmd.event_turn != NO_EVENT
        # a request beyond T asks for T (and a uint64 off the wire may not fit the int64 array)
        held.hold_ns[r] = min(int(cmd.hold_ns), self.sim.period_ns)
        held.hold_saturated[r] = cmd.hold_saturated
        held.time_ns[r] = cmd.time_ns
        held.laws[r] = cmd.failsafe
        held.brake[r] = cmd.brake
        self.last_cmd[r] = cmd

    def _admit_lockstep(self, r: int, cmd: Command) -> bool:
        k = self.sim.k
        if cmd.step != k:
            if cmd.step < k:
                self.late_commands += 1
            else:
                self.invalid_commands += 1
            return False
        if self.held.step[r] != k:
            self._answered += 1
        self._hold(r, cmd)
        if self._answered < self.sim.n:
            return False
        return self._lockstep_advance()

    def _lockstep_advance(self) -> bool:
        sim = self.sim
        if sim.finished:
            self.end()
            return False
        k = sim.k
        held = self.held
        brakes = held.brakes() if self.config.failsafe == "law" else {}
        sim.advance(
            held.u.copy(),
            held.modes.copy(),
            int(np.count_nonzero(held.event)),
            hold_ns=team_hold(sim.grid, sim.t_ns, held.hold_ns),
            saturated=bool(held.hold_saturated.any()),
            brakes=brakes,
        )
        if sim.k == k:  # stopped before integrating (no single active agent, non-finite input)
            self.end()
            return False
        # also after a violation: the agents' answers to the last state complete its record row
        self._answered = 0
        self.step_wall = self.clock.now()
        return True

    def _admit_realtime(self, r: int, cmd: Command) -> None:
        k = self.sim.k
        if cmd.step < k:
            self.late_commands += 1
        if cmd.step <= k and self.overload is not None:
            late = cmd.step < k
            lost = self.ledger.answered(r, int(cmd.step), late, cmd.commands_sent)
            self.overload.on_command(r, late, lost)
        if cmd.step > self.held.step[r] and cmd.step <= k:
            if not all(map(math.isfinite, cmd.u)):
                self.invalid_commands += 1
                return
            self._hold(r, cmd)
            self.held.wall[r] = self.clock.now()

    @property
    def tick_period(self) -> float:
        """[s] wall between two `tick_realtime` calls. On the regular grid the guard's: one period
        at the current rate, the caller's timer started at the pace's anchor, so it fires at the
        due times. While the next hold is shorter: a quarter of that, and the hold itself once it
        is shorter, down to T / 2^`TICK_HALVINGS` (a shortened hold gives up the wall time a tick
        is late, which moves the due times off a periodic timer's phase; ticking within the hold
        finds them). It changes with the rate and the holds: the caller restarts its timer."""
        guard = self.overload
        if guard is None:
            return math.inf
        period = self.sim.period_ns
        if self._next_hold_ns >= period:
            return guard.tick_period
        quarter = period >> 2
        floor = period >> TICK_HALVINGS
        return guard.tick_period / 4.0 * max(min(self._next_hold_ns, quarter), floor) / quarter

    def next_sample_ns(self) -> NDArray[np.int64]:
        """Realtime: per row, the t [ns] of its next observation: `served_ns` plus its newest
        command's hold (T before the first), cut to the grid hold aligned at `served_ns`."""
        grid = self.sim.grid
        held = self.held
        # over Python ints (a handful of rows, several times per tick: numpy indexing costs more)
        served = self.served_ns.tolist()
        requests = [
            h if k >= 0 else grid.period_ns for h, k in zip(held.hold_ns.tolist(), held.step.tolist())
        ]
        return np.array(
            [t + team_hold(grid, t, [max(h, 1)]) for t, h in zip(served, requests)], dtype=np.int64
        )

    def _serve_due(self, due: set[int]) -> NDArray[np.int64]:
        """The rows due an observation at the current t join `due` (served now); the rows' next
        sample times afterwards."""
        sim = self.sim
        nxt = self.next_sample_ns()
        for r in np.flatnonzero((nxt <= sim.t_ns) & (self.served_step < sim.k)).tolist():
            due.add(r)
            self.served_ns[r] = sim.t_ns
            self.served_step[r] = sim.k
        return self.next_sample_ns() if due else nxt

    def tick_realtime(self) -> bool:
        """Realtime: integrate the holds the clock is due (module doc; at most `REALTIME_CATCH_UP`),
        then let the overload rules respond; True when there is something to publish: the newest
        step's observation to the rows in `due` (a new step, or rows whose sample time came)."""
        sim = self.sim
        guard = self.overload
        self.due = []
        if self.finishing_since is not None or not self.started or guard is None:
            return False
        now = self.clock.now()
        target = guard.target_ns()
        held = self.held
        due: set[int] = set()
        nxt = self._serve_due(due)
        advanced = False
        for _ in range(REALTIME_CATCH_UP):
            t = sim.t_ns
            if sim.finished:
                break
            hold = team_hold(sim.grid, t, nxt - t)
            if t + hold > target:  # not due yet (also when rows are due at t: they are served now)
                break
            k = sim.k
            # a row observed at step k misses it when its command of step k is not in yet (also a
            # row due at a step a catch-up goes past: its sample time passed without its command)
            served = self.served_step == k
            missing = served & (held.step != k)
            self.missing_commands += int(np.count_nonzero(missing))
            guard.count_step(k, held.step, served, hold / 1e9)
            u, modes, brakes = self.policy.applied(held, k, now, t)
            # the hold ends at the next sample of a row whose rule was broken even by T / 2^J
            answered = held.step == self.served_step
            saturated = bool(np.any(held.hold_saturated & answered & (nxt == t + hold)))
            sim.advance(u, modes, 0, allow_handover=True, hold_ns=hold, saturated=saturated, brakes=brakes)
            if sim.stop_reason:
                self._blame_replaced(self.policy.replaced(held, t))
            if sim.k == k:  # stopped before integrating
                break
            advanced = True
            nxt = self._serve_due(due)
            if due and hold < sim.period_ns:
                # a shortened hold ends at a sample time some row asked for: it is published at
                # its own step, and the wall time that costs is not caught up (short holds slow
                # the run down while they last rather than skip an agent's sample)
                guard.pace.hold_back(now, sim.t_ns)
                break
        if advanced:
            self.step_wall = now
            self._respond_to_overload(guard.check(sim.k, sim.t_ns))
        # the rows due at an earlier step of this tick (the simulator caught up) get the newest
        for r in due:
            self.served_ns[r] = sim.t_ns
            self.served_step[r] = sim.k
            self.ledger.served(r, sim.k)
        self.due = sorted(due)
        if not sim.finished:
            self._next_hold_ns = team_hold(sim.grid, sim.t_ns, self.next_sample_ns() - sim.t_ns)
        if sim.finished:
            self.end()
        return advanced or bool(due)

    def _blame_replaced(self, replaced: NDArray[np.bool_]) -> None:
        """Realtime: an invariant broke over a hold in which some agents' commands had been
        replaced by their failsafe (an agent killed, cut off or far behind): the run stops as the
        fault it is, naming those agents and their silence, then the violation (kept in the
        summary)."""
        sim = self.sim
        rows = np.flatnonzero(replaced)
        if not len(rows) or self.exit_code != ExitCode.OK:
            return
        self.timed_out = [int(sim.ids[r]) for r in rows]
        held = self.held
        silence = ", ".join(
            f"agent_{sim.ids[r]} sent no command for {(sim.t_ns - held.time_ns[r]) / 1e9:.2f} s sim "
            f"(last: step {held.step[r]})"
            if held.step[r] >= 0
            else f"agent_{sim.ids[r]} sent no command since the start ({sim.time:.2f} s sim)"
            for r in rows
        )
        whose = "its held command" if len(rows) == 1 else "their held commands"
        instead = "passive zero force" if self.config.failsafe == "zero" else "failsafe law"
        reason = f"{silence}: {whose} expired ({instead}) before the {sim.stop_reason}"
        self._note("error", f"{reason}: stopping the run")
        sim.stop_reason = reason
        self.exit_code = ExitCode.FAULT
        self.end()

    def _respond_to_overload(self, action: overload.OverloadAction | None) -> None:
        """A rate change is noted (the pace already follows it; `tick_period` changed); a stop ends
        the run naming the agents that fell behind (`ExitCode.FAULT`)."""
        if action is None:
            return
        t = self.sim.time
        if isinstance(action, overload.Raised):
            self._note(
                "info",
                f"the team kept up: rate raised from {action.old:.3g} to {action.new:.3g} at t = {t:.2f} s",
            )
            return
        who = ", ".join(f"agent_{a}" for a in action.agents)
        if isinstance(action, overload.Lossy):
            self._note(
                "warn",
                f"{who}: up to {action.missing_share:.0%} of their commands missing, but lost on "
                f"the link (at least {action.lost_share:.0%} of their observations, at most "
                f"{action.overload_share:.0%} missing otherwise): loss, not overload; rate kept "
                f"(t = {t:.2f} s)",
            )
            return
        if isinstance(action, overload.Stop):
            self._note(
                "error",
                f"{who} fell behind: {action.reason}; stopping the run "
                f"(on_overload {self.config.on_overload})",
            )
            self._stop_fault(f"{who} fell behind: {action.reason}")
        else:
            self._note(
                "warn",
                f"{who} behind ({action.missing_share:.0%} of the team's commands missing, "
                f"{action.overload_share:.0%} not lost on the link: overload): rate lowered "
                f"from {action.old:.3g} to {action.new:.3g} at t = {t:.2f} s",
            )

    # -- events, status, conflicts -----------------------------------------------------------

    def offer_event(self, event: GoalEvent, step: int) -> bool:
        """A goal event from the event topic (emitted at `step`); True when it is new to the record.
        An event the physics contradicts (`TeamStepper.claim_problem`: no point of interest, not a
        team member, the agent not at the point) is a rejected claim: counted (`rejected_claims`),
        noted, and kept out of the record and of the history re-sent to restarted agents."""
        problem = self.sim.claim_problem(event, step)
        if problem is not None:
            self.rejected_claims += 1
            self._note("warn", f"goal event of turn {event.turn} rejected: {problem}")
            return False
        self.events.setdefault(event.turn, RelayedEvent(step, event))
        if event.turn < self.events_received:
            return False
        self.events_received = event.turn + 1
        return self.sim.record_event(event, step)

    def offer_status(self, r: int, dropped: int, conflicts: int, last_conflict: EventConflict | None) -> None:
        """Row r's AgentStatus: its dropped-input count and its event conflicts since start."""
        self.dropped_by_agent[self.sim.ids[r]] = dropped
        if conflicts > self.conflicts_by_agent[r] and last_conflict is not None:
            self.offer_conflict(r, last_conflict)  # the newest (a status is sent per conflict)
            self.conflicts_by_agent[r] = conflicts

    def offer_rejections(self, r: int, by_topic: Mapping[str, Mapping[str, int]]) -> None:
        """Row r's status: the messages its agent refused so far, per topic and reason."""
        self.agent_rejections[r] = {t: dict(c) for t, c in by_topic.items()}

    def rejected_messages(self) -> dict[str, dict[str, dict[str, int]]]:
        """{receiver: {topic: {reason: count}}}: "simulator" and each agent that refused any."""
        out = {"simulator": self.rejections.summary()} if self.rejections.total else {}
        for r, by_topic in sorted(self.agent_rejections.items()):
            if by_topic:
                out[f"agent_{self.sim.ids[r]}"] = {
                    t: dict(sorted(c.items())) for t, c in sorted(by_topic.items())
                }
        return out

    def stop_refused(self, topic: str, reason: str) -> None:
        """`strict`: a refused message stops the run as a violation of the closed team (exit 1)."""
        if self.sim.stop_reason:
            return
        self._note("error", f"refused a message on {topic} ({reason}) with strict on: stopping the run")
        self.sim.stop(f"refused a message on {topic} ({reason}; strict)")
        self.exit_code = ExitCode.VIOLATION
        self.end()

    def offer_conflict(self, r: int, conflict: EventConflict) -> None:
        """Row r could not apply a goal event: a hybrid_conflict violation; the run stops."""
        sim = self.sim
        aid = sim.ids[r]
        self.conflicts_by_agent[r] += 1
        self.event_conflicts += 1
        sim.hybrid_violations.append(
            Violation("hybrid_conflict", conflict.time, (aid, conflict.agent), float(conflict.turn))
        )
        sim.stop(f"agent {aid} could not apply the event of turn {conflict.turn}: {conflict.reason}")
        self._note("error", f"agent_{aid}: event conflict: {conflict.reason}: stopping the run")

    # -- resume ------------------------------------------------------------------------------

    def resume(self, r: int) -> Resume | None:
        """Row r's process asks to resume (idempotent). Before time starts the request says the
        process is ready (`unready`); at the end it is ignored."""
        if not self.started:
            self.ready[r] = True
            return None
        if self.finishing_since is not None:
            return None
        sim = self.sim
        turns = sorted(self.events)[self._events_republished :]
        self._events_republished = len(self.events)
        last = self.last_cmd[r]
        resend = bool(self.held.step[r] != sim.k)
        if resend and self.lockstep and self._timeout_restarted_at != sim.k:
            # the step is published again: its timeout restarts, once per step, so a step is held
            # at most twice the step timeout however often an agent asks
            self._timeout_restarted_at = sim.k
            self.step_wall = self.clock.now()
        if not self.lockstep:  # a new process does not answer what its former one was sent
            self.ledger.forget(r)
        if resend and not self.lockstep:  # realtime: the observation sent again is its newest sample
            self.served_ns[r] = sim.t_ns
            self.served_step[r] = sim.k
            self.ledger.served(r, sim.k)
        notice = None
        if last is not None or sim.k > 0:  # not a fresh agent's request that crossed the start
            what = f"step {last.step}" if last is not None else "none"
            notice = Notice(
                "info",
                f"agent_{sim.ids[r]} asked to resume at step {sim.k} "
                f"(t = {sim.time:.2f} s; last command {what})",
            )
        return Resume(restore_of(last, sim.ids[r]), [self.events[t] for t in turns], resend, notice)

    # -- timeouts and the end ----------------------------------------------------------------

    def housekeeping(self) -> bool:
        """Timeouts and the end of the run; True when the run is over (the caller calls `finish`)."""
        sim = self.sim
        if not self.started:
            return False
        now = self.clock.now()
        if self.finishing_since is not None:
            expected = sim.events_emitted if self.lockstep else 0
            complete = len(sim.events) >= expected and sim.last_controller_state_complete()
            wait = self.config.final_wait
            if not self.lockstep:
                wait = min(wait, REALTIME_FINAL_WAIT)
            return complete or now - self.finishing_since > wait
        if self.lockstep and sim.stop_reason:
            if now - self.step_wall > self.config.final_wait:
                self.end()
            return False
        timeout = self.config.step_timeout
        if self.lockstep and now - self.step_wall > timeout:
            self.timed_out = [a for r, a in enumerate(sim.ids) if self.held.step[r] != sim.k]
            who = ", ".join(f"agent_{a}" for a in self.timed_out)
            self._note(
                "error",
                f"{who} did not answer step {sim.k} (t = {sim.time:.2f} s) within "
                f"{timeout:g} s: stopping the run",
            )
            self._stop_fault(f"{who} did not answer step {sim.k} within {timeout:g} s")
        elif not self.lockstep and bool(np.any(now - self.held.wall > timeout)):
            held = self.held
            timed_out = now - held.wall > timeout
            silent = np.flatnonzero(timed_out)
            too = np.flatnonzero(self.policy.expired(held, sim.t_ns) & ~timed_out)
            self.timed_out = [int(sim.ids[r]) for r in silent]
            self.silent_too = [int(sim.ids[r]) for r in too]
            who = ", ".join(f"agent_{a}" for a in self.timed_out)
            last = ", ".join(f"step {held.step[r]}" if held.step[r] >= 0 else "none" for r in silent)
            also = "".join(
                f"; agent_{sim.ids[r]} silent too for {now - held.wall[r]:.2f} s, its held command "
                f"expired (last: step {held.step[r]})"
                for r in too
            )
            self._note(
                "error",
                f"{who} sent no command for {timeout:g} s (last: {last}; "
                f"t = {sim.time:.2f} s){also}: stopping the run",
            )
            self._stop_fault(f"{who} sent no command for {timeout:g} s{also}")
        return False

    def _stop_fault(self, reason: str) -> None:
        self.sim.stop(reason)
        self.exit_code = ExitCode.FAULT
        self.end()

    def interrupt(self) -> None:
        self.sim.stop("interrupted")
        self.exit_code = ExitCode.INTERRUPTED

    def wall_time(self) -> float:
        """Clock time since the start [s] (0 before it)."""
        return self.clock.now() - self.wall0 if self.started else 0.0

    def _answers_by_agent(self) -> dict[str, dict[str, int]]:
        """Realtime, per agent id: what became of the observations sent to it (`AnswerLedger`)."""
        led = self.ledger
        return {
            str(a): {
                "on_time": int(led.on_time[r]),
                "late": int(led.late[r]),
                "lost": int(led.lost[r]),
                "lost_observations": int(led.lost_observations[r]),
                "lost_commands": int(led.lost_commands[r]),
                "skipped": int(led.skipped[r]),
                "open": led.open(r),
            }
            for r, a in enumerate(self.sim.ids)
        }

    def finish(
        self,
        plans: Mapping[int, Any],
        out_dir: str | Path | None = None,
        trajectory: Mapping[str, np.ndarray] | None = None,
    ) -> Outcome:
        """The summary (the stepper's keys plus `SESSION_KEYS`), written to `out_dir` when given,
        and the exit code."""
        sim = self.sim
        wall = self.wall_time()
        extra: dict[str, Any] = {
            "mode": self.config.mode,
            "rate": self.config.rate if not self.lockstep else None,
            "late_commands": self.late_commands,
            "missing_commands": self.missing_commands,
            "lost_samples": int(self.ledger.lost.sum()),
            "lost_observations": int(self.ledger.lost_observations.sum()),
            "lost_commands": int(self.ledger.lost_commands.sum()),
            "answers_by_agent": {} if self.lockstep else self._answers_by_agent(),
            "invalid_commands": self.invalid_commands,
            "rejected_claims": self.rejected_claims,
            "rejected_messages": self.rejected_messages(),
            "handover_steps": sim.handover_steps,
            "handover_overlap_steps": sim.overlap_steps,
            "longest_handover_overlap": sim.longest_overlap,
            "timed_out_agents": self.timed_out,
            "silent_agents": self.silent_too,
            "dropped_messages": {str(a): c for a, c in sorted(self.dropped_by_agent.items())},
            "event_conflicts": self.event_conflicts,
            "real_time_factor": sim.time / wall if wall > 0 else None,
        }
        extra.update(self.overload.summary() if self.overload is not None else overload.neutral_summary())
        if out_dir:
            summary = sim.write(
                out_dir, wall, plans, extra, backend=self.config.backend, trajectory=trajectory
            )
        else:
            summary = sim.summary(wall, plans, extra, backend=self.config.backend)
        if self.exit_code == ExitCode.OK and not summary["ok"]:
            self.exit_code = ExitCode.VIOLATION
        return Outcome(summary, self.exit_code)
