"""TeamSession and AgentSession on a hand-driven clock (`ManualClock`): the run policy the nodes
and the in-process run share. Expected values come from the rules themselves (which agent was
silent, which step a command names, how many periods the clock moved), not from a run."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from lockstep_harness import samples_of
from ltl_coord_core.agent_core import StateSample
from ltl_coord_core.agent_session import AgentSession
from ltl_coord_core.clock import ManualClock
from ltl_coord_core.commands import MODE_ACTIVE, MODE_PASSIVE, NO_EVENT, Command, EventConflict, Restore
from ltl_coord_core.control.failsafe import FailsafeLaw
from ltl_coord_core.control.hybrid import GoalEvent
from ltl_coord_core.exit_codes import ExitCode
from ltl_coord_core.sim import overload
from ltl_coord_core.sim.stepper import TeamStepper
from ltl_coord_core.sim.team_session import SESSION_KEYS, HeldCommands, SessionConfig, TeamSession

TIMEOUT = 2.0  # [s] of the manual clock


def _command(
    aid: int,
    step: int,
    mode: int = MODE_PASSIVE,
    u=(0.0, 0.0, 0.0),
    a_hat_next: float = 0.25,
    event_turn: int = NO_EVENT,
) -> Command:
    return Command(aid, step, step * 10_000_000, u, mode, event_turn, 0.2, 1, 0, 1.0, a_hat_next, 10_000_000)


def _session(scenario, mode: str = "lockstep", duration: float = 1.0) -> tuple[TeamSession, ManualClock]:
    clock = ManualClock(100.0)
    session = TeamSession(
        TeamStepper(scenario, duration=duration), SessionConfig("inprocess", mode, TIMEOUT, rate=1.0), clock
    )
    return session, clock


def _answer_all(session: TeamSession) -> bool:
    """Every agent's command of the current step (agent 1 active: the paper's priority 1)."""
    advanced = False
    for r, aid in enumerate(session.sim.ids):
        mode = MODE_ACTIVE if r == 0 else MODE_PASSIVE
        advanced = session.offer_command(r, _command(aid, session.sim.k, mode))
    return advanced


def test_lockstep_barrier_waits_for_every_agent(scenario):
    session, _ = _session(scenario)
    session.start()
    sim = session.sim
    for r, aid in enumerate(sim.ids[:-1]):
        assert not session.offer_command(r, _command(aid, 0, MODE_ACTIVE if r == 0 else MODE_PASSIVE))
    assert sim.k == 0
    assert session.offer_command(len(sim.ids) - 1, _command(sim.ids[-1], 0))
    assert sim.k == 1


def test_lockstep_holds_the_smallest_request_on_the_aligned_grid(scenario):
    """T = 10 ms: requests T, T/4 (one agent) give a hold of T/4; from t = T/4 requests of T and
    2 T give T/4 (alignment: the next sample is the multiple of T/2, then of T); a request off the
    grid (3 ms) is rounded down to T/4, a saturated one counted; the statistics follow."""
    session, _ = _session(scenario)
    session.start()
    sim = session.sim

    def step(holds, saturated=()):
        for r, aid in enumerate(sim.ids):
            c = _command(aid, sim.k, MODE_ACTIVE if r == 0 else MODE_PASSIVE)
            session.offer_command(r, c._replace(hold_ns=holds[r], hold_saturated=r in saturated))

    t = 10_000_000
    n = len(sim.ids)
    step([t] * (n - 1) + [t // 4])
    assert sim.t_ns == t // 4 and (sim.short_holds, sim.shrunk_steps) == (1, 1)
    step([t] * (n - 1) + [2 * t])
    assert sim.t_ns == t // 2 and (sim.short_holds, sim.shrunk_steps) == (2, 1)  # regrowth
    step([t] * n)
    assert sim.t_ns == t and sim.short_holds == 3
    step([3_000_000] + [t] * (n - 1))
    assert sim.t_ns == t + t // 4 and sim.shrunk_steps == 2
    step([78_125] * 2 + [t] * (n - 2), saturated={1})
    assert sim.t_ns == t + t // 4 + 78_125 and sim.saturated_holds == 1 and sim.min_hold_ns == 78_125
    assert sim.rec_t[: sim.k + 1].tolist() == [0, t // 4, t // 2, t, t + t // 4, t + t // 4 + 78_125]


def test_lockstep_late_future_foreign_and_bad_mode_commands_are_counted(scenario):
    session, _ = _session(scenario)
    session.start()
    _answer_all(session)  # now at step 1
    a = session.sim.ids[1]
    session.offer_command(1, _command(a, 0))  # an older step
    session.offer_command(1, _command(a, 5))  # a later step
    session.offer_command(1, _command(session.sim.ids[2], 1))  # another agent's id on this row
    session.offer_command(1, _command(a, 1, mode=7))  # not a command mode
    assert (session.late_commands, session.invalid_commands) == (1, 3)
    assert session.sim.k == 1 and session.held.step[1] == 0


def test_lockstep_timeout_names_the_silent_agent(scenario):
    session, clock = _session(scenario)
    session.start()
    silent = session.sim.ids[3]
    for r, aid in enumerate(session.sim.ids):
        if aid != silent:
            session.offer_command(r, _command(aid, 0, MODE_ACTIVE if r == 0 else MODE_PASSIVE))
    clock.advance(TIMEOUT * 0.9)
    assert not session.housekeeping() and not session.sim.stop_reason
    clock.advance(TIMEOUT * 0.2)
    assert not session.housekeeping()
    assert session.timed_out == [silent] and session.exit_code == ExitCode.FAULT
    assert session.sim.stop_reason == f"agent_{silent} did not answer step 0 within {TIMEOUT:g} s"
    assert any(level == "error" and f"agent_{silent}" in text for level, text in session.notices())
    clock.advance(session.config.final_wait + 0.1)
    assert session.housekeeping()  # over: the caller finishes
    summary, code = session.finish({})
    assert code == ExitCode.FAULT and summary["timed_out_agents"] == [silent] and not summary["ok"]


def test_a_resume_restarts_the_step_timeout_once_however_often_it_is_asked(scenario):
    session, clock = _session(scenario)
    session.start()
    silent = session.sim.ids[3]
    for r, aid in enumerate(session.sim.ids):
        if aid != silent:
            session.offer_command(r, _command(aid, 0, MODE_ACTIVE if r == 0 else MODE_PASSIVE))
    clock.advance(TIMEOUT * 0.9)
    assert session.resume(3).resend_state  # the first request: the step's timeout restarts
    clock.advance(TIMEOUT * 0.9)
    assert not session.housekeeping() and not session.sim.stop_reason
    # an agent that keeps asking but never answers does not hold the step for ever
    assert session.resume(3).resend_state
    clock.advance(TIMEOUT * 0.05)
    assert session.resume(3).resend_state
    clock.advance(TIMEOUT * 0.1)
    assert not session.housekeeping()
    assert session.timed_out == [silent] and session.exit_code == ExitCode.FAULT


def test_a_resume_request_before_the_start_marks_its_agent_ready(scenario):
    session, _ = _session(scenario)
    ids = list(session.sim.ids)
    assert session.unready() == ids
    assert session.resume(1) is None and session.resume(1) is None  # idempotent
    assert session.unready() == ids[:1] + ids[2:]
    for r in range(len(ids)):
        session.resume(r)
    assert session.unready() == []


def test_resume_answers_last_accepted_command_or_fresh_start(scenario):
    session, _ = _session(scenario)
    assert session.resume(0) is None  # before time starts
    session.start()
    first = session.resume(0)
    assert first.restore == Restore(session.sim.ids[0], True) and first.resend_state and first.events == []
    _answer_all(session)
    event = GoalEvent(0, 0.01, session.sim.ids[0], "c2", frozenset({"r1"}), 0, (1.0, 2.0, 0.0))
    # the claim must hold for the record to keep it: the agent was at c2 at step 0
    session.sim.rec_x[0, 0] = scenario.points["c2"]
    assert session.offer_event(event, 0)
    answer = session.resume(2)
    expected = _command(session.sim.ids[2], 0)
    assert answer.restore == Restore(
        expected.agent_id,
        False,
        0,
        expected.time_ns,
        expected.a_hat_next,
        expected.kappa,
        expected.plan_index,
    )
    assert answer.resend_state  # it has not answered step 1
    assert [e.event for e in answer.events] == [event]
    assert session.resume(2).events == []  # each event is published again once


def test_realtime_integrates_what_the_clock_is_due_with_the_policy(scenario):
    calls = []

    class Recording:
        def applied(self, held: HeldCommands, step: int, now: float, t_ns: int):
            calls.append((step, now))
            return np.zeros((len(held.u), 3)), held.modes.copy(), {}

    session, clock = _session(scenario, "realtime")
    session.policy = Recording()
    session.start()
    period = session.sim.period
    session.offer_command(0, _command(session.sim.ids[0], 0, MODE_ACTIVE))
    clock.advance(2.5 * period)
    assert session.tick_realtime()
    # floor(2.5) = 2 steps, the policy asked once per step at the tick's clock time
    assert session.sim.k == 2 and calls == [(0, clock.now()), (1, clock.now())]
    n = session.sim.n
    # step 0: all but agent 1; step 1 (the catch-up went past it): all
    assert session.missing_commands == (n - 1) + n
    assert session.due == list(range(n)) and session.served_step.tolist() == [2] * n
    session.offer_command(1, _command(session.sim.ids[1], 0))
    assert session.late_commands == 1


def test_realtime_silent_agent_stops_the_run(scenario):
    session, clock = _session(scenario, "realtime")
    session.start()
    clock.advance(TIMEOUT / 2)
    for r, aid in enumerate(session.sim.ids[1:], start=1):  # every agent but agent 1
        session.offer_command(r, _command(aid, 0))
    assert not session.housekeeping() and not session.timed_out
    clock.advance(TIMEOUT / 2 + 0.1)  # agent 1 silent since the start, the others for TIMEOUT / 2
    session.housekeeping()
    assert session.timed_out == [session.sim.ids[0]] and session.exit_code == ExitCode.FAULT


def test_realtime_timeout_names_the_agent_stopped_a_step_later_with_it(scenario):
    """Two agents stop at nearly the same time, one of them a few steps after the other: when the
    first one's silence passes the timeout, the second (silent a few steps less, its held command
    long expired) is named with it; the agents still answering are not. A timeout of 0.3 s: the
    robots braking on their held commands' laws keep every invariant that long."""
    timeout = 0.3  # [s] of the manual clock
    clock = ManualClock(100.0)
    config = SessionConfig("inprocess", "realtime", timeout, rate=1.0)
    session = TeamSession(TeamStepper(scenario, duration=1.0), config, clock)
    session.start()
    sim = session.sim
    first, second = 1, 3  # rows: their last commands answer steps 0 and LAST
    last = 5
    answering = [r for r in range(sim.n) if r not in (first, second)]
    for r in range(sim.n):
        session.offer_command(r, _command(sim.ids[r], 0, MODE_ACTIVE if r == 0 else MODE_PASSIVE))
    while session.exit_code == ExitCode.OK:
        clock.advance(sim.period)
        session.tick_realtime()
        for r in answering + ([second] if sim.k <= last else []):
            session.offer_command(r, _command(sim.ids[r], sim.k, MODE_ACTIVE if r == 0 else MODE_PASSIVE))
        if sim.k == last:
            second_answered = clock.now()
        session.housekeeping()
        assert clock.now() < 100.0 + 2 * timeout, "no timeout"
    assert session.timed_out == [sim.ids[first]] and session.silent_too == [sim.ids[second]]
    assert sim.stop_reason == (
        f"agent_{sim.ids[first]} sent no command for {timeout:g} s; agent_{sim.ids[second]} silent too "
        f"for {clock.now() - second_answered:.2f} s, its held command expired (last: step {last})"
    )
    summary, code = session.finish({})
    assert code == ExitCode.FAULT
    assert (summary["timed_out_agents"], summary["silent_agents"]) == ([sim.ids[first]], [sim.ids[second]])


