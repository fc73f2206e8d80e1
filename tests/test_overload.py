"""The realtime overload rules (`ltl_coord_core.sim.overload`) with a fake clock: held-command age
bound, the sliding window of missing/late commands, the pace under rate changes, and the `slow` /
`stop` responses. Expected values are counted by hand from the scripted inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ltl_coord_core.sim import overload
from ltl_coord_core.sim.overload import (
    CommandWindow,
    HeldAgeBound,
    Lossy,
    OverloadGuard,
    Raised,
    RealtimePace,
    Slowed,
    Stop,
)

T = 0.01  # [s] control period
M = overload.MIN_DECISION_STEPS


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


# -- held-command age ------------------------------------------------------------------------


def test_age_bound_in_whole_periods():
    assert HeldAgeBound.of(0.05, T).max_age_steps == 5
    assert HeldAgeBound.of(0.0, T).max_age_steps == 0
    assert HeldAgeBound.of(0.015, T).max_age_steps == 1
    with pytest.raises(ValueError, match="age bound"):
        HeldAgeBound.of(-1.0, T)


def test_expired_rows_are_passive_and_zero():
    bound = HeldAgeBound(5)
    cmd_step = np.array([10, 4, 5, -1], dtype=np.int64)
    # at step 10: ages 0, 6, 5, 11 -> rows 1 and 3 older than 5 steps
    expired = bound.expired(cmd_step, 10)
    assert expired.tolist() == [False, True, False, True]
    u = np.arange(12, dtype=float).reshape(4, 3) + 1.0
    modes = np.array([0, 1, 0, 0], dtype=np.int8)
    u_out, m_out = bound.apply(u, modes, expired)
    assert u_out.tolist() == [[1.0, 2.0, 3.0], [0.0, 0.0, 0.0], [7.0, 8.0, 9.0], [0.0, 0.0, 0.0]]
    assert m_out.tolist() == [0, 0, 0, 0]
    assert u[1].tolist() == [4.0, 5.0, 6.0] and modes[1] == 1  # the inputs are not changed


# -- window ----------------------------------------------------------------------------------


def test_window_shares_and_eviction():
    w = CommandWindow(2, window=2.0, bucket=0.1)
    # 10 steps at t = 0.0 .. 0.9: row 1 misses steps 0, 2, 4; row 0 none; 2 late arrivals of row 1
    for i in range(10):
        w.step(i * 0.1, np.array([False, i in (0, 2, 4)]))
        w.arrival(i * 0.1, 0, late=False)
        if i in (4, 5):  # at 0.45 and 0.55 (the clock only goes forward)
            w.arrival(i * 0.1 + 0.05, 1, late=True)
    s = w.stats(0.95)
    assert s.steps == 10 and s.missing.tolist() == [0, 3] and s.late.tolist() == [0, 2]
    assert s.arrivals.tolist() == [10, 2]
    assert s.missing_share == pytest.approx(3 / 20) and s.late_share == pytest.approx(2 / 20)
    assert s.agent_missing_share().tolist() == pytest.approx([0.0, 0.3])
    assert s.span == pytest.approx(0.95)
    # at t = 2.35 the buckets that started before 0.35 are out of the window: steps 4..9 remain
    s = w.stats(2.35)
    assert s.steps == 6 and s.missing.tolist() == [0, 1] and s.late.tolist() == [0, 2]
    # `since` leaves out what came before it
    s = w.stats(0.95, since=0.5)
    assert s.steps == 5 and s.missing.tolist() == [0, 0] and s.late.tolist() == [0, 1]


def test_empty_window():
    s = CommandWindow(3).stats(5.0)
    assert s.steps == 0 and s.missing_share == 0.0 and s.late_share == 0.0 and s.span == 0.0
    assert s.agent_missing_share().tolist() == [0.0, 0.0, 0.0]


def test_cut_starts_a_bucket():
    w = CommandWindow(1, window=2.0, bucket=0.5)
    w.step(0.0, np.array([True]))
    w.cut(0.2)
    w.step(0.3, np.array([False]))
    assert w.stats(0.4, since=0.2).steps == 1
    assert w.stats(0.4).steps == 2


# -- pace --------------------------------------------------------------------------------------


def test_pace_follows_the_rate_history():
    pace = RealtimePace(rate=2.0, period=T)
    pace.start(10.0)
    assert pace.target(10.0) == 0
    assert pace.target(10.5) == 100  # 0.5 s wall x 2 = 1 s sim = 100 steps
    # the team only reached step 80 by then: the new rate counts from there, no catch-up
    pace.set_rate(10.5, 80, 0.5)
    assert pace.target(11.5) == 80 + 50  # 1 s wall x 0.5 = 0.5 s sim
    # integral of the rate: 0.5 s x 2 + 1 s x 0.5
    assert pace.sim_time_expected(11.5) == pytest.approx(1.5)
    assert [c.rate for c in pace.changes] == [2.0, 0.5]


# -- guard: slow and stop ----------------------------------------------------------------------


def _guard(response: str, rate: float = 1.0, ids=(1, 2, 3)) -> tuple[OverloadGuard, FakeClock]:
    clock = FakeClock()
    g = OverloadGuard(list(ids), T, rate, response, clock)
    g.start()
    return g, clock


def _steps(
    g: OverloadGuard, clock: FakeClock, k0: int, count: int, dt: float, miss_rows=(), answer_rows=(0, 1, 2)
) -> int:
    """`count` steps from k0, `dt` [s] wall apart; rows in `miss_rows` answer one step late."""
    n = len(g.ids)
    u = np.ones((n, 3))
    modes = np.array([1] + [0] * (n - 1), dtype=np.int8)
    k = k0
    for _ in range(count):
        cmd = np.full(n, k, dtype=np.int64)
        for r in miss_rows:
            cmd[r] = k - 1
        for r in answer_rows:
            g.on_command(r, late=r in miss_rows)
        g.on_step(k, u, modes, cmd)
        clock.now += dt
        k += 1
    return k


def test_keeping_up_changes_nothing():
    g, clock = _guard("slow")
    k = _steps(g, clock, 0, 200, 0.01)
    assert g.check(k) is None
    assert g.pace.rate == 1.0 and g.slowdowns == 0 and g.expired_commands == 0


def test_a_short_pause_is_warned_of_but_needs_no_response():
    """Every agent misses 5 of M steps (a pause of the simulator): above the warning's share,
    below the response's."""
    g, clock = _guard("stop")
    k = _steps(g, clock, 0, M - 5, 0.01)
    k = _steps(g, clock, k, 5, 0.01, miss_rows=(0, 1, 2))
    assert 5 / M > overload.SHARE_THRESHOLD and 5 / M < overload.RESPONSE_THRESHOLD
    assert g.shares().missing_share == pytest.approx(5 / M)
    assert g.slow_agents(g.shares(), overload.SHARE_THRESHOLD) == (1, 2, 3)
    assert g.check(k) is None


