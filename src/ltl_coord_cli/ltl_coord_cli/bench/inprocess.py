"""`ltl-coord bench inprocess`: wall time of the in-process paper run and where a step goes.

Runs the paper scenario (default 1000 s at 100 Hz control, the target: under 10 s) and
prints wall time, CPU time, steps/s and the goal times; then times the per-step pieces in
isolation (one `control_input` per agent, one held-input RK4 period, one monitor observation,
one adaptation step per agent, and the run loop's own bookkeeping with those pieces stubbed out).
Also runnable as `python -m ltl_coord_cli.bench.inprocess`.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import timeit
from pathlib import Path

import numpy as np

HELP = "in-process paper run: wall time, steps/s, per-step cost breakdown"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?", help="scenario YAML (default: the paper scenario)")
    p.add_argument("--duration", type=float, help="simulated time [s] (default: the scenario's)")
    p.add_argument("--out", help="also write the JSON record to this file")


def _per_call_us(fn, number: int = 20000) -> float:
    """CPU microseconds per call (process time: less disturbed by other load than wall time)."""
    return min(timeit.repeat(fn, number=number, repeat=3, timer=time.process_time)) / number * 1e6


def breakdown(scenario, trajectory) -> dict[str, float]:
    """Microseconds per control step of each piece, measured on a mid-run state."""
    from ltl_coord_core.agent_core import adaptation_law
    from ltl_coord_core.control.control_law import ControlParams, PairCache, control_input
    from ltl_coord_core.sim.dynamics import DynamicsParams
    from ltl_coord_core.sim.integrator import HeldInputIntegrator
    from ltl_coord_core.sim.monitors import InvariantMonitor

    agents = scenario.agents
    n = len(agents)
    k = len(trajectory["time"]) // 2
    x = np.ascontiguousarray(trajectory["x"][k])
    v = np.ascontiguousarray(trajectory["v"][k])
    state = np.stack([x, v])
    params = [ControlParams.from_spec(a, scenario.gains) for a in agents]
    pairs = [PairCache() for _ in agents]
    radii = np.array([a.radius for a in agents])
    d_con = np.array([a.d_con for a in agents])
    nbs = [
        np.array([j for j in range(n) if j != r and np.linalg.norm(x[r] - x[j]) <= d_con[r]], dtype=np.intp)
        for r in range(n)
    ]
    masks = [np.ones(len(nb), dtype=bool) for nb in nbs]
    goal = np.zeros(3)

    def control():
        for r in range(n):
            nb = nbs[r]
            control_input(
                params[r], x[r], v[r], 1.0, goal, r == 0, x[nb], radii[nb], d_con[nb], masks[r], pairs[r]
            )

    sim = scenario.simulation
    integrator = HeldInputIntegrator(
        DynamicsParams.from_agents(agents), sim.control_period, sim.integration_step
    )
    u = np.zeros((n, 3))
    edges = [tuple(e) for e in trajectory["initial_edges"].tolist()]
    index = {i: r for r, i in enumerate(trajectory["agent_ids"].tolist())}
    monitor = InvariantMonitor([a.id for a in agents], radii, d_con, [(index[i], index[j]) for i, j in edges])

    laws = [adaptation_law(scenario, a.id) for a in agents]

    def adaptation():
        for r in range(n):
            laws[r].step(1.0, x[r], v[r], sim.control_period)

    return {
        "control_input (all agents)": _per_call_us(control, 5000),
        "integrator.advance (one period)": _per_call_us(lambda: integrator.advance(0.0, state, u), 5000),
        "monitor.observe (per sub-step) x substeps": _per_call_us(lambda: monitor.observe(0.0, state))
        * integrator.substeps,
        "adapt (all agents)": _per_call_us(adaptation, 5000),
    }


def loop_overhead(scenario, plans, duration: float = 20.0) -> float:
    """CPU microseconds per step of the message loop alone (TeamStepper + AgentCore plumbing:
    sensing, samples, validation, event barrier, Algorithm 1, records): control law, integrator
    and adaptation replaced by no-ops for a short run (the monitor still observes the state)."""
    import contextlib
    from unittest import mock

    import ltl_coord_core.agent_core as agent_core
    import ltl_coord_core.sim.inprocess as inprocess
    from ltl_coord_core.control.adaptation import AdaptationLaw
    from ltl_coord_core.sim.integrator import HeldInputIntegrator

    zero = np.zeros(3)
    with contextlib.ExitStack() as patches:
        # The names as agent_core looks them up at call time; restored on leaving the block.
        patches.enter_context(
            mock.patch.object(agent_core, "control_input_and_barriers", lambda *a: (zero, 1.0, 1.0))
        )
        patches.enter_context(mock.patch.object(AdaptationLaw, "step", lambda self, a_hat, *rest: a_hat))
        patches.enter_context(
            mock.patch.object(
                HeldInputIntegrator, "advance", lambda self, t, state, u, observer=None, hold=None: state
            )
        )
        best = math.inf
        for _ in range(3):
            cpu0 = time.process_time()
            result = inprocess.run_inprocess(scenario, duration=duration, plans=plans)
            best = min(best, (time.process_time() - cpu0) / result.summary["steps"])
    return best * 1e6


def run(args: argparse.Namespace) -> int:
    from ltl_coord_cli.errors import CliError
    from ltl_coord_core.planning import plan_team
    from ltl_coord_core.scenario import ScenarioError, default_scenario_path, load_scenario
    from ltl_coord_core.sim.inprocess import run_inprocess

    try:
        scenario = load_scenario(Path(args.scenario) if args.scenario else default_scenario_path())
    except ScenarioError as exc:
        raise CliError(str(exc)) from None
    plans = plan_team(scenario)
    cpu0 = time.process_time()
    result = run_inprocess(scenario, duration=args.duration, plans=plans)
    cpu = time.process_time() - cpu0
    s = result.summary
    steps = s["steps"]
    pieces = breakdown(scenario, result.trajectory)
    per_step = s["wall_time"] / steps * 1e6
    pieces["run loop bookkeeping (pieces stubbed)"] = loop_overhead(scenario, plans)
    record = {
        "scenario": s["scenario"],
        "sim_time": s["sim_time"],
        "steps": steps,
        "wall_time": s["wall_time"],
        "cpu_time": cpu,
        "steps_per_second": s["steps_per_second"],
        "us_per_step_wall": per_step,
        "us_per_step_cpu": cpu / steps * 1e6,
        "breakdown_us_per_step": pieces,
        "goal_times": s["goal_times"],
        "ok": s["ok"],
    }
    print(
        f"in-process run: {s['sim_time']:g} s simulated, {steps} steps, wall {s['wall_time']:.2f} s, "
        f"cpu {cpu:.2f} s, {s['steps_per_second']:.0f} steps/s ({per_step:.1f} us/step)"
    )
    print(
        "goal times: "
        + ", ".join(f"agent {g['agent']} {g['point']} {g['time']:.2f} s" for g in s["goal_times"])
    )
    print("per-step CPU cost [us] of the pieces, timed in isolation:")
    for name, us in pieces.items():
        print(f"  {name:45s} {us:8.1f}")
    if args.out:
        Path(args.out).write_text(json.dumps(record, indent=2) + "\n")
    return 0 if s["ok"] else 1


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="bench-inprocess", description=__doc__)
    add_arguments(parser)
    sys.exit(run(parser.parse_args()))