def test_conflict_report_is_a_hybrid_violation_once(scenario):
    session, _ = _session(scenario)
    session.start()
    c = EventConflict(3, 2, 1.5, "turn 3 was already applied with another event")
    session.offer_status(1, 0, 1, c)
    session.offer_status(1, 0, 1, c)  # the same count again: no new conflict
    assert [v.to_dict() for v in session.sim.hybrid_violations] == [
        {"kind": "hybrid_conflict", "time": 1.5, "agents": [session.sim.ids[1], 2], "value": 3.0}
    ]
    reason = session.sim.stop_reason
    assert reason.startswith(f"agent {session.sim.ids[1]} could not apply the event of turn 3")


# -- AgentSession -----------------------------------------------------------------------------------


def _agent(scenario, plans, aid: int = 2) -> tuple[AgentSession, ManualClock]:
    clock = ManualClock()
    return AgentSession.from_scenario(scenario, aid, plans[aid], clock, state_timeout=TIMEOUT), clock


def test_agent_holds_later_steps_until_restore(scenario, plans):
    agent, _ = _agent(scenario, plans)
    sim = TeamStepper(scenario, duration=1.0)
    state, _ = samples_of(sim, sim.ids.index(2))
    later = state._replace(step=5, time_ns=50_000_000)
    assert agent.offer_state(later).commands == [] and agent.held == [later]
    reply = agent.offer_restore(Restore(2, True))
    assert agent.held == [] and reply.notes and reply.commands == []
    assert agent.wants_resume  # no step answered yet


