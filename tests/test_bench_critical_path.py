"""`bench distributed`'s computation on the critical path: the in-process team's steps, timed."""

from __future__ import annotations

import subprocess
import sys

from ltl_coord_cli.bench import critical_path


def test_every_step_and_every_agent_is_timed(scenario):
    path = critical_path.measure(scenario, 40)
    assert path.steps == 40 and len(path.agent_us) == len(scenario.agents)
    assert path.simulator_us > 0 and min(path.agent_us) > 0
    assert path.slowest_agent_us == max(path.agent_us) <= path.agents_total_us


def test_children_cpu_counts_a_reaped_child():
    before = critical_path.children_cpu()
    subprocess.run([sys.executable, "-c", "sum(i * i for i in range(3_000_000))"], check=True)
    assert critical_path.children_cpu() > before


def test_the_cpu_budget_adds_the_tagged_floor_and_the_computation():
    """Hand-computed: 3 agents, tagged full floor 400 + 3 x 150 = 850 us, computation 90 + 60 =
    150 us, so 1000 us at least per step: 2 cores give 2000 steps/s, 0.8 of a 2500 steps/s floor."""
    from ltl_coord_cli.bench.distributed import cpu_budget

    def floor(traffic, serialization, sps, sim, agent):
        return {
            "executor": "events",
            "traffic": traffic,
            "serialization": serialization,
            "steps_per_second": sps,
            "sim_cpu_us_per_step": sim,
            "agent_cpu_us_per_step": agent,
        }

    record = {
        "machine": {"cores": 2},
        "floors": [
            floor("minimal", "objects", 900.0, 700.0, 250.0),
            floor("minimal", "raw", 2500.0, 280.0, 120.0),
            floor("full", "raw", 1600.0, 360.0, 140.0),
            floor("full", "tagged", 1400.0, 400.0, 150.0),
        ],
        "critical_path": {"simulator_us": 90.0, "agents_total_us": 60.0, "agent_us": [20.0] * 3},
        "run": {"agents": 3, "cpu_us_per_step": 2600.0},
    }
    budget = cpu_budget(record)
    assert budget == {
        "messaging_us": 850.0,
        "computation_us": 150.0,
        "least_us": 1000.0,
        "best_steps_per_second": 2000.0,
        "best_to_minimal_floor": 0.8,
        "run_us": 2600.0,
        "nodes_own_us": 1600.0,
    }
    record["floors"].pop()  # no tagged floor (e.g. --no-floor): no budget
    assert cpu_budget(record) is None


def test_the_team_through_the_nodes_bytes_takes_the_same_steps_as_in_process(scenario):
    """`wire_path` answers every step through the encoded, signed and decoded messages: the
    decoded commands must be the ones the sessions computed, so the team's state after 300
    steps equals the in-process run's bit for bit."""
    from ltl_coord_cli.bench import wire_path
    from ltl_coord_core.sim.inprocess import InProcessTeam

    team = InProcessTeam(scenario, duration=300 * scenario.simulation.control_period)
    while team.running and team.sim.k < 300:
        team.step()
    seen = {}
    original = InProcessTeam.step

    def step(self):
        events = original(self)
        seen["x"], seen["v"], seen["k"] = self.sim.state[0].copy(), self.sim.state[1].copy(), self.sim.k
        return events

    InProcessTeam.step = step
    try:
        path = wire_path.measure(scenario, 300)
    finally:
        InProcessTeam.step = original
    assert path.steps == 300 == seen["k"]
    assert path.agent_us > 0 and path.simulator_us > 0
    assert seen["x"].tobytes() == team.sim.state[0].tobytes()
    assert seen["v"].tobytes() == team.sim.state[1].tobytes()


def test_the_plumbing_bound_adds_the_floors_messaging_and_the_hot_python():
    """Hand-computed: 2 agents; the tagged floor's simulator spends 100 + 50 + 30 us outside its
    Python and each agent 20 + 10 + 10 us, so 180 + 2 x 40 = 260 us of messaging; hot Python 140 +
    2 x 50 = 240 us: 500 us per step, 4000 steps/s on 2 cores, 0.8 of a 5000 steps/s floor."""
    from ltl_coord_cli.bench.distributed import plumbing_bound

    def split(publish, python, executor, dds):
        return {"publish": publish, "python": python, "executor": executor, "dds_threads": dds}

    record = {
        "machine": {"cores": 2},
        "floors": [
            {"executor": "events", "traffic": "minimal", "serialization": "raw", "steps_per_second": 5000.0},
            {
                "executor": "events",
                "traffic": "full",
                "serialization": "tagged",
                "steps_per_second": 3000.0,
                "cpu_split": {"simulator_us": split(100, 999, 50, 30), "agent_us": split(20, 999, 10, 10)},
            },
        ],
        "wire_path": {"simulator_us": 140.0, "agent_us": 50.0},
        "run": {"agents": 2},
    }
    bound = plumbing_bound(record)
    assert bound == {
        "messaging_us": 260.0,
        "python_us": 240.0,
        "least_us": 500.0,
        "steps_per_second": 4000.0,
        "to_minimal_floor": 0.8,
    }