def test_decision_waits_for_enough_steps():
    g, clock = _guard("stop")
    k = _steps(g, clock, 0, M - 1, 0.01, miss_rows=(1,))
    assert g.check(k) is None
    k = _steps(g, clock, k, 1, 0.01, miss_rows=(1,))
    assert isinstance(g.check(k), Stop)


def test_a_stall_early_in_the_run_is_ridden_out():
    """Row 1 stalls 0.25 s right after the start (its answers to 25 of the first M steps come a
    step late), then keeps up: 50 % of the first decision's steps, behind but not far behind
    (FAR_BEHIND_THRESHOLD), and the window never spans WINDOW with it behind, so the rate stays."""
    g, clock = _guard("stop")
    k = _steps(g, clock, 0, 25, 0.01, miss_rows=(1,))
    k = _steps(g, clock, k, M - 25, 0.01)
    stats = g.commands.stats(clock(), since=0.0)
    share = stats.agent_overload_share()[1]
    assert share == pytest.approx(25 / M)
    assert overload.RESPONSE_THRESHOLD < share <= overload.FAR_BEHIND_THRESHOLD
    assert g.check(k) is None
    for _ in range(10):
        k = _steps(g, clock, k, M, 0.01)
        assert g.check(k) is None
    assert g.pace.rate == 1.0 and g.slowdowns == 0 and g.overloaded_agents == ()


