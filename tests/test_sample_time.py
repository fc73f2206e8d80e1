"""The agents use the sample time t_k of the state (the adaptive sample-and-hold makes it differ
from k T): for the event time, for eq. (4)'s interval, and a state stamped no later than the last
answered one is refused. And the in-process record follows the variable grid."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ltl_coord_core.agent_core import AgentCore, InvalidInput, SensingSample, StateSample
from ltl_coord_core.planning import plan_team
from ltl_coord_core.scenario import default_scenario_path, load_scenario
from ltl_coord_core.sim.inprocess import run_inprocess


def _alone(aid, step):
    return SensingSample(aid, step, (), np.zeros((0, 3)), np.zeros(0), np.zeros(0), np.zeros((0, 3)))


def test_adaptation_integrates_over_the_sample_interval(scenario):
    spec = scenario.agent(2)
    core = AgentCore.from_scenario(scenario, 2, plan_team(scenario)[2])
    x0 = np.array([1.0, 2.0, 2.0])  # ||x|| = 3 m
    v0 = np.array([0.0, 0.4, 0.0])
    x1 = np.array([0.0, 0.0, 4.0])
    v1 = np.array([0.3, 0.0, 0.0])
    core.offer_state(StateSample(2, 0, x0, v0, 0, 0))
    (out0,) = core.offer_sensing(_alone(2, 0))
    t1_ns = 2_500_000  # a hold of T / 4 after step 0
    core.offer_state(StateSample(2, 1, x1, v1, 0, t1_ns))
    (out1,) = core.offer_sensing(_alone(2, 1))
    core.offer_state(StateSample(2, 2, x1, v1, 0, 5_000_000))
    (out2,) = core.offer_sensing(_alone(2, 2))
    mu_a, fbar = scenario.gains.mu_a, spec.fbar_scale
    a0 = scenario.simulation.a_hat0
    # eq. (4) by hand: rate = mu_a fbar ||x|| ||v||^2; the first sample counts T, then t_k - t_last
    a1 = a0 + 0.01 * mu_a * fbar * 3.0 * 0.16
    a2 = a1 + 0.0025 * mu_a * fbar * 4.0 * 0.09
    assert (out0.time, out1.time, out2.time) == (0.0, 0.0025, 0.005)
    assert out0.a_hat == a0 and math.isclose(out1.a_hat, a1, rel_tol=1e-12)
    assert math.isclose(out2.a_hat, a2, rel_tol=1e-12)


def test_a_state_stamped_off_the_hold_grid_is_refused(scenario):
    """T = 10 ms, J = 7: sample times are multiples of T / 128 = 78125 ns; 78124 ns is none."""
    core = AgentCore.from_scenario(scenario, 2, plan_team(scenario)[2])
    x0 = np.array(scenario.agent(2).initial_position, dtype=float)
    with pytest.raises(InvalidInput, match="not a multiple of the shortest hold 78125 ns") as err:
        core.offer_state(StateSample(2, 0, x0, np.zeros(3), 0, 78_124))
    assert err.value.kind == "invalid"
    assert core.offer_state(StateSample(2, 0, x0, np.zeros(3), 0, 78_125)) == []


@pytest.mark.parametrize("stamp", [0, 10_000_000 - 1, -5])
def test_a_state_not_after_the_last_answered_one_is_refused(scenario, stamp):
    core = AgentCore.from_scenario(scenario, 2, plan_team(scenario)[2])
    x0 = np.array(scenario.agent(2).initial_position, dtype=float)
    core.offer_state(StateSample(2, 0, x0, np.zeros(3), 0, 10_000_000 if stamp == -5 else 0))
    core.offer_sensing(_alone(2, 0))
    if stamp == -5:
        with pytest.raises(InvalidInput, match="stamped -5 ns") as err:
            core.offer_state(StateSample(2, 1, x0, np.zeros(3), 0, -5))
    else:
        core.offer_state(StateSample(2, 1, x0, np.zeros(3), 0, 10_000_000))
        core.offer_sensing(_alone(2, 1))
        with pytest.raises(InvalidInput, match="not after step 1") as err:
            core.offer_state(StateSample(2, 2, x0, np.zeros(3), 0, stamp))
    assert err.value.kind == "invalid"


def test_event_time_is_the_sample_time_on_the_regular_grid(scenario):
    """No hold is shortened in the paper scenario's first goal: the event time is 4448 T printed
    as the decimal 44.48 s (ns / 1e9), and every record time is a multiple of T."""
    result = run_inprocess(scenario, duration=45.0)
    assert result.summary["shrunk_steps"] == 0 and result.summary["short_holds"] == 0
    assert [e.time for e in result.events] == [44.48]
    time = result.trajectory["time"]
    assert len(time) == 4501 and np.array_equal(time, np.arange(4501) * 10_000_000 / 1e9)


def test_control_period_must_be_a_whole_number_of_nanoseconds(tmp_path):
    from ltl_coord_core.scenario import ScenarioError

    text = (
        default_scenario_path().read_text().replace("control_period: 0.01 ", "control_period: 0.0100000005 ")
    )
    assert "0.0100000005" in text
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(bad)
    assert str(err.value) == (
        f"{bad}: simulation.control_period: must be a whole number of nanoseconds, got 0.0100000005 s"
    )