def test_agent_answer_carries_a_hat_next_and_stops_resume(scenario, plans):
    agent, _ = _agent(scenario, plans)
    sim = TeamStepper(scenario, duration=1.0)
    state, sensing = samples_of(sim, sim.ids.index(2))
    agent.offer_state(state)
    reply = agent.offer_sensing(sensing)
    (cmd,) = reply.commands
    assert reply.first_answer and not agent.wants_resume
    assert cmd.step == 0 and cmd.a_hat == scenario.simulation.a_hat0
    assert cmd.a_hat_next == agent.core.a_hat  # a_hat after eq. (4) of this step
    assert agent.offer_state(state).commands == []  # the simulator's repeat of step 0 is ignored


def test_watchdog_fires_once_after_the_timeout(scenario, plans):
    agent, clock = _agent(scenario, plans)
    assert agent.check_watchdog() is None  # no state yet: nothing to watch
    sim = TeamStepper(scenario, duration=1.0)
    state, sensing = samples_of(sim, sim.ids.index(2))
    agent.offer_state(state)
    agent.offer_sensing(sensing)
    clock.advance(TIMEOUT)
    assert agent.check_watchdog() is None  # not over the timeout yet
    clock.advance(0.01)
    cmd = agent.check_watchdog()
    assert cmd is not None and cmd.step == 1 and cmd.u == (0.0, 0.0, 0.0) and cmd.mode == MODE_PASSIVE
    assert cmd.time_ns == round(scenario.simulation.control_period * 1e9) and math.isnan(cmd.goal_distance)
    assert cmd.hold_ns == 78_125  # nothing current sensed: the shortest hold T / 2^7
    # it brakes on the failsafe law of its last answered step (step 0), not on zero force
    answered = agent.core.last_step
    assert answered == 0 and cmd.brake
    assert cmd.failsafe == agent._last_output.failsafe and not cmd.failsafe.is_zero
    assert cmd.failsafe.gravity == tuple(float(c) for c in scenario.agent(2).gravity)
    assert agent.check_watchdog() is None


