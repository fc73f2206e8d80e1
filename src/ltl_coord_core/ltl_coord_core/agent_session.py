"""One agent between its messages, without ROS: :class:`~ltl_coord_core.agent_core.AgentCore` plus
what the agent node did around it — the restart gate (resume until the first answer, hold the
samples of later steps until the simulator's `Restore`), the `a_hat_next` each command carries,
the status cadence, the count of dropped inputs, the event conflicts to report and the watchdog.

The agent node turns messages into samples, calls a method here and publishes the `AgentReply`;
the in-process run calls `answer` and relays the events. Both therefore send the same commands.

Restart: until the agent answers a step it asks the simulator to resume (`wants_resume`). A
restarted process gets back its last accepted command (`offer_restore`: step, stamp,
a_hat_next) and holds the state/sensing of steps > 0 until then (realtime: the newest of each
kind only); a process with nothing to resume gets a fresh start (N0(i) from the scenario). After
the first answer a repeat of that step (the simulator re-sends it per resume request) is ignored.

Watchdog: after the first state or sensing, none for `state_timeout` [s] of the injected clock
means the simulator is gone: `check_watchdog` returns the zero-force passive command for the
next step (once), requesting the shortest hold T / 2^J (it knows nothing current to hold longer),
with `brake` set: the simulator applies at once the failsafe law of the last answered step
(`ltl_coord_core.control.failsafe`), as the simulator does to a held command that expired.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple, TypeVar

from ltl_coord_core.agent_core import (
    AgentCore,
    InvalidInput,
    SensingSample,
    StateSample,
    StepOutput,
    scenario_initial_neighbours,
)
from ltl_coord_core.clock import Clock
from ltl_coord_core.commands import MODE_ACTIVE, MODE_PASSIVE, NO_EVENT, Command, EventConflict, Restore
from ltl_coord_core.control.failsafe import ZERO_LAW
from ltl_coord_core.control.hybrid import GoalEvent
from ltl_coord_core.ltl.planner import Plan
from ltl_coord_core.scenario import Scenario
from ltl_coord_core.sim.overload import HELD_AGE_MAX

# Steps between two status reports when nothing changes (a status is also due at every change of
# mode, kappa, plan index, turns applied or dropped count, at every goal event and at every event
# conflict): the simulator records every step from the commands, and a status per agent per step
# was a measurable share of a lockstep step.
STATUS_EVERY = 10
DEFAULT_STATE_TIMEOUT = 15.0  # [s] wall; see the agent node's parameter `state_timeout`
_Sample = TypeVar("_Sample", StateSample, SensingSample, GoalEvent)


def command_of(agent_id: int, out: StepOutput, a_hat_next: float, sent: int = 0) -> Command:
    """The command of one answered step; `a_hat_next` = a_hat_i(t_{k+1}) [N*s/m^2 for fbar in m];
    `sent`: the commands published so far with this one (`Command.commands_sent`)."""
    u = out.u.tolist()
    return Command(
        agent_id,
        out.step,
        round(out.time * 1e9),
        (u[0], u[1], u[2]),
        MODE_ACTIVE if out.active else MODE_PASSIVE,
        out.event.turn if out.event is not None else NO_EVENT,
        out.a_hat,
        out.kappa,
        out.plan_index,
        out.goal_distance,
        a_hat_next,
        out.hold_ns,
        out.hold_saturated,
        out.failsafe,
        False,
        sent,
    )


class StatusReport(NamedTuple):
    """One AgentStatus to publish."""

    output: StepOutput | None  # the step it describes (None: no step answered yet)
    dropped: int  # inputs dropped since start
    conflicts: int  # event conflicts since start
    last_conflict: EventConflict | None


@dataclass(slots=True)
class AgentReply:
    """What the node publishes after one input: commands (one per answered step, with the step's
    output behind it), the status reports due, new event conflicts and log lines."""

    commands: list[Command] = field(default_factory=list)
    outputs: list[StepOutput] = field(default_factory=list)
    statuses: list[StatusReport] = field(default_factory=list)
    conflicts: list[EventConflict] = field(default_factory=list)
    dropped: InvalidInput | None = None
    first_answer: bool = False  # this reply answers the agent's first step: resume requests stop
    notes: list[str] = field(default_factory=list)  # info log lines

    def extend(self, other: AgentReply) -> None:
        self.commands += other.commands
        self.outputs += other.outputs
        self.statuses += other.statuses
        self.conflicts += other.conflicts
        self.dropped = other.dropped or self.dropped
        self.first_answer = self.first_answer or other.first_answer
        self.notes += other.notes


class AgentSession:
    """See the module doc. `n0_restart`: N0(i) from the scenario's initial positions (what the agent
    sensed at t0), used on a restore or a fresh start."""

    def __init__(
        self,
        core: AgentCore,
        n0_restart: frozenset[int],
        clock: Clock,
        state_timeout: float = DEFAULT_STATE_TIMEOUT,
    ) -> None:
        self.core = core
        self.n0_restart = n0_restart
        self.clock = clock
        self.state_timeout = state_timeout  # [s]
        self.first_answer: int | None = None
        self.restored = False
        self.held: list[StateSample | SensingSample] = []  # samples of steps > 0 before the restore
        self.last_input: float | None = None  # clock time of the latest state or sensing [s]
        self.watchdog_fired = False
        self.dropped: dict[str, int] = {}
        self.dropped_total = 0
        self.commands_sent = 0  # [1] by this process: each command carries the count
        self._conflicts_reported = 0
        self._last_status_key: tuple[int, int, int, int, int] | None = None
        self._last_output: StepOutput | None = None

    @classmethod
    def from_scenario(
        cls,
        scenario: Scenario,
        agent_id: int,
        plan: Plan,
        clock: Clock,
        latest_only: bool = False,
        state_timeout: float = DEFAULT_STATE_TIMEOUT,
        held_age_max: float = HELD_AGE_MAX,
    ) -> AgentSession:
        """`held_age_max` [s] sim: how long the simulator holds a command before its failsafe law
        (the agent's stated stopping distance assumes it)."""
        core = AgentCore.from_scenario(
            scenario, agent_id, plan, latest_only=latest_only, held_age_max=held_age_max
        )
        return cls(core, scenario_initial_neighbours(scenario, agent_id), clock, state_timeout)

    @property
    def agent_id(self) -> int:
        return self.core.agent_id

    @property
    def wants_resume(self) -> bool:
        """Resume requests are due until the first answer."""
        return self.first_answer is None

    # -- inputs ------------------------------------------------------------------------------

    def offer_state(self, sample: StateSample) -> AgentReply:
        return AgentReply() if self._hold(sample) else self._offer(self.core.offer_state, sample)

    def offer_sensing(self, sample: SensingSample) -> AgentReply:
        return AgentReply() if self._hold(sample) else self._offer(self.core.offer_sensing, sample)

    def _offer(self, offer: Callable[[_Sample], list[StepOutput]], sample: _Sample) -> AgentReply:
        try:
            return self._reply(offer(sample))
        except InvalidInput as exc:
            return self.drop(exc)

    def offer_event(self, event: GoalEvent, step: int) -> AgentReply:
        """A goal event from the event topic, emitted at control step `step`."""
        return self._offer(lambda e: self.core.offer_event(e, step), event)

    def answer(self, state: StateSample, sensing: SensingSample) -> AgentReply:
        """Answer step k from the simulator's own arrays (the in-process run: `AgentCore.answer`)."""
        return self._reply([self.core.answer(state, sensing)])

    def drop(self, exc: InvalidInput) -> AgentReply:
        """Count an input that must not be used (also a message that could not be decoded)."""
        self.dropped[exc.kind] = self.dropped.get(exc.kind, 0) + 1
        self.dropped_total += 1
        return AgentReply(dropped=exc)

    def _hold(self, sample: StateSample | SensingSample) -> bool:
        """True when `sample` is not for the core now: a step > 0 before the first answer and
        before the restore (held; realtime keeps the newest of each kind), or a repeat of the first
        step answered."""
        self.last_input = self.clock.now()
        if self.first_answer is not None:
            return sample.step == self.first_answer == self.core.last_step
        if sample.step > 0 and not self.restored:
            if self.core.latest_only:
                self.held = [h for h in self.held if type(h) is not type(sample)]
            self.held.append(sample)
            return True
        return False

    def offer_restore(self, restore: Restore) -> AgentReply:
        """The simulator's answer to a resume request: resume after the last accepted command
        (kappa_i and s_i come from the event history) or start fresh; then the held samples."""
        if self.restored or self.first_answer is not None or restore.agent_id != self.agent_id:
            return AgentReply()
        self.restored = True
        if restore.fresh_start:
            self.core.fresh_start(self.n0_restart)
            reply = self._reply([])
            reply.notes.append("time runs and no command of this agent was accepted yet: fresh start")
        else:
            reply = self._reply(
                self.core.restore(restore.step, restore.a_hat_next, self.n0_restart, restore.time_ns)
            )
            reply.notes.append(
                f"restarted: resuming after step {restore.step} (a_hat {restore.a_hat_next:.6g}, kappa "
                f"{restore.kappa}, plan index {restore.plan_index} at that step)"
            )
        held, self.held = self.held, []
        for sample in held:
            if sample.step > self.core.last_step:
                reply.extend(
                    self.offer_state(sample)
                    if isinstance(sample, StateSample)
                    else self.offer_sensing(sample)
                )
        return reply

    # -- outputs -----------------------------------------------------------------------------

    def _reply(self, outputs: list[StepOutput]) -> AgentReply:
        core = self.core
        conflicts: list[EventConflict] = []
        if len(core.conflicts) > self._conflicts_reported:
            conflicts = core.conflicts[self._conflicts_reported :]
            self._conflicts_reported = len(core.conflicts)
        first = False
        if outputs and self.first_answer is None:
            self.first_answer = outputs[0].step
            self.held = []
            first = True
        aid = core.agent_id
        last = len(outputs) - 1
        commands: list[Command] = []
        statuses: list[StatusReport] = []
        for n, out in enumerate(outputs):
            key = (int(out.active), out.kappa, out.plan_index, out.turns_applied, self.dropped_total)
            if out.step % STATUS_EVERY == 0 or key != self._last_status_key or out.event is not None:
                self._last_status_key = key
                statuses.append(self._status(out))
            # a_hat_i(t_{k+1}): what the core holds after this step (eq. (4))
            a_hat_next = outputs[n + 1].a_hat if n < last else core.a_hat
            commands.append(command_of(aid, out, a_hat_next, self._count_sent()))
        if outputs:
            self._last_output = outputs[-1]
        if conflicts and not statuses:
            statuses.append(self._status(self._last_output))
        return AgentReply(commands, outputs, statuses, conflicts, None, first)

    def _status(self, out: StepOutput | None) -> StatusReport:
        conflicts = self.core.conflicts
        return StatusReport(out, self.dropped_total, len(conflicts), conflicts[-1] if conflicts else None)

    def status_now(self) -> StatusReport:
        """A status of the last answered step (e.g. after a dropped input)."""
        return self._status(self._last_output)

    # -- watchdog ----------------------------------------------------------------------------

    def silence(self) -> float:
        """Clock time since the latest state or sensing [s] (0 before the first)."""
        return 0.0 if self.last_input is None else self.clock.now() - self.last_input

    def check_watchdog(self) -> Command | None:
        """The braking passive command for the step after the last answered one, once, when no
        state or sensing came for `state_timeout` [s] after the first; else None. It asks the
        simulator to apply at once the failsafe law of the last answered step (`brake`)."""
        if self.last_input is None or self.watchdog_fired or self.silence() <= self.state_timeout:
            return None
        self.watchdog_fired = True
        core = self.core
        k = core.last_step + 1
        return Command(
            core.agent_id,
            k,
            round(k * core.control_period * 1e9),
            (0.0, 0.0, 0.0),
            MODE_PASSIVE,
            NO_EVENT,
            core.a_hat,
            core.hybrid.kappa,
            core.hybrid.s,
            math.nan,
            core.a_hat,
            # nothing sensed recently: the next sample as soon as the grid allows, T / 2^J
            core.hold_rule.grid.hold_ns(core.hold_rule.grid.halvings),
            False,
            self._last_output.failsafe if self._last_output is not None else ZERO_LAW,
            True,
            self._count_sent(),
        )

    def _count_sent(self) -> int:
        """The count the next command carries (`Command.commands_sent`)."""
        self.commands_sent += 1
        return self.commands_sent
