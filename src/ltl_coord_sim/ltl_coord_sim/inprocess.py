"""In-process reference run: the whole team in one process, with exactly the agents' functions.

Every agent is simulated as the distributed node will be: it plans its own task
(`plan_for_formula`), finds its initial neighbours N0(i) from what it senses at t0 within its
own d_con,i, and at each control step computes `control_input` (eq. (4)) from its own state, its
adaptation estimate and the agents it senses, with mode and goal from its own Algorithm 1 state
(`HybridAgent`). Step/event timing contract (team brief), for step k at t_k = k T:

1. every agent has applied the goal events emitted at steps < k;
2. it takes md_i and c = plan step s_i from its hybrid state;
3. it computes u_i(k) from x_i(t_k), v_i(t_k), a_hat_i(t_k) and the neighbours sensed at t_k;
4. if active and ||x_i(t_k) - c|| < r_i it emits one goal event (time t_k);
then a_hat_i(t_{k+1}) = adapt(a_hat_i(t_k), x_i(t_k), v_i(t_k)) (eq. (5)), the simulator holds
every u_i(k) over [t_k, t_{k+1}) with RK4 sub-steps (the invariant monitor observes each
sub-step), and every agent applies the events of step k before step k + 1.

The run stops early at the first invariant violation (collision, connectivity break, non-finite
state or input, not exactly one active agent, hybrid conflict); the run directory is still
written and `RunResult.ok` is False.

`summary.json` keys: backend, scenario, scenario_name, seed, duration, control_period,
integration_step, substeps, steps, sim_time [s], wall_time [s], steps_per_second, ok,
stop_reason, goals_reached, goal_times (list of {turn, time, agent, point}), first_goal_times
(agent -> time or null), first_goal_order (agent ids in the order of their first goals),
behaviours (agent -> list of provided-service sets, one per goal event), plans (agent ->
{prefix, suffix: [{point, services}]}), initial_edges, min_clearance [m] (+ pair, time),
max_edge_ratio (+ edge, time), collisions, connectivity_breaks, non_finite, hybrid_violations
(lists of {kind, time, agents, value}), a_hat_final, a_hat_max.
"""

from __future__ import annotations

import math
import time as wallclock
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ltl_coord_agent.control.adaptation import adapt
from ltl_coord_agent.control.barrier import beta_col, beta_con
from ltl_coord_agent.control.control_law import ControlParams, control_input, initial_neighbours
from ltl_coord_agent.control.hybrid import ApplyResult, GoalEvent, HybridAgent
from ltl_coord_agent.scenario import Scenario
from ltl_coord_sim import rundir
from ltl_coord_sim.dynamics import DynamicsParams
from ltl_coord_sim.integrator import HeldInputIntegrator
from ltl_coord_sim.monitors import InvariantMonitor, Violation

ProgressFn = Callable[["Progress"], None]


@dataclass(frozen=True)
class Progress:
    """Reported to the progress callback at a modest rate (about once per wall second)."""

    sim_time: float  # [s]
    duration: float  # [s]
    goals_reached: int
    last_event: GoalEvent | None
    wall_time: float  # [s]


@dataclass
class RunResult:
    ok: bool
    summary: dict[str, Any]
    events: list[GoalEvent]
    violations: list[Violation]
    out_dir: Path | None
    trajectory: dict[str, np.ndarray] = field(repr=False, default_factory=dict)

    @property
    def message(self) -> str:
        """One line naming the first violation ('' when the run is fine)."""
        if not self.violations:
            return ""
        v = self.violations[0]
        who = ", ".join(str(a) for a in v.agents)
        return f"{v.kind.replace('_', ' ')} at t = {v.time:.4f} s (agents {who}, value {v.value:.6g})"


def plan_team(scenario: Scenario) -> dict[int, Any]:
    """Each agent's plan from its own formula, labels and start (the planner of the LTL layer)."""
    from ltl_coord_agent.ltl.planner import plan_for_formula

    points = {name: (float(p[0]), float(p[1]), float(p[2])) for name, p in scenario.points.items()}
    plans = {}
    for a in scenario.agents:
        start = (float(a.initial_position[0]), float(a.initial_position[1]),
                 float(a.initial_position[2]))
        plans[a.id] = plan_for_formula(a.formula, points, a.labels, start, beta=scenario.gains.beta,
                                       services=a.services, agent_id=a.id)
    return plans