def test_agent_commands_carry_their_count_the_watchdog_s_too(scenario, plans):
    """Each command carries how many the process has published with it: 1 for the first, one more
    for each after, the watchdog's braking command included."""
    agent, clock = _agent(scenario, plans)
    sim = TeamStepper(scenario, duration=1.0)
    row = sim.ids.index(2)
    counts = []
    for _ in range(3):
        state, sensing = samples_of(sim, row)
        agent.offer_state(state)
        counts += [c.commands_sent for c in agent.offer_sensing(sensing).commands]
        sim.advance(np.zeros((sim.n, 3)), np.array([1] + [0] * (sim.n - 1), np.int8), 0)
        assert not sim.stop_reason, sim.stop_reason
    clock.advance(TIMEOUT + 0.01)
    cmd = agent.check_watchdog()
    assert cmd is not None
    assert counts + [cmd.commands_sent] == [1, 2, 3, 4]


def test_dropped_input_is_counted_by_kind(scenario, plans):
    agent, _ = _agent(scenario, plans)
    bad = StateSample(2, 0, np.array([np.nan, 0.0, 0.0]), np.zeros(3), 0, 0)
    reply = agent.offer_state(bad)
    assert reply.dropped is not None and reply.dropped.kind == "non_finite"
    assert agent.dropped == {"non_finite": 1} and agent.dropped_total == 1


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_session_summary_keys_are_the_same_for_both_modes(scenario, mode):
    session, _ = _session(scenario, mode)
    session.start()
    summary, _ = session.finish({})
    assert set(SESSION_KEYS) <= set(summary) and summary["mode"] == mode


