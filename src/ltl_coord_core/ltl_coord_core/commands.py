"""The samples exchanged between an agent and the simulator besides state and sensing: a command
u_i(k) with the controller state behind it (ControlInput), the simulator's answer to a restarted
agent's resume request (Restore), and an event conflict an agent reports (AgentStatus)."""

from __future__ import annotations

from typing import NamedTuple

from ltl_coord_core.control.failsafe import ZERO_LAW, FailsafeLaw

MODE_PASSIVE = 0  # md_i = 0 (ControlInput.MODE_PASSIVE)
MODE_ACTIVE = 1  # md_i = 1 (ControlInput.MODE_ACTIVE)
NO_EVENT = -1  # Command.event_turn when no goal event was emitted at the step


class Command(NamedTuple):
    """One agent's answer to step k (a NamedTuple: one per agent per step)."""

    agent_id: int
    step: int
    time_ns: int  # t_k of the step answered [ns]
    u: tuple[float, float, float]  # u_i [N]
    mode: int  # MODE_PASSIVE or MODE_ACTIVE (anything else is not a command)
    event_turn: int  # turn of the goal event emitted at this step, or NO_EVENT
    a_hat: float  # a_hat_i(t_k) [N*s/m^2 for fbar in m]
    kappa: int
    plan_index: int
    goal_distance: float  # [m]
    a_hat_next: float  # a_hat_i(t_{k+1}) after eq. (4) [N*s/m^2 for fbar in m]
    hold_ns: int  # requested hold from t_k [ns] (the agent's next sample time is t_k + hold_ns)
    # the agent's sample-time rule was broken even by the shortest hold T / 2^J it requests (not on
    # the ControlInput wire yet: a command decoded from a message says False)
    hold_saturated: bool = False
    # the onboard failsafe law the simulator applies once this command is held past held_age_max
    # (`ltl_coord_core.control.failsafe`; ZERO_LAW: the passive zero force) ...
    failsafe: FailsafeLaw = ZERO_LAW
    # ... or at once when `brake` (the agent's watchdog: it knows nothing current to command)
    brake: bool = False
    # commands the agent's process published so far, this one included (0: not counted); the
    # simulator splits what was lost on a best-effort link by it (`sim.answer_ledger`)
    commands_sent: int = 0


class Restore(NamedTuple):
    """The simulator's answer to a resume request: the agent's last accepted command, or a fresh
    start when it accepted none (then the other fields are unset)."""

    agent_id: int
    fresh_start: bool
    step: int = 0
    time_ns: int = 0  # t of that step [ns]
    a_hat_next: float = 0.0  # [N*s/m^2 for fbar in m]
    kappa: int = 0
    plan_index: int = 0


def restore_of(command: Command | None, agent_id: int) -> Restore:
    """What a restarted agent gets back: its last accepted command, or a fresh start."""
    if command is None:
        return Restore(agent_id, True)
    return Restore(
        agent_id, False, command.step, command.time_ns, command.a_hat_next, command.kappa, command.plan_index
    )


class EventConflict(NamedTuple):
    """A goal event an agent could not apply (Algorithm 1 would diverge from the team's)."""

    turn: int
    agent: int  # the agent the rejected event names
    time: float  # that event's time t_k [s]
    reason: str
