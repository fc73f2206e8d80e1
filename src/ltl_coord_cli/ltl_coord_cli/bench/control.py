"""`ltl-coord bench control`: cost of the control core and accuracy of the fixed-step integration.

On the scenario (default: the paper's), prints
- `control_input` calls/s per number of sensed neighbours (CPU time, best of 3 repeats),
- one held-input RK4 period and one monitor observation [us],
- a closed loop of the core alone (the priority-1 agent active towards `--goal`, the others passive,
  no switching) for `--duration` s: CPU time per step, and the largest change of the positions when
  the integration step is halved (the integration tolerance of the run).
Also runnable as `python -m ltl_coord_cli.bench.control`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import timeit

import numpy as np

HELP = "control core: control_input calls/s, RK4 period cost, step-halving accuracy"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?", help="scenario YAML (default: the paper scenario)")
    p.add_argument("--duration", type=float, default=100.0, help="closed-loop time [s] (default 100)")
    p.add_argument("--goal", default=None, help="goal point of the active agent (default: first point)")
    p.add_argument("--out", help="also write the JSON record to this file")


def _per_call_us(fn, number: int = 20000) -> float:
    return min(timeit.repeat(fn, number=number, repeat=3, timer=time.process_time)) / number * 1e6


def closed_loop(scenario, goal: np.ndarray, duration: float, step: float) -> tuple[np.ndarray, dict]:
    """Positions at every control step of the fixed-mode closed loop, and its figures."""
    from ltl_coord_core.agent_core import adaptation_law
    from ltl_coord_core.control.control_law import ControlParams, control_input, initial_neighbours
    from ltl_coord_core.sim.dynamics import DynamicsParams
    from ltl_coord_core.sim.integrator import HeldInputIntegrator
    from ltl_coord_core.sim.monitors import InvariantMonitor, communication_edges

    agents = scenario.agents
    n = len(agents)
    sim = scenario.simulation
    period = sim.control_period
    params = [ControlParams.from_spec(a, scenario.gains) for a in agents]
    laws = [adaptation_law(scenario, a.id) for a in agents]
    integ = HeldInputIntegrator(DynamicsParams.from_agents(agents), period, step)
    radii = np.array([a.radius for a in agents])
    d_con = np.array([a.d_con for a in agents])
    state = np.zeros((2, n, 3))
    state[0] = [a.initial_position for a in agents]
    x0 = state[0]
    dist0 = np.linalg.norm(x0[:, None] - x0[None], axis=2)
    n0 = []
    for i in range(n):
        seen = [j for j in range(n) if j != i and dist0[i, j] <= d_con[i]]
        found = initial_neighbours(x0[i], d_con[i], seen, x0[seen], d_con[seen])
        n0.append(np.array([j in found for j in range(n)]))
    monitor = InvariantMonitor([a.id for a in agents], radii, d_con, communication_edges(x0, d_con))
    active = [a.priority == 1 for a in agents]
    a_hat = [float(sim.a_hat0)] * n
    u = np.zeros((n, 3))
    steps = round(duration / period)
    out = np.empty((steps + 1, n, 3))
    out[0] = x0
    cpu_control = 0.0
    cpu0 = time.process_time()
    for k in range(steps):
        x, v = state[0], state[1]
        c0 = time.process_time()
        dist2 = np.einsum("ijk,ijk->ij", x[:, None] - x[None], x[:, None] - x[None])
        for i in range(n):
            nb = np.flatnonzero((dist2[i] <= d_con[i] ** 2) & (np.arange(n) != i))
            u[i] = control_input(
                params[i], x[i], v[i], a_hat[i], goal, active[i], x[nb], radii[nb], d_con[nb], n0[i][nb]
            )
            a_hat[i] = laws[i].step(a_hat[i], x[i], v[i], period)
        cpu_control += time.process_time() - c0
        state = integ.advance(k * period, state, u, monitor.observe)
        out[k + 1] = state[0]
    cpu = time.process_time() - cpu0
    figures = {
        "steps": steps,
        "substeps": integ.substeps,
        "cpu_s": cpu,
        "cpu_us_per_step": cpu / steps * 1e6,
        "control_cpu_s": cpu_control,
        "min_clearance": monitor.min_clearance,
        "max_edge_ratio": monitor.max_edge_ratio,
        "violations": len(monitor.collisions) + len(monitor.connectivity_breaks) + len(monitor.non_finite),
        "a_hat_max": max(a_hat),
    }
    return out, figures


def run(args: argparse.Namespace) -> int:
    from ltl_coord_core.control.control_law import ControlParams, PairCache, control_input
    from ltl_coord_core.scenario import default_scenario_path, load_scenario
    from ltl_coord_core.sim.dynamics import DynamicsParams
    from ltl_coord_core.sim.integrator import HeldInputIntegrator
    from ltl_coord_core.sim.monitors import InvariantMonitor, communication_edges

    scenario = load_scenario(args.scenario or default_scenario_path())
    agents = scenario.agents
    n = len(agents)
    sim = scenario.simulation
    goal_name = args.goal or next(iter(scenario.points))
    if goal_name not in scenario.points:
        print(f"error: --goal {goal_name!r} is not a point of the scenario", file=sys.stderr)
        return 2
    goal = np.asarray(scenario.points[goal_name], dtype=float)
    record: dict = {"scenario": str(scenario.path), "goal": goal_name}

    p = ControlParams.from_spec(agents[0], scenario.gains)
    x = np.zeros(3)
    v = np.array([0.1, -0.2, 0.3])
    rows = []
    for k in range(5):
        pos = np.array([[2.5 * np.cos(a), 2.5 * np.sin(a), 0.3 * a] for a in range(k)]).reshape(k, 3)
        r, d, m = np.ones(k), np.full(k, p.d_con), np.ones(k, dtype=bool)
        pairs = PairCache()  # as the agent keeps it: the constants of one sensed set, cached
        us = _per_call_us(
            lambda pos=pos, r=r, d=d, m=m, pairs=pairs: control_input(
                p, x, v, 0.5, goal, True, pos, r, d, m, pairs
            )
        )
        rows.append((k, us, 1e6 / us))
    record["control_input"] = [{"neighbours": k, "us": us, "calls_per_s": c} for k, us, c in rows]
    print("control_input (CPU time per call, best of 3):")
    for k, us, c in rows:
        print(f"  {k} neighbours: {us:6.2f} us  {c:9.0f} calls/s")

    dyn = DynamicsParams.from_agents(agents)
    integ = HeldInputIntegrator(dyn, sim.control_period, sim.integration_step)
    x0 = np.array([a.initial_position for a in agents])
    state = np.stack((x0, np.zeros((n, 3)) + 0.1))
    u = np.ones((n, 3))
    d_con = np.array([a.d_con for a in agents])
    monitor = InvariantMonitor(
        [a.id for a in agents], [a.radius for a in agents], d_con, communication_edges(x0, d_con)
    )
    record["advance_us"] = _per_call_us(lambda: integ.advance(0.0, state, u), 5000)
    record["observe_us"] = _per_call_us(lambda: monitor.observe(0.0, state), 20000)
    print(
        f"integrator.advance (one period, {integ.substeps} RK4 sub-step(s)): "
        f"{record['advance_us']:.1f} us;  monitor.observe: {record['observe_us']:.1f} us"
    )

    step = sim.integration_step
    coarse, figures = closed_loop(scenario, goal, args.duration, step)
    fine, _ = closed_loop(scenario, goal, args.duration, step / 2)
    diff = float(np.abs(coarse - fine).max())
    record.update(closed_loop=figures, step_halving_max_dx_m=diff)
    print(
        f"closed loop {args.duration:g} s (agent of priority 1 -> {goal_name}, no switching): "
        f"{figures['cpu_us_per_step']:.1f} us CPU/step ({figures['control_cpu_s'] / figures['cpu_s']:.0%}"
        f" in control_input+adapt), min clearance {figures['min_clearance']:.3f} m, "
        f"max edge ratio {figures['max_edge_ratio']:.4f}, violations {figures['violations']}"
    )
    print(f"step halving (h = {step:g} s -> {step / 2:g} s): max position change {diff:.3e} m")
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(record, fh, indent=2)
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_arguments(parser)
    return run(parser.parse_args())


if __name__ == "__main__":
    sys.exit(main())