def test_realtime_expired_held_commands_become_passive_zero(scenario):
    """Default policy: a held command older than `held_age_max` (0.05 s = 5 periods) is replaced by
    the passive zero command. Agent 1 answered step 0 only, the others nothing: over steps 0..9
    agent 1's command (step 0) is too old for k - 0 > 5, i.e. k = 6..9 (4 steps); the others'
    (none, step -1) for k + 1 > 5, i.e. k = 5..9 (5 steps each)."""
    session, clock = _session(scenario, "realtime")
    session.start()
    aid = session.sim.ids[0]
    session.offer_command(0, _command(aid, 0, MODE_ACTIVE, u=(1.0, 2.0, 3.0)))
    clock.advance(10.5 * session.sim.period)
    assert session.tick_realtime() and session.sim.k == 10
    n = session.sim.n
    summary, _ = session.finish({})
    assert summary["expired_commands"] == 4 + 5 * (n - 1)
    assert summary["held_age_max"] == pytest.approx(0.05)


def test_bounded_hold_names_the_rows_it_replaces(scenario):
    """`replaced` by the age rule itself: agent 1 answered the observation of t = 0, the others
    nothing (-T). Over the hold from 4 T nobody is older than 5 T; from 5 T the others are (6 T);
    from 6 T agent 1 too (6 T). The rows `applied` zeroes are those."""
    session, _ = _session(scenario, "realtime")
    session.start()
    aid = session.sim.ids[0]
    session.offer_command(0, _command(aid, 0, MODE_ACTIVE, u=(1.0, 2.0, 3.0)))
    held, period_ns, n = session.held, session.sim.period_ns, session.sim.n
    for k, expected in ((4, [False] * n), (5, [False] + [True] * (n - 1)), (6, [True] * n)):
        replaced = session.policy.replaced(held, k * period_ns)
        assert replaced.tolist() == expected, k
        u, modes, brakes = session.policy.applied(held, k, 0.0, k * period_ns)
        assert not u[replaced].any() and not modes[replaced].any()
        assert brakes == {}  # the commands carry no failsafe law (zero): the passive zero force
        assert (u[~replaced] == held.u[~replaced]).all()


class _BrokenRow:
    """A policy whose row-1 input is non-finite (a violation before integrating), that row
    replaced or not."""

    def __init__(self, replaced: bool) -> None:
        self.row_replaced = replaced

    def applied(self, held: HeldCommands, step: int, now: float, t_ns: int):
        u = held.u.copy()
        u[1] = np.nan
        return u, held.modes.copy(), {}

    def replaced(self, held: HeldCommands, t_ns: int):
        out = np.zeros(len(held.step), dtype=bool)
        out[1] = self.row_replaced
        return out


