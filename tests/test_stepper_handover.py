"""Realtime hand-overs in the simulator's held commands (`TeamStepper.advance(allow_handover=True)`):
no active agent is a counted hand-over; two active agents are allowed for at most
HANDOVER_OVERLAP_MAX consecutive seconds (the next agent's first active command overtook the
emitter's first passive one); longer, or three, stops the run. Lockstep allows neither."""

from __future__ import annotations

import numpy as np

from ltl_coord_core.scenario import default_scenario_path, load_scenario
from ltl_coord_core.sim.stepper import HANDOVER_OVERLAP_MAX, TeamStepper


def _stepper() -> TeamStepper:
    return TeamStepper(load_scenario(default_scenario_path()), duration=5.0)


def _hold(sim: TeamStepper, modes, realtime: bool = True) -> str:
    # gravity compensation only: the team stays where it is
    u = np.array([a.gravity for a in sim.scenario.agents], dtype=float)
    return sim.advance(u, np.array(modes, dtype=np.int8), 0, allow_handover=realtime)


def test_a_short_overlap_is_counted_a_long_one_stops_the_run():
    sim = _stepper()
    period = sim.period
    steps_allowed = round(HANDOVER_OVERLAP_MAX / period)
    assert _hold(sim, [1, 0, 0, 0, 0]) == ""
    for _ in range(3):
        assert _hold(sim, [1, 1, 0, 0, 0]) == ""
    assert _hold(sim, [0, 1, 0, 0, 0]) == "" and _hold(sim, [0, 0, 0, 0, 0]) == ""
    assert (sim.overlap_steps, sim.handover_steps) == (3, 1)
    assert abs(sim.longest_overlap - 3 * period) < 1e-9
    # a second overlap that lasts: allowed for HANDOVER_OVERLAP_MAX, then the run stops
    for _ in range(steps_allowed):
        assert _hold(sim, [0, 1, 1, 0, 0]) == ""
    reason = _hold(sim, [0, 1, 1, 0, 0])
    assert reason.startswith("agents 2 and 3 both active from t = 0.06 s to 0.56 s")
    assert sim.hybrid_violations[-1].agents == (2, 3)


def test_three_active_stop_at_once_and_lockstep_allows_no_overlap():
    sim = _stepper()
    assert _hold(sim, [1, 1, 1, 0, 0]).startswith("3 agents active at t = 0 s")
    sim = _stepper()
    assert _hold(sim, [1, 1, 0, 0, 0], realtime=False).startswith("2 agents active at t = 0 s")
