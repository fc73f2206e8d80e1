"""Realtime mode serves each agent at the sample times its commands request (`TeamSession`, module
doc), on a hand-driven clock at rate 1. Expected sample times come from the rule by hand: row r
is next observed at its last observation plus its request, cut to the grid hold T / 2^j aligned
there (so a request of T made at T/4 means T/4, at T/2 means T/2), and no hold crosses a multiple
of T."""

from __future__ import annotations

import numpy as np
import pytest

from ltl_coord_core.clock import ManualClock
from ltl_coord_core.commands import MODE_ACTIVE, MODE_PASSIVE, NO_EVENT, Command
from ltl_coord_core.sim.stepper import TeamStepper
from ltl_coord_core.sim.team_session import SessionConfig, TeamSession

T = 10_000_000  # [ns] the scenario's control period
TICK = T // 16  # [ns] wall at rate 1: the clock's step between two ticks


def _session(scenario) -> tuple[TeamSession, ManualClock]:
    clock = ManualClock(100.0)
    config = SessionConfig("inprocess", "realtime", 10.0, rate=1.0)
    session = TeamSession(TeamStepper(scenario, duration=1.0), config, clock)
    session.start()
    return session, clock


def _answer(session: TeamSession, r: int, hold_ns: int) -> None:
    """Row r's command of its last observation (agent of row 0 active), requesting `hold_ns`."""
    sim = session.sim
    step, t_ns = int(session.served_step[r]), int(session.served_ns[r])
    mode = MODE_ACTIVE if r == 0 else MODE_PASSIVE
    cmd = Command(sim.ids[r], step, t_ns, (0.0, 0.0, 0.0), mode, NO_EVENT, 0.2, 1, 0, 1.0, 0.2, hold_ns)
    session.offer_command(r, cmd)


def _run(session: TeamSession, clock: ManualClock, until_ns: int, request, skip=lambda r, t: False):
    """Ticks TICK apart until sim time `until_ns`; every row observed answers at once with
    `request(r, t)` unless `skip(r, t)`. Returns each row's observation times [ns]."""
    served: list[list[int]] = [[0] for _ in session.sim.ids]
    for r in range(session.sim.n):
        _answer(session, r, request(r, 0))
    while session.sim.t_ns < until_ns:
        clock.advance(TICK / 1e9)
        if session.tick_realtime():
            t = session.sim.t_ns
            for r in session.due:
                served[r].append(t)
                if not skip(r, t):
                    _answer(session, r, request(r, t))
    return served