@pytest.mark.parametrize("replaced", [True, False])
def test_realtime_violation_over_a_replaced_command_is_the_agents_fault(scenario, replaced):
    """An invariant that breaks while a row's command was replaced stops the run as a fault naming
    that agent (its silence first, the violation after it, kept in the summary); with every
    command applied as sent it is the violation it is."""
    session, clock = _session(scenario, "realtime")
    session.policy = _BrokenRow(replaced)
    session.start()
    clock.advance(1.5 * session.sim.period)
    session.tick_realtime()
    bad = session.sim.ids[1]
    summary, code = session.finish({})
    assert summary["non_finite"] and not summary["ok"]
    if replaced:
        assert code == ExitCode.FAULT and summary["timed_out_agents"] == [bad]
        assert summary["stop_reason"].startswith(f"agent_{bad} sent no command since the start (0.00 s sim)")
        assert summary["stop_reason"].endswith("before the non-finite control input at t = 0 s")
    else:
        assert code == ExitCode.VIOLATION and summary["timed_out_agents"] == []
        assert summary["stop_reason"] == "non-finite control input at t = 0 s"


def _late_team(session: TeamSession, clock: ManualClock, steps: int) -> None:
    """`steps` ticks one period apart; after each, every agent answers the step before the newest
    (a team one step behind: every step integrated without a command of its own)."""
    for _ in range(steps):
        clock.advance(session.sim.period)
        session.tick_realtime()
        if session.finishing:
            return
        for r, aid in enumerate(session.sim.ids):
            session.offer_command(
                r, _command(aid, session.sim.k - 1, MODE_ACTIVE if r == 0 else MODE_PASSIVE)
            )


def _overload_session(scenario, response: str) -> tuple[TeamSession, ManualClock]:
    clock = ManualClock(100.0)
    config = SessionConfig("inprocess", "realtime", TIMEOUT, rate=1.0, on_overload=response)
    return TeamSession(TeamStepper(scenario, duration=1.0), config, clock), clock


def test_realtime_overload_stop_names_the_agents_and_ends_with_fault(scenario):
    session, clock = _overload_session(scenario, "stop")
    session.start()
    _late_team(session, clock, overload.MIN_DECISION_STEPS + 5)
    assert session.finishing and session.exit_code == ExitCode.FAULT
    reason = session.sim.stop_reason
    assert "fell behind" in reason
    assert sorted(int(a) for a in re.findall(r"agent_(\d+)", reason.split(":")[0])) == sorted(session.sim.ids)
    assert any(level == "error" and "fell behind" in text for level, text in session.notices())
    summary, code = session.finish({})
    assert code == ExitCode.FAULT and summary["overloaded_agents"] == sorted(session.sim.ids)
    assert summary["on_overload"] == "stop" and summary["slowdowns"] == 0


def test_realtime_overload_slow_lowers_the_rate_and_the_tick(scenario):
    session, clock = _overload_session(scenario, "slow")
    session.start()
    period = session.sim.period
    assert session.tick_period == pytest.approx(period)  # rate 1, regular grid: one period
    _late_team(session, clock, overload.MIN_DECISION_STEPS + 5)
    assert not session.finishing and session.exit_code == ExitCode.OK
    summary, _ = session.finish({})
    old, new = summary["rate_changes"][0][2], summary["rate_changes"][-1][2]
    assert summary["slowdowns"] == 1 and old == 1.0
    # a slow-down goes at least to DECREASE_MAX of the rate, never below the floor (2 steps/s)
    assert 2 * period <= new <= overload.DECREASE_MAX
    assert summary["rate_final"] == new and session.tick_period == pytest.approx(period / new)
    assert any(level == "warn" and "rate lowered" in text for level, text in session.notices())