def test_an_agent_a_little_behind_is_answered_once_the_window_is_full():
    """Row 1 misses 3 of every 10 steps (30 %: behind, not far behind) from the start: no response
    while the window since the start spans less than WINDOW, `stop` once it spans it."""
    g, clock = _guard("stop")
    actions = []
    k = 0
    while clock.now - 100.0 < overload.WINDOW + 0.5:
        for _ in range(M // 10):
            k = _steps(g, clock, k, 3, 0.01, miss_rows=(1,))
            k = _steps(g, clock, k, 7, 0.01)
        actions.append((clock.now - 100.0, g.check(k)))
    early = [a for t, a in actions if t < overload.WINDOW]
    late = [a for t, a in actions if t >= overload.WINDOW]
    assert early and all(a is None for a in early), actions
    assert isinstance(late[0], Stop) and late[0].agents == (2,), actions


def test_stop_names_the_slow_agents():
    g, clock = _guard("stop", ids=(4, 7, 9))
    k = _steps(g, clock, 0, M, 0.01, miss_rows=(1, 2))
    action = g.check(k)
    assert isinstance(action, Stop)
    assert action.agents == (7, 9)
    assert action.missing_share == pytest.approx(2 / 3)
    assert "agent_7 100%" in action.reason and "agent_9 100%" in action.reason
    assert "agent_4" not in action.reason
    assert g.summary()["overloaded_agents"] == [7, 9]


def test_a_silent_agent_is_not_slow():
    """No command at all in the window: the step timeout's case, not the overload's."""
    g, clock = _guard("stop")
    k = _steps(g, clock, 0, M, 0.01, miss_rows=(2,), answer_rows=(0, 1))
    assert g.check(k) is None


def test_an_agent_not_answering_yet_does_not_keep_the_others_from_being_slowed():
    """A high rate: M steps 1 ms wall apart (0.05 s), rows 0 and 1 answer each step late, row 2
    not at all yet. Served for 0.05 s, less than SILENCE, row 2 is not silent: the decision is
    taken, and it slows the team down for rows 0 and 1 (row 2 has no answer to be slow in)."""
    g, clock = _guard("slow", rate=4.0)
    k = _steps(g, clock, 0, M, 0.001, miss_rows=(0, 1, 2), answer_rows=(0, 1))
    assert M * 0.001 < overload.SILENCE - overload.BUCKET
    assert g.silent_agents() == ()
    action = g.check(k)
    assert isinstance(action, Slowed) and action.agents == (1, 2), action
    # the same row 2 after SILENCE without a command: silent (the step timeout's case)
    k = _steps(g, clock, k, 60, 0.01, miss_rows=(0, 1, 2), answer_rows=(0, 1))
    assert g.silent_agents() == (3,)


def test_an_agent_that_went_silent_is_not_slow_but_is_named_for_the_user():
    """M steps 0.02 s wall apart; row 2 answers on time, then nothing over the last 30 steps
    (0.6 s: a cut link, a dead process): more than the response's share missing, but no command
    within SILENCE, so the rate stays; the warning's list names it."""
    g, clock = _guard("slow")
    k = _steps(g, clock, 0, M - 30, 0.02)
    k = _steps(g, clock, k, 30, 0.02, miss_rows=(2,), answer_rows=(0, 1))
    stats = g.commands.stats(clock(), since=0.0)
    assert stats.agent_missing_share()[2] == pytest.approx(30 / M) and 30 / M > overload.RESPONSE_THRESHOLD
    assert overload.SILENCE < 30 * 0.02
    assert g.slow_agents(g.shares(), overload.SHARE_THRESHOLD, silent_too=True) == (3,)
    assert g.slow_agents(g.shares(), overload.SHARE_THRESHOLD) == ()
    assert g.check(k) is None and g.pace.rate == 1.0


def test_a_silence_is_not_held_against_the_agent_once_it_answers_again():
    """Row 2 silent for 0.6 s, then on time again (a link healed): the window of the next
    decision starts after the silence, so no slow-down at all."""
    g, clock = _guard("slow")
    k = _steps(g, clock, 0, M - 30, 0.02)
    k = _steps(g, clock, k, 30, 0.02, miss_rows=(2,), answer_rows=(0, 1))
    assert g.silent_agents() == (3,) and g.check(k) is None
    k = _steps(g, clock, k, 5, 0.02, miss_rows=(2,))  # its late answers to the held-back steps
    k = _steps(g, clock, k, M - 5, 0.02)
    assert g.silent_agents() == () and g.check(k) is None
    assert g.pace.rate == 1.0 and g.slowdowns == 0


def test_an_agent_answering_in_bursts_is_slow():
    """The same steps missing, but row 2 still answers one step in ten of the last 30 (a step
    late: an agent that does not keep up), so within every SILENCE: slow, the rate goes down."""
    g, clock = _guard("slow")
    k = _steps(g, clock, 0, M - 30, 0.02)
    for _ in range(3):
        k = _steps(g, clock, k, 1, 0.02, miss_rows=(2,))
        k = _steps(g, clock, k, 9, 0.02, miss_rows=(2,), answer_rows=(0, 1))
    action = g.check(k)
    assert isinstance(action, Slowed) and action.agents == (3,)


def _lossy_steps(g: OverloadGuard, clock: FakeClock, k0: int, count: int, lost_rows, every: int) -> int:
    """`count` steps 0.01 s wall apart; rows in `lost_rows` lose the command of every `every`-th
    step (never arrives), and their next command, on time, shows it lost."""
    n = len(g.ids)
    u = np.ones((n, 3))
    modes = np.array([1] + [0] * (n - 1), dtype=np.int8)
    held = np.full(n, k0 - 1, dtype=np.int64)
    k = k0
    for i in range(count):
        for r in range(n):
            dropped = r in lost_rows and i % every == 0
            if not dropped:
                g.on_command(r, late=False, lost=int(held[r] < k - 1))
                held[r] = k
        g.on_step(k, u, modes, held.copy())
        clock.now += 0.01
        k += 1
    return k


def test_commands_lost_on_the_link_are_not_overload():
    """Row 1 loses every second command (50% missing, far above the response's share), but every
    command of it that arrives is on time: loss. The rate stays (with `stop` too), the guard says
    what it saw, and the window counts the losses its later commands showed."""
    for response in ("slow", "stop"):
        g, clock = _guard(response)
        k = _lossy_steps(g, clock, 0, M, lost_rows=(1,), every=2)
        stats = g.commands.stats(clock(), since=0.0)
        assert stats.agent_missing_share()[1] == pytest.approx(0.5)
        assert stats.lost[1] == M // 2  # each shown by the next command, on time
        assert stats.agent_overload_share()[1] == 0.0
        action = g.check(k)
        assert isinstance(action, Lossy) and action.agents == (2,), action
        assert action.lost_share == pytest.approx(0.5) and action.overload_share == 0.0
        assert g.pace.rate == 1.0 and g.slowdowns == 0 and g.overloaded_agents == ()
        assert g.summary()["lossy_agents"] == [2]


def test_a_slow_agent_is_overload_also_on_a_lossy_link():
    """Row 0 loses every fourth command (13 of M = 50: above the response's share), row 2 answers
    every step late (it cannot keep up): row 2 slows the run down, row 0 is not named for it."""
    g, clock = _guard("slow")
    n = 3
    u = np.ones((n, 3))
    modes = np.array([1, 0, 0], dtype=np.int8)
    k = 0
    held = np.full(n, -1, dtype=np.int64)
    for i in range(M):
        if i % 4:
            g.on_command(0, late=False, lost=int(held[0] < k - 1))
            held[0] = k
        g.on_command(1, late=False)
        held[1] = k
        g.on_command(2, late=True)
        held[2] = k - 1
        g.on_step(k, u, modes, held.copy())
        clock.now += 0.01
        k += 1
    action = g.check(k)
    assert isinstance(action, Slowed) and action.agents == (3,), action
    # row 2 misses every step (1/3 of the team's), row 0 13 of them, each shown lost by the next
    assert action.missing_share == pytest.approx((M + 13) / (3 * M))
    assert action.overload_share == pytest.approx(1 / 3)
    assert g.overloaded_agents == (3,)


def test_a_lossy_team_is_raised_again_after_a_slow_down():
    """After a slow-down the team keeps up with 25% of row 1's commands lost: those that arrive
    are on time, so the rate is raised again (missing samples alone do not hold it down)."""
    g, clock = _guard("slow", rate=2.0)
    k = _steps(g, clock, 0, M, 0.01, miss_rows=(0,))
    assert isinstance(g.check(k), Slowed)
    low = g.pace.rate
    actions = []
    for _ in range(8):
        k = _lossy_steps(g, clock, k, M, lost_rows=(1,), every=4)
        actions.append(g.check(k))
    assert any(isinstance(a, Raised) for a in actions), actions
    assert g.pace.rate > low


def test_slow_lowers_to_what_the_slowest_agent_answers():
    g, clock = _guard("slow", rate=4.0)
    # M steps 0.01 s wall apart; row 1 answers each step late: 100 answers per second
    k = _steps(g, clock, 0, overload.MIN_DECISION_STEPS, 0.01, miss_rows=(1,))
    action = g.check(k)
    assert isinstance(action, Slowed) and action.agents == (2,)
    # ANSWER_MARGIN x 100 answers/s x T = 0.6, below 0.7 x 4 and above 0.1 x 4
    assert action.new == pytest.approx(overload.ANSWER_MARGIN * 100 * T)
    assert g.pace.rate == pytest.approx(0.6) and g.slowdowns == 1
    s = g.summary()
    assert s["rate_requested"] == 4.0 and s["rate_final"] == pytest.approx(0.6)
    assert s["rate_changes"][1][1] == k


def test_slow_lowers_at_least_by_the_decrease_factor():
    g, clock = _guard("slow", rate=1.0)
    # row 2 answers late but often: 2 answers per step, a step per 0.001 s = 2000 answers/s
    n = 3
    k = 0
    for _ in range(M):
        cmd = np.array([k, k, k - 1])
        g.on_command(0, False)
        g.on_command(1, False)
        g.on_command(2, True)
        g.on_command(2, True)
        g.on_step(k, np.zeros((n, 3)), np.zeros(n, np.int8), cmd)
        clock.now += 0.001
        k += 1
    action = g.check(k)
    assert isinstance(action, Slowed) and action.new == pytest.approx(overload.DECREASE_MAX * 1.0)


def test_slow_raises_again_below_the_rate_that_overloaded():
    g, clock = _guard("slow", rate=2.0)
    k = _steps(g, clock, 0, M, 0.01, miss_rows=(0,))
    slowed = g.check(k)
    assert isinstance(slowed, Slowed)
    low = slowed.new
    # the team keeps up: no raise before a full window since the change, then x INCREASE, never
    # above 90% of the rate that overloaded (2.0)
    k = _steps(g, clock, k, M, 0.01)
    assert g.check(k) is None  # M x 0.01 s < WINDOW
    rates = [low]
    for _ in range(40):
        k = _steps(g, clock, k, M, overload.WINDOW / M + 1e-3)
        action = g.check(k)
        if isinstance(action, Raised):
            assert action.old == pytest.approx(rates[-1])
            rates.append(action.new)
    assert rates[1] == pytest.approx(low * overload.INCREASE)
    assert max(rates) == pytest.approx(overload.RAISE_CEILING * 2.0)


def test_slow_stops_at_the_floor():
    g, clock = _guard("slow", rate=1.0)
    k = 0
    actions = []
    for _ in range(200):
        # every row late, answering one command per step: the rate falls until the floor
        k = _steps(g, clock, k, M, 0.01, miss_rows=(0, 1, 2))
        action = g.check(k)
        if action is not None:
            actions.append(action)
        if isinstance(action, Stop):
            break
    assert isinstance(actions[-1], Stop) and "lowest rate" in actions[-1].reason
    assert all(isinstance(a, Slowed) for a in actions[:-1])
    assert g.pace.rate == pytest.approx(2 * T)  # 2 steps/s: above 1.0 / 64


@pytest.mark.parametrize(
    "rate, floor",
    [
        (1.0, 0.02),  # 1/64 is 1.56 steps/s: 2 steps/s of 0.01 s instead
        (0.5, 0.02),
        (0.01, 0.01),  # asked for 1 step/s: never below what was asked
        (8.0, 0.125),  # 12.5 steps/s
    ],
)
def test_floor(rate, floor):
    g = OverloadGuard([1], T, rate, "slow", FakeClock())
    assert g.floor == pytest.approx(floor)


def test_expired_commands_are_counted():
    g, _clock = _guard("slow")
    n = 3
    u = np.ones((n, 3))
    modes = np.array([1, 0, 0], np.int8)
    # row 0 last answered step 0; at steps 1..10 its age is 1..10: expired at 6..10 (5 steps)
    for k in range(1, 11):
        out_u, out_m = g.on_step(k, u, modes, np.array([0, k, k]))
        assert (out_u[0] == 0).all() == (k > 5) and (out_m[0] == 0) == (k > 5)
    assert g.expired_commands == 5
    assert g.summary()["held_age_max"] == pytest.approx(0.05)


def test_bad_response():
    with pytest.raises(ValueError, match="not one of slow, stop"):
        OverloadGuard([1], T, 1.0, "hold", FakeClock())


def test_rate_history_integral_matches_the_sim_time():
    """Honest accounting: sim time reached = integral of the rate over wall time (while kept up)."""
    g, clock = _guard("slow", rate=2.0)
    k = 0
    # run at the pace (one step per T / rate of wall), slowed once
    while k < M:
        while g.target_step() <= k:
            clock.now += 0.0005
        k = _steps(g, clock, k, 1, 0.0, miss_rows=(1,))
    g.check(k)
    while k < 5 * M:
        while g.target_step() <= k:
            clock.now += 0.0005
        k = _steps(g, clock, k, 1, 0.0)
    expected = g.pace.sim_time_expected(clock.now)
    assert math.isclose(k * T, expected, abs_tol=2 * T)


def test_summary_keys_are_the_neutral_ones():
    """A realtime summary and a lockstep one (`neutral_summary`) carry the same overload keys."""
    g, _ = _guard("slow")
    assert tuple(g.summary()) == overload.OVERLOAD_KEYS == tuple(overload.neutral_summary())


def test_tick_period_is_one_period_at_the_current_rate():
    g, clock = _guard("slow", rate=2.0)
    assert g.tick_period == pytest.approx(T / 2.0)
    _steps(g, clock, 0, M, 0.01, miss_rows=(0,))
    assert isinstance(g.check(M), Slowed)
    assert g.tick_period == pytest.approx(T / g.pace.rate) and g.pace.rate < 2.0
