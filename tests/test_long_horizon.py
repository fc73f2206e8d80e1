"""Quantities that grow with the run's time, shown bounded or representable over 10^9 s of
simulated time (the infinite task run for about 32 years): time stamps in ns and in messages, float
times on the finest hold grid, step numbers on the wire, kappa and the plan index, the adaptive
estimate (`test_adaptation_projection`) and the record's size."""

from __future__ import annotations

import numpy as np

from ltl_coord_core.agent_core import AgentCore, SensingSample, StateSample, scenario_initial_neighbours
from ltl_coord_core.control.hybrid import GoalEvent, next_plan_index, next_priority
from ltl_coord_core.control.sample_time import HoldGrid, seconds
from ltl_coord_core.sim.record_plan import RECORD_MAX_BYTES, WINDOW_BYTES, plan_record
from ltl_coord_ros import conversions
from ltl_coord_ros.stamps import stamp_ns, stamp_of_ns

HORIZON = 10**9  # [s]
HORIZON_NS = HORIZON * 10**9
PERIOD_NS = 10_000_000  # T of the paper scenario [ns]


def test_time_in_ns_fits_the_record_and_the_message_stamps():
    assert np.iinfo(np.int64).max > HORIZON_NS  # the stepper's rec_t, the run's t_ns
    grid = HoldGrid.from_period(PERIOD_NS / 1e9)
    finest = grid.hold_ns(grid.halvings)
    for t_ns in (HORIZON_NS, HORIZON_NS + finest, HORIZON_NS + PERIOD_NS - finest):
        # builtin_interfaces/Time: int32 seconds, uint32 nanoseconds
        assert stamp_ns(stamp_of_ns(t_ns)) == t_ns


def test_float_times_stay_distinct_and_ordered_on_the_finest_hold_grid():
    grid = HoldGrid.from_period(PERIOD_NS / 1e9)
    finest = grid.hold_ns(grid.halvings)  # T / 128 = 78125 ns
    t_ns = HORIZON_NS + finest * np.arange(2000)
    t = np.array([seconds(int(n)) for n in t_ns])
    assert np.all(np.diff(t) > 0)
    # the float time still names its grid point: the error is far below half a grid step
    assert np.max(np.abs(t * 1e9 - t_ns)) < finest / 1000


def test_steps_and_events_far_into_the_run_survive_the_wire():
    step = HORIZON_NS // PERIOD_NS  # 10^11 steps: uint64 on the wire
    event = GoalEvent(2**32 - 1, HORIZON + 0.5, 3, "c2", frozenset({"b3"}), 4, (-5.0, 0.0, 5.0))
    assert conversions.goal_event(conversions.goal_reached(event, step, event.position)) == event


def test_kappa_and_plan_index_stay_in_range_however_many_turns():
    n, prefix, total = 5, 1, 4
    kappa, s = 1, 0
    for _ in range(100_000):
        kappa = next_priority(kappa, n)
        s = next_plan_index(s, prefix, total)
        assert 1 <= kappa <= n and prefix <= s < total
    # closed form at 10^9 turns: the priorities and the suffix are cycles
    turns = 10**9
    assert next_priority((turns - 1) % n + 1, n) == turns % n + 1


def test_an_agent_answers_a_step_at_the_horizon(scenario, plans):
    """An agent restored at step 10^11 - 1 (t = 10^9 s - T) answers step 10^11 with t = 10^9 s,
    a finite input and its estimate within its bound."""
    core = AgentCore.from_scenario(scenario, 1, plans[1])
    last = HORIZON_NS // PERIOD_NS - 1
    core.restore(last, 7.9, scenario_initial_neighbours(scenario, 1), last * PERIOD_NS)
    spec = scenario.agent(1)
    others = [a for a in scenario.agents if a.id != 1]
    x = np.array(spec.initial_position, dtype=float)
    near = [a for a in others if np.linalg.norm(a.initial_position - x) <= spec.d_con]
    core.offer_state(StateSample(1, last + 1, x, np.array([0.5, 0.0, 0.0]), 0, HORIZON_NS))
    (out,) = core.offer_sensing(
        SensingSample(
            1,
            last + 1,
            tuple(a.id for a in near),
            np.array([a.initial_position for a in near], dtype=float).reshape(-1, 3),
            np.array([a.radius for a in near]),
            np.array([a.d_con for a in near]),
            np.zeros((len(near), 3)),
        )
    )
    assert out.step == last + 1 and out.time == HORIZON
    assert np.isfinite(out.u).all()
    assert 7.9 <= core.a_hat <= spec.a_bar


def test_the_record_of_a_run_to_the_horizon_stays_under_its_bound():
    row = 613  # [bytes] one exchange of the paper team (measured: 61,304,337 B / 100,001 rows)
    steps = HORIZON_NS // PERIOD_NS
    plan = plan_record(steps, PERIOD_NS, row, RECORD_MAX_BYTES)
    full_rows = plan.full_until_ns // PERIOD_NS
    rows = full_rows + (steps - full_rows) // plan.stride + 1
    windows = steps // plan.stride + 1
    assert rows * row + windows * WINDOW_BYTES <= RECORD_MAX_BYTES