def _sensed(dist2_row: np.ndarray, d_con2: float, own: int) -> np.ndarray:
    """Rows of the agents this agent senses: ||x_i - x_j|| <= d_con,i, itself excluded."""
    mask = dist2_row <= d_con2
    mask[own] = False
    return np.flatnonzero(mask)


def run_inprocess(
    scenario: Scenario,
    duration: float | None = None,
    out_dir: str | Path | None = None,
    plans: Mapping[int, Any] | None = None,
    progress: ProgressFn | None = None,
    progress_interval: float = 1.0,
) -> RunResult:
    """Simulate `scenario` for `duration` [s] (default: the scenario's) and write `out_dir`."""
    wall0 = wallclock.perf_counter()
    agents = scenario.agents
    sim = scenario.simulation
    n = len(agents)
    ids = [a.id for a in agents]
    period = sim.control_period
    horizon = sim.duration if duration is None else float(duration)
    if not (math.isfinite(horizon) and horizon > 0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
    steps = int(math.floor(horizon / period + 1e-9))
    if plans is None:
        plans = plan_team(scenario)
    priorities = {a.id: a.priority for a in agents}
    hybrid = [HybridAgent.from_plan(a.id, a.priority, n, a.radius, plans[a.id], priorities)
              for a in agents]
    params = [ControlParams.from_spec(a, scenario.gains) for a in agents]
    dyn = DynamicsParams.from_agents(agents)
    integrator = HeldInputIntegrator(dyn, period, sim.integration_step)
    radii = np.array([a.radius for a in agents])
    d_con = np.array([a.d_con for a in agents])
    d_con2 = d_con * d_con
    mu_a = scenario.gains.mu_a

    state = np.zeros((2, n, 3))
    state[0] = np.array([a.initial_position for a in agents])
    # N0(i): what agent i senses at t0 within its own d_con,i, each agent on its own
    x0 = state[0]
    diff0 = x0[:, None, :] - x0[None, :, :]
    dist2_0 = np.einsum("ijk,ijk->ij", diff0, diff0)  # ||x_i - x_j||^2 at t0 [m^2]
    n0_rows: list[np.ndarray] = []
    for r in range(n):
        seen = _sensed(dist2_0[r].copy(), d_con2[r], r)
        n0 = initial_neighbours(x0[r], d_con[r], [ids[j] for j in seen], x0[seen], d_con[seen])
        member = np.zeros(n, dtype=bool)
        member[[ids.index(j) for j in n0]] = True
        n0_rows.append(member)
    initial_edges = [(r, c) for r in range(n) for c in range(r + 1, n) if n0_rows[r][c] and n0_rows[c][r]]
    monitor = InvariantMonitor(ids, radii, d_con, initial_edges)
    monitor.observe(0.0, state)

    rows = steps + 1
    rec_x = np.full((rows, n, 3), np.nan)
    rec_v = np.full((rows, n, 3), np.nan)
    rec_u = np.full((rows, n, 3), np.nan)
    rec_a = np.full((rows, n), np.nan)
    # hybrid state changes only at events: (first step, kappa per agent, s per agent)
    segments: list[tuple[int, list[int], list[int]]] = [
        (0, [h.kappa for h in hybrid], [h.s for h in hybrid])]

    a_hat = [float(sim.a_hat0)] * n
    u = np.zeros((n, 3))
    events: list[GoalEvent] = []
    hybrid_violations: list[Violation] = []
    stop_reason = ""
    last_report = wall0
    recorded = 0
    k = 0
    goal_pos = team_goal_positions(hybrid)
    modes = [h.active for h in hybrid]
    not_self = ~np.eye(n, dtype=bool)
    # per agent: sensed-set bytes -> (rows, radii, d_con, in N0) of those neighbours
    nb_cache: list[dict[bytes, tuple[np.ndarray, ...]]] = [{} for _ in range(n)]
    d_con2_col = d_con2[:, None]
    while True:
        t = k * period
        x = state[0]
        v = state[1]
        rec_x[k] = x
        rec_v[k] = v
        rec_a[k] = a_hat
        recorded = k + 1
        if k == steps or stop_reason:
            break
        if sum(modes) != 1:
            hybrid_violations.append(Violation(
                "active_count", t, tuple(ids[r] for r in range(n) if modes[r]), float(sum(modes))))
            stop_reason = f"{sum(modes)} agents active at t = {t:g} s (exactly one expected)"
            break
        diff = x[:, None, :] - x[None, :, :]
        # agent i senses j iff ||x_i - x_j|| <= d_con,i
        sensed = (np.einsum("ijk,ijk->ij", diff, diff) <= d_con2_col) & not_self
        step_events: list[GoalEvent] = []
        for r in range(n):
            row = sensed[r]
            key = row.tobytes()
            known = nb_cache[r].get(key)
            if known is None:
                nb = row.nonzero()[0]
                known = nb_cache[r][key] = (nb, radii[nb], d_con[nb], n0_rows[r][nb])
            nb, nb_radii, nb_d_con, nb_initial = known
            xr = x[r]
            vr = v[r]
            # eq. (4): u_i(c_{i s_i}, md_i) from own state and the agents sensed at t_k
            u[r] = control_input(params[r], xr, vr, a_hat[r], goal_pos[r], modes[r], x[nb],
                                 nb_radii, nb_d_con, nb_initial)
            if modes[r] and hybrid[r].goal_reached(xr):
                step_events.append(hybrid[r].make_event(t, xr))
            # eq. (5), once per control period from the state sampled at t_k
            a_hat[r] = adapt(a_hat[r], mu_a, params[r].fbar_scale, xr, vr, period)
        rec_u[k] = u
        if not math.isfinite(float(u.sum())):
            bad = tuple(ids[r] for r in range(n) if not np.isfinite(u[r]).all())
            monitor.non_finite.append(Violation("non_finite", t, bad, float("nan")))
            stop_reason = f"non-finite control input at t = {t:g} s"
            break
        state = integrator.advance(t, state, u, monitor.observe)
        k += 1
        if step_events:
            for ev in step_events:
                events.append(ev)
                for r in range(n):
                    result = hybrid[r].apply_event(ev)
                    if result is not ApplyResult.APPLIED:
                        hybrid_violations.append(
                            Violation("hybrid_conflict", t, (ids[r], ev.agent), float(ev.turn)))
                        stop_reason = (f"agent {ids[r]} could not apply the event of turn "
                                       f"{ev.turn}: {result.value}")
            goal_pos = team_goal_positions(hybrid)
            modes = [h.active for h in hybrid]
            segments.append((k, [h.kappa for h in hybrid], [h.s for h in hybrid]))
        if not monitor.ok:
            first = min(monitor.collisions + monitor.connectivity_breaks + monitor.non_finite,
                        key=lambda viol: viol.time)
            stop_reason = f"{first.kind.replace('_', ' ')} at t = {first.time:g} s"
        if progress is not None and k % 100 == 0:
            now = wallclock.perf_counter()
            if now - last_report >= progress_interval:
                last_report = now
                progress(Progress(k * period, horizon, len(events), events[-1] if events else None,
                                  now - wall0))

    sim_time = (recorded - 1) * period
    wall_time = wallclock.perf_counter() - wall0
    trajectory = _trajectory_arrays(scenario, hybrid, rec_x[:recorded], rec_v[:recorded],
                                    rec_u[:recorded], rec_a[:recorded], segments, initial_edges,
                                    period)
    violations = monitor.collisions + monitor.connectivity_breaks + monitor.non_finite + hybrid_violations
    violations.sort(key=lambda v: v.time)
    ok = not violations and not stop_reason
    first_goal: dict[int, float | None] = {i: None for i in ids}
    order: list[int] = []
    for ev in events:
        if first_goal[ev.agent] is None:
            first_goal[ev.agent] = ev.time
            order.append(ev.agent)
    summary: dict[str, Any] = {
        "backend": "inprocess",
        "scenario": str(scenario.path) if scenario.path is not None else None,
        "scenario_name": scenario.name,
        "seed": sim.seed,
        "duration": horizon,
        "control_period": period,
        "integration_step": integrator.step,
        "substeps": integrator.substeps,
        "steps": recorded - 1,
        "sim_time": sim_time,
        "wall_time": wall_time,
        "steps_per_second": (recorded - 1) / wall_time if wall_time > 0 else None,
        "ok": ok,
        "stop_reason": stop_reason or None,
        "goals_reached": len(events),
        "goal_times": [{"turn": e.turn, "time": e.time, "agent": e.agent, "point": e.point}
                       for e in events],
        "first_goal_times": {str(i): first_goal[i] for i in ids},
        "first_goal_order": order,
        "behaviours": {str(i): [sorted(e.services) for e in events if e.agent == i] for i in ids},
        "plans": {
            str(a.id): {
                part: [{"point": s.point, "services": sorted(s.services)}
                       for s in getattr(plans[a.id], part)]
                for part in ("prefix", "suffix")
            }
            for a in agents
        },
        "initial_edges": [[ids[a], ids[b]] for a, b in initial_edges],
        **monitor.summary(),
        "hybrid_violations": [v.to_dict() for v in hybrid_violations],
        "a_hat_final": {str(i): a for i, a in zip(ids, a_hat)},
        "a_hat_max": float(np.nanmax(trajectory["a_hat"])),
    }
    out_path = Path(out_dir) if out_dir is not None else None
    if out_path is not None:
        rundir.write_trajectory(out_path, trajectory)
        rundir.write_events(out_path, [e.to_json() for e in events])
        rundir.write_summary(out_path, summary)
    return RunResult(ok, summary, events, violations, out_path, trajectory)


def _trajectory_arrays(scenario: Scenario, hybrid: Sequence[HybridAgent], x: np.ndarray,
                       v: np.ndarray, u: np.ndarray, a_hat: np.ndarray,
                       segments: Sequence[tuple[int, list[int], list[int]]],
                       initial_edges: Sequence[tuple[int, int]], period: float) -> dict[str, np.ndarray]:
    """The `trajectory.npz` arrays (see `rundir`); hybrid columns expanded from their segments."""
    agents = scenario.agents
    rows, n = x.shape[0], x.shape[1]
    ids = [a.id for a in agents]
    radii = np.array([a.radius for a in agents])
    d_con = np.array([a.d_con for a in agents])
    priority = np.array([a.priority for a in agents])
    kappa = np.zeros((rows, n), dtype=np.int32)
    plan_index = np.zeros((rows, n), dtype=np.int32)
    goal = np.zeros((rows, n, 3))
    for q, (first, kap, s) in enumerate(segments):
        last = segments[q + 1][0] if q + 1 < len(segments) else rows
        kappa[first:last] = kap
        plan_index[first:last] = s
        goal[first:last] = [hybrid[r].plan_steps[s[r]].position for r in range(n)]
    pair_i, pair_j = np.triu_indices(n, 1)
    diff = x[:, pair_i] - x[:, pair_j]
    dist2 = np.einsum("kmj,kmj->km", diff, diff)  # ||x_i - x_j||^2 [m^2]
    edge_cols = [int(np.flatnonzero((pair_i == a) & (pair_j == b))[0]) for a, b in initial_edges]
    edge_i = np.array([e[0] for e in initial_edges], dtype=np.intp)
    edge_j = np.array([e[1] for e in initial_edges], dtype=np.intp)
    with np.errstate(invalid="ignore"):
        beta_col_values = beta_col(dist2, radii[pair_i] + radii[pair_j],
                                   np.minimum(d_con[pair_i], d_con[pair_j]),
                                   scenario.gains.beta_col_bar)
        beta_con_values = beta_con(dist2[:, edge_cols], np.minimum(d_con[edge_i], d_con[edge_j]),
                                   scenario.gains.beta_con_bar)
    return {
        "time": np.arange(rows) * period,
        "agent_ids": np.array(ids, dtype=np.int64),
        "x": x,
        "v": v,
        "u": u,
        "a_hat": a_hat,
        "mode": (kappa == priority).astype(np.int8),
        "kappa": kappa,
        "plan_index": plan_index,
        "goal_distance": np.linalg.norm(x - goal, axis=2),
        "pairs": np.array([(ids[a], ids[b]) for a, b in zip(pair_i, pair_j)],
                          dtype=np.int64).reshape(-1, 2),
        "beta_col": beta_col_values,
        "initial_edges": np.array([(ids[a], ids[b]) for a, b in initial_edges],
                                  dtype=np.int64).reshape(-1, 2),
        "beta_con": beta_con_values,
    }


def team_goal_positions(hybrid: Sequence[HybridAgent]) -> list[np.ndarray]:
    """Current goal c_{i s_i} of each agent, (3,) arrays [m]."""
    return [np.asarray(h.goal.position, dtype=float) for h in hybrid]