def test_lockstep_summary_has_neutral_overload_keys(scenario):
    """Lockstep has no rate to lower and holds nothing: no rate figures (null, as `rate`), no rate
    history, nothing counted, nobody overloaded."""
    session, _ = _session(scenario, "lockstep")
    session.start()
    summary, _ = session.finish({})
    assert set(overload.OVERLOAD_KEYS) <= set(summary)
    for key in ("on_overload", "rate_requested", "rate_final", "rate_min", "held_age_max", "rate"):
        assert summary[key] is None, key
    assert summary["slowdowns"] == summary["expired_commands"] == 0
    assert summary["rate_changes"] == summary["overloaded_agents"] == []


def test_a_streamed_run_longer_than_its_record_window_ends_normally(scenario, tmp_path):
    # 50 steps of zero force (falling under gravity, no invariant broken yet) through 16 rows
    session, _ = _session(scenario, duration=0.5)
    session.sim.stream_to(tmp_path, window=16, keep=4)
    session.start()
    while not session.sim.finished:
        _answer_all(session)
    _answer_all(session)  # the agents answer the last exchange too (its controller state)
    assert session.sim.recorded == 51 and len(session.sim.rec_a) == 16
    assert session.housekeeping()  # the end: every controller state of the last exchange is in
    summary, code = session.finish({}, tmp_path)
    assert code == ExitCode.OK and summary["ok"] and summary["steps"] == 50


def test_realtime_expired_command_brakes_on_the_law_it_carries(scenario):
    """Agent 1's command of step 0 carries a failsafe law; past held_age_max (k = 6..9, as in the
    test above) the simulator brakes that row on it: counted per agent, flagged in the record, and
    the recorded u of each braked step is the law at the recorded state with x_hold = the position
    at the first braked step (computed here from the formula, not by the simulator's code)."""
    session, clock = _session(scenario, "realtime")
    session.start()
    sim = session.sim
    aid = sim.ids[0]
    g = tuple(float(c) for c in scenario.agents[0].gravity)
    law = FailsafeLaw(g, 30.0, 200.0, 0.05)
    session.offer_command(0, _command(aid, 0, MODE_ACTIVE, u=(1.0, 2.0, 3.0))._replace(failsafe=law))
    clock.advance(10.5 * sim.period)
    assert session.tick_realtime() and sim.k == 10
    summary, _ = session.finish({})
    assert summary["failsafe_steps"][str(aid)] == 4
    assert all(summary["failsafe_steps"][str(a)] == 0 for a in sim.ids[1:])  # zero law: not braked
    (interval,) = summary["failsafe_intervals"][str(aid)]
    assert interval["start"] == pytest.approx(0.06) and interval["duration"] == pytest.approx(0.04)
    traj = sim.trajectory()
    assert traj["failsafe"][:, 0].tolist() == [0] * 6 + [1] * 4 + [0]
    x_hold = traj["x"][6, 0]
    for k in range(6, 10):
        want = np.array(g) - 30.0 * traj["v"][k, 0] - 200.0 * (traj["x"][k, 0] - x_hold)
        assert np.allclose(traj["u"][k, 0], want, rtol=0, atol=1e-12)
    assert summary["mode"] == "realtime" and traj["mode"][6:10, 0].tolist() == [0] * 4


def test_a_braking_command_brakes_at_once_in_lockstep(scenario):
    """The watchdog's command (`brake`) is its law from the step it answers, in lockstep too."""
    session, _ = _session(scenario)
    session.start()
    sim = session.sim
    g = tuple(float(c) for c in scenario.agents[1].gravity)
    law = FailsafeLaw(g, 30.0, 200.0, 0.05)
    for step in range(3):
        for r, aid in enumerate(sim.ids):
            c = _command(aid, step, MODE_ACTIVE if r == 0 else MODE_PASSIVE)
            if r == 1 and step >= 1:
                c = c._replace(failsafe=law, brake=True)
            session.offer_command(r, c)
    assert sim.k == 3
    assert sim.failsafe_steps.tolist() == [0, 2] + [0] * (sim.n - 2)
    traj = sim.trajectory()
    assert traj["failsafe"][:3, 1].tolist() == [0, 1, 1]