def test_an_agent_asking_for_a_quarter_period_is_served_four_times_a_period(scenario):
    session, clock = _session(scenario)
    served = _run(session, clock, 4 * T, lambda r, t: T // 4 if r == 0 else T)
    assert served[0] == [i * T // 4 for i in range(17)]
    for r in range(1, session.sim.n):
        assert served[r] == [i * T for i in range(5)]
    sim = session.sim
    times = sim.rec_t[: sim.k + 1].tolist()
    assert times == [i * T // 4 for i in range(17)]  # every hold T / 4
    assert (sim.short_holds, sim.min_hold_ns, session.missing_commands) == (16, T // 4, 0)


def test_holds_shrink_then_grow_back_on_the_aligned_grid(scenario):
    """Row 0 asks for T/4 at t = 0, then for T: observed at T/4 (T cut to T/4 there), T/2 (T cut
    to T/2), T, 2T; the team's holds T/4, T/4, T/2, then T (never across a multiple of T)."""
    session, clock = _session(scenario)
    served = _run(session, clock, 3 * T, lambda r, t: T // 4 if (r, t) == (0, 0) else T)
    assert served[0] == [0, T // 4, T // 2, T, 2 * T, 3 * T]
    assert served[1] == [0, T, 2 * T, 3 * T]
    sim = session.sim
    assert sim.rec_t[: sim.k + 1].tolist() == [0, T // 4, T // 2, T, 2 * T, 3 * T]
    assert (sim.short_holds, sim.shrunk_steps) == (3, 1)


def test_a_missing_answer_counts_once_per_served_observation(scenario):
    """Row 0 asks for T/4 but does not answer its observations at odd multiples of T/4: its newest
    command keeps asking for T/4, so it is still observed every T/4. Over [0, 4T) it was observed
    16 times (0 .. 15T/4) with the next hold integrated, 8 unanswered; the others 4 times each,
    all answered."""
    session, clock = _session(scenario)
    served = _run(
        session,
        clock,
        4 * T,
        lambda r, t: T // 4 if r == 0 else T,
        skip=lambda r, t: r == 0 and (t // (T // 4)) % 2 == 1,
    )
    assert served[0] == [i * T // 4 for i in range(17)]
    n = session.sim.n
    assert session.missing_commands == 8
    stats = session.overload.shares()
    assert stats.served.tolist() == [16] + [4] * (n - 1)
    assert stats.missing.tolist() == [8] + [0] * (n - 1)
    assert stats.agent_missing_share()[0] == pytest.approx(0.5)
    assert stats.missing_share == pytest.approx(8 / (16 + 4 * (n - 1)))
    assert stats.sim == pytest.approx(4 * T / 1e9)


def test_a_late_short_request_is_served_without_a_new_step(scenario):
    """The others ask for T/2 at t = 0; row 0's answer to t = 0 asks for T/4 but arrives after the
    hold [0, T/2) was integrated: its sample time T/4 passed, so it is observed at T/2 at the next
    tick without a new step; the hold from T/2 is then T/4 (its request, aligned there)."""
    session, clock = _session(scenario)
    sim = session.sim
    for r in range(1, sim.n):
        _answer(session, r, T // 2)
    clock.advance(T / 2 / 1e9)
    assert session.tick_realtime() and sim.t_ns == T // 2 and session.due == list(range(1, sim.n))
    assert session.missing_commands == 1  # row 0 had not answered step 0
    cmd = Command(sim.ids[0], 0, 0, (0.0, 0.0, 0.0), MODE_ACTIVE, NO_EVENT, 0.2, 1, 0, 1.0, 0.2, T // 4)
    session.offer_command(0, cmd)  # late: the state moved past step 0
    assert session.late_commands == 1
    clock.advance(TICK / 1e9)
    assert session.tick_realtime() and sim.t_ns == T // 2 and session.due == [0]
    assert session.served_ns.tolist() == [T // 2] * sim.n
    for r in range(sim.n):
        _answer(session, r, T // 4 if r == 0 else T)
    clock.advance(T / 4 / 1e9)
    assert session.tick_realtime() and sim.t_ns == 3 * T // 4 and session.due == [0]


@pytest.mark.parametrize(
    "request_ns, fraction",
    [(T, 1), (T // 2, 1 / 4), (T // 4, 1 / 4), (T // 8, 1 / 8), (T // 16, 1 / 16), (T // 128, 1 / 16)],
)
def test_the_tick_follows_the_next_hold_down_to_a_sixteenth(scenario, request_ns, fraction):
    session, clock = _session(scenario)
    for r in range(session.sim.n):
        _answer(session, r, request_ns if r == 0 else T)
    clock.advance(TICK / 1e9)
    session.tick_realtime()
    assert session.tick_period == pytest.approx(T / 1e9 * fraction)


def test_held_age_counts_sim_time_not_holds(scenario):
    """Row 0 answers t = 0 asking for T/8 and never again (still observed every T/8); the others
    answer every T. Its command (of t = 0) expires once its age exceeds held_age_max = 5 T:
    over the holds from t in (5T, 6T), i.e. 7 holds of T/8 (5T + T/8 .. 5T + 7T/8)."""
    session, clock = _session(scenario)
    _run(
        session,
        clock,
        6 * T,
        lambda r, t: T // 8 if r == 0 else T,
        skip=lambda r, t: r == 0 and t > 0,
    )
    expired = session.overload.expired_commands
    # rows 1.. answer every T: never older than T
    assert expired == 7
    assert np.all(session.held.time_ns[1:] == 6 * T)


def test_holds_shorter_than_the_shortest_tick_slow_the_run_instead_of_skipping_samples(scenario):
    """Row 0 asks for T/64; the ticks come every T/16 (the floor): each tick integrates one hold
    of T/64 up to row 0's next sample and gives up the rest of the clock's time, so row 0 is
    observed at every T/64 and the run goes at a quarter of the rate while the request lasts."""
    session, clock = _session(scenario)
    wall0 = clock.now()
    served = _run(session, clock, 2 * T, lambda r, t: T // 64 if r == 0 else T)
    assert served[0] == [i * T // 64 for i in range(129)]
    assert served[1] == [0, T, 2 * T]
    sim = session.sim
    assert (sim.short_holds, sim.min_hold_ns, session.missing_commands) == (128, T // 64, 0)
    assert session.overload.shares().served.tolist()[:2] == [128, 2]
    assert clock.now() - wall0 == pytest.approx(128 * TICK / 1e9)  # 8 T of wall for 2 T of sim


@pytest.mark.integration
def test_a_regression_scenario_runs_in_realtime_with_short_holds_and_no_violation(tmp_path):
    """The kept regression whose initial edge is near d_con (broken at t = 0.04 s when realtime
    held T always): its first half second on the ROS backend at rate 0.1 (12.5 ms wall per T/8
    hold, room for a loaded host), every agent observed at its requested sample times."""
    from cli_run import ROOT, start_run
    from ltl_coord_core.sim import rundir

    scenario = ROOT / "tests" / "data" / "regressions" / "campaign-s2026-r458-n6-g869807267.yaml"
    out = tmp_path / "run"
    cli = start_run(
        str(scenario), "--no-plot", "--mode", "realtime", "--rate", "0.1", "--force-rate",
        "--duration", "0.5", "--out", str(out),
    )  # fmt: skip
    _stdout, stderr = cli.communicate(timeout=600)
    assert cli.returncode == 0, stderr
    s = rundir.read_summary(out)
    assert s["ok"] and s["mode"] == "realtime" and s["sim_time"] == pytest.approx(0.5)
    assert not (s["collisions"] or s["connectivity_breaks"] or s["non_finite"] or s["hybrid_violations"])
    assert s["min_clearance"] > 0 and s["max_edge_ratio"] < 1
    assert s["short_holds"] > 0 and s["min_hold"] < 0.01
    print(
        f"realtime rate 0.1: short holds {s['short_holds']}, min hold {s['min_hold'] * 1e3:g} ms, "
        f"max edge ratio {s['max_edge_ratio']:.4f}, missing {s['missing_commands']}, "
        f"wall {s['wall_time']:.1f} s"
    )
