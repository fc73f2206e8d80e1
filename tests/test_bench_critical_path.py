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