def test_realtime_lost_commands_are_counted_per_agent_and_the_rate_stays(scenario):
    """Row 1 loses the sample of every third step on a best-effort link: at steps 0, 6, 12, ... its
    command (the agent answered and counted it), at steps 3, 9, ... the observation (the agent
    never saw it, its count does not move); every other command comes on time. Each loss is
    counted for agent 2 once its next command arrives, split by the commands' count, nothing is
    late, and the overload rules keep the rate (a third missing is loss, not overload)."""
    session, clock = _overload_session(scenario, "slow")
    session.start()
    sim = session.sim
    steps = overload.MIN_DECISION_STEPS + 16  # 0.66 s sim: zero-force commands collide at 0.73 s
    dropped = lost_commands = 0
    sent = {aid: 0 for aid in sim.ids}
    clock.advance(sim.period / 2)  # the ticks half-way between two due times
    for i in range(steps):
        for r, aid in enumerate(sim.ids):
            lost = r == 1 and i % 3 == 0
            if not (lost and i % 6 == 3):  # the observation reached the agent: it answers
                sent[aid] += 1
            if lost:
                dropped += 1
                lost_commands += i % 6 == 0
                continue
            c = _command(aid, sim.k, MODE_ACTIVE if r == 0 else MODE_PASSIVE)
            session.offer_command(r, c._replace(commands_sent=sent[aid]))
        clock.advance(sim.period)
        assert session.tick_realtime() and sim.k == i + 1, (sim.stop_reason, session.notices())
    summary, code = session.finish({})
    lost_agent = str(sim.ids[1])
    # steps 0, 3, ..., 63 lost, each shown by the command of the step after it
    assert dropped == steps // 3 == 22 and (steps - 1) % 3 != 0 and lost_commands == 11
    assert summary["lost_samples"] == dropped
    assert summary["lost_commands"] == 11 and summary["lost_observations"] == 11
    answers = summary["answers_by_agent"]
    assert answers[lost_agent] == {
        "on_time": steps - dropped,
        "late": 0,
        "lost": dropped,
        "lost_observations": 11,
        "lost_commands": 11,
        "skipped": 0,
        "open": 1,  # the newest step's observation, not answered yet
    }
    for aid in sim.ids:
        if str(aid) != lost_agent:
            assert answers[str(aid)] == {
                "on_time": steps,
                "late": 0,
                "lost": 0,
                "lost_observations": 0,
                "lost_commands": 0,
                "skipped": 0,
                "open": 1,
            }
    assert summary["late_commands"] == 0 and summary["slowdowns"] == 0 and code == ExitCode.OK
    assert summary["rate_final"] == 1.0 and summary["lossy_agents"] == [sim.ids[1]]
    notes = [text for level, text in session.notices() if level == "warn"]
    assert any("loss, not overload" in text and f"agent_{sim.ids[1]}" in text for text in notes), notes


def test_realtime_a_late_agent_on_a_lossy_link_is_slowed_for(scenario):
    """Row 1 loses every third command, row 2 answers every step a step late (it cannot keep up):
    the guard lowers the rate for agent 3 only; what row 2 never answered is skipped, not lost."""
    session, clock = _overload_session(scenario, "slow")
    session.start()
    sim = session.sim
    clock.advance(sim.period / 2)
    for i in range(overload.MIN_DECISION_STEPS + 5):
        for r, aid in enumerate(sim.ids):
            if r == 1 and i % 3 == 0:
                continue
            step = sim.k - 1 if r == 2 else sim.k
            if step >= 0:
                session.offer_command(r, _command(aid, step, MODE_ACTIVE if r == 0 else MODE_PASSIVE))
        clock.advance(sim.period)
        session.tick_realtime()
    summary, _ = session.finish({})
    assert summary["slowdowns"] == 1 and summary["overloaded_agents"] == [sim.ids[2]]
    answers = summary["answers_by_agent"][str(sim.ids[2])]
    assert answers["lost"] == 0 and answers["late"] > 0 and answers["on_time"] == 0
    warn = [text for level, text in session.notices() if level == "warn" and "rate lowered" in text]
    assert warn and f"agent_{sim.ids[2]} behind" in warn[0] and "overload" in warn[0]
