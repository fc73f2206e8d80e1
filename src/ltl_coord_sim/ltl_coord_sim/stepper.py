"""The simulator node's team bookkeeping without ROS: true state, what each agent senses, held-input
integration with the invariant monitor, the record of the run and its run directory.

The one implementation of these for both backends: the simulator node drives it from messages,
the in-process reference run (`ltl_coord_sim.inprocess`) from a loop over the agents' `AgentCore`
objects. Sensing uses the pairwise distances in ascending agent order; the initial edges (for the
monitor) are where both ends have the other in their N0 (what each senses at t0). The agents'
quantities (u, mode, a_hat, kappa, plan index, goal distance) arrive in their answers and are
recorded per step.

`summary.json` keys: backend, scenario, scenario_name, seed, duration, control_period,
integration_step, substeps, steps, sim_time [s], wall_time [s], steps_per_second, ok,
stop_reason, goals_reached, goal_times (list of {turn, time, agent, point}), first_goal_times
(agent -> time or null), first_goal_order (agent ids in the order of their first goals),
behaviours (agent -> list of provided-service sets, one per goal event), plans (agent ->
{prefix, suffix: [{point, services}]}), initial_edges, min_clearance [m] (+ pair, time),
max_edge_ratio (+ edge, time), collisions, connectivity_breaks, non_finite, hybrid_violations
(lists of {kind, time, agents, value}), a_hat_final, a_hat_max, then the caller's extra keys.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ltl_coord_agent.control.barrier import beta_col, beta_con
from ltl_coord_agent.control.control_law import initial_neighbours
from ltl_coord_agent.control.hybrid import GoalEvent
from ltl_coord_agent.scenario import Scenario
from ltl_coord_sim import rundir
from ltl_coord_sim.dynamics import DynamicsParams
from ltl_coord_sim.integrator import HeldInputIntegrator
from ltl_coord_sim.monitors import InvariantMonitor, Violation


class Sensed(NamedTuple):
    """What one agent senses at one step: parallel arrays in ascending agent order."""

    ids: tuple[int, ...]
    positions: np.ndarray  # (m, 3) [m]
    radii: np.ndarray  # (m,) [m]
    d_con: np.ndarray  # (m,) [m]


class TeamStepper:
    """State of the whole team at step `k`, advanced one control period at a time."""

    def __init__(self, scenario: Scenario, duration: float | None = None) -> None:
        self.scenario = scenario
        agents = scenario.agents
        sim = scenario.simulation
        self.ids = [a.id for a in agents]
        self.row = {a: r for r, a in enumerate(self.ids)}
        n = self.n = len(agents)
        self.period = sim.control_period
        self.duration = sim.duration if duration is None else float(duration)
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
        self.steps = int(math.floor(self.duration / self.period + 1e-9))
        self.integrator = HeldInputIntegrator(DynamicsParams.from_agents(agents), self.period,
                                              sim.integration_step)
        self.radii = np.array([a.radius for a in agents])
        self.d_con = np.array([a.d_con for a in agents])
        self._d_con2 = self.d_con * self.d_con
        self._d_con2_col = self._d_con2[:, None]
        self._not_self = ~np.eye(n, dtype=bool)
        # per row: sensed-row mask bytes -> (ids, rows, radii, d_con) of those agents
        self._sensed_cache: list[dict[bytes, tuple[tuple[int, ...], np.ndarray, np.ndarray, np.ndarray]]] = \
            [{} for _ in range(n)]
        self.state = np.zeros((2, n, 3))
        self.state[0] = np.array([a.initial_position for a in agents])
        self._update_distances()
        x0 = self.state[0]
        n0_rows = []
        for r in range(n):
            seen = self._sensed_rows(r)[1]
            n0 = initial_neighbours(x0[r], self.d_con[r], [self.ids[j] for j in seen], x0[seen],
                                    self.d_con[seen])
            n0_rows.append({self.row[j] for j in n0})
        self.initial_edges = [(r, c) for r in range(n) for c in range(r + 1, n)
                              if c in n0_rows[r] and r in n0_rows[c]]
        self.monitor = InvariantMonitor(self.ids, self.radii, self.d_con, self.initial_edges)
        self.monitor.observe(0.0, self.state)
        self.pair_i, self.pair_j = np.triu_indices(n, 1)
        rows = self.steps + 1
        self.rec_x = np.full((rows, n, 3), np.nan)
        self.rec_v = np.full((rows, n, 3), np.nan)
        self.rec_u = np.full((rows, n, 3), np.nan)
        self.rec_a = np.full((rows, n), np.nan)
        self.rec_mode = np.zeros((rows, n), dtype=np.int8)
        self.rec_kappa = np.zeros((rows, n), dtype=np.int32)
        self.rec_s = np.zeros((rows, n), dtype=np.int32)
        self.rec_gd = np.full((rows, n), np.nan)
        self.rec_d2 = np.full((rows, len(self.pair_i)), np.nan)
        self.k = 0
        self.recorded = 0
        self.events_emitted = 0  # events announced in the commands of steps < k
        self.events: dict[int, GoalEvent] = {}
        self.hybrid_violations: list[Violation] = []
        self.stop_reason = ""
        self.handover_steps = 0
        self._record_state()

    # -- sensing -----------------------------------------------------------------------------

    def _update_distances(self) -> None:
        x = self.state[0]
        diff = x[:, None, :] - x[None, :, :]
        self._dist2 = np.einsum("ijk,ijk->ij", diff, diff)  # ||x_i - x_j||^2 [m^2]
        # agent i senses j iff ||x_i - x_j|| <= d_con,i (itself excluded)
        self._sensed_mask = (self._dist2 <= self._d_con2_col) & self._not_self

    def _sensed_rows(self, r: int) -> tuple[tuple[int, ...], np.ndarray, np.ndarray, np.ndarray]:
        mask = self._sensed_mask[r]
        key = mask.tobytes()
        known = self._sensed_cache[r].get(key)
        if known is None:
            rows = np.flatnonzero(mask)
            known = self._sensed_cache[r][key] = (tuple(self.ids[j] for j in rows), rows,
                                                  self.radii[rows], self.d_con[rows])
        return known

    def sensed(self, r: int) -> Sensed:
        """The agents row `r` senses now: ``||x_i - x_j|| <= d_con,i`` (itself excluded)."""
        ids, rows, radii, d_con = self._sensed_rows(r)
        return Sensed(ids, self.state[0][rows], radii, d_con)

    @property
    def time(self) -> float:
        """t_k = k T [s]."""
        return self.k * self.period

    @property
    def finished(self) -> bool:
        return self.k >= self.steps or bool(self.stop_reason)

    # -- recording ---------------------------------------------------------------------------

    def _record_state(self) -> None:
        k = self.k
        self.rec_x[k] = self.state[0]
        self.rec_v[k] = self.state[1]
        self.rec_d2[k] = self._dist2[self.pair_i, self.pair_j]
        self.recorded = k + 1

    def record_status(self, r: int, step: int, mode: int, a_hat: float, kappa: int, plan_index: int,
                      goal_distance: float) -> bool:
        """An agent's AgentStatus of `step` (False when the step is outside the record)."""
        if not 0 <= step <= self.steps:
            return False
        self.rec_mode[step, r] = mode
        self.rec_a[step, r] = a_hat
        self.rec_kappa[step, r] = kappa
        self.rec_s[step, r] = plan_index
        self.rec_gd[step, r] = goal_distance
        return True

    def record_event(self, event: GoalEvent, step: int) -> bool:
        """A goal event from the event topic; kept once per turn, only for steps < the last one."""
        if event.turn in self.events or not 0 <= step < self.steps or event.agent not in self.row:
            return False
        self.events[event.turn] = event
        return True

    # -- stepping ----------------------------------------------------------------------------

    def advance(self, u: np.ndarray, modes: np.ndarray, events: int, allow_handover: bool = False) -> str:
        """Hold `u` (N, 3) [N] over [t_k, t_{k+1}) and move to step k + 1.

        `modes` (N,) are the modes the agents used at step k, `events` the number of goal events
        they emitted at step k. Returns the stop reason ('' while the run goes on).
        `allow_handover` (realtime mode): no active agent is allowed (an event in flight: the
        emitter has moved on, the next agent has not received it yet) and counted in
        `handover_steps`; two or more active agents still stop the run.
        """
        k = self.k
        t = self.time
        self.rec_mode[k] = modes
        active = int(np.sum(modes))
        if active == 0 and allow_handover:
            self.handover_steps += 1
        elif active != 1:
            who = tuple(self.ids[r] for r in range(self.n) if modes[r])
            self.hybrid_violations.append(Violation("active_count", t, who, float(active)))
            self.stop_reason = f"{active} agents active at t = {t:g} s (exactly one expected)"
            return self.stop_reason
        self.rec_u[k] = u
        if not np.isfinite(u).all():
            bad = tuple(self.ids[r] for r in range(self.n) if not np.isfinite(u[r]).all())
            self.monitor.non_finite.append(Violation("non_finite", t, bad, float("nan")))
            self.stop_reason = f"non-finite control input at t = {t:g} s"
            return self.stop_reason
        self.state = self.integrator.advance(t, self.state, u, self.monitor.observe)
        self.events_emitted += events
        self.k = k + 1
        self._update_distances()
        self._record_state()
        mon = self.monitor
        if not mon.ok:
            first = min(mon.collisions + mon.connectivity_breaks + mon.non_finite, key=lambda v: v.time)
            self.stop_reason = f"{first.kind.replace('_', ' ')} at t = {first.time:g} s"
        return self.stop_reason

    def stop(self, reason: str) -> None:
        """Stop the run for a reason outside the team state (timeout, interrupt)."""
        if not self.stop_reason:
            self.stop_reason = reason

    # -- results -----------------------------------------------------------------------------

    def event_list(self) -> list[GoalEvent]:
        """Received events in turn order, `position` = the agent's x at the event step [m]."""
        out = []
        for turn in sorted(self.events):
            e = self.events[turn]
            step = int(round(e.time / self.period))
            if step >= self.recorded:
                continue
            x = self.rec_x[step, self.row[e.agent]]
            out.append(GoalEvent(e.turn, step * self.period, e.agent, e.point, e.services,
                                 e.plan_index, (float(x[0]), float(x[1]), float(x[2]))))
        return out

    def trajectory(self) -> dict[str, np.ndarray]:
        n_rec = self.recorded
        pi, pj = self.pair_i, self.pair_j
        d_con = self.d_con
        edges = self.initial_edges
        edge_i = np.array([e[0] for e in edges], dtype=np.intp)
        edge_j = np.array([e[1] for e in edges], dtype=np.intp)
        cols = [int(np.flatnonzero((pi == a) & (pj == b))[0]) for a, b in edges]
        ids = self.ids
        gains = self.scenario.gains
        with np.errstate(invalid="ignore"):
            return {
                "time": np.arange(n_rec) * self.period,
                "agent_ids": np.array(ids),
                "x": self.rec_x[:n_rec],
                "v": self.rec_v[:n_rec],
                "u": self.rec_u[:n_rec],
                "a_hat": self.rec_a[:n_rec],
                "mode": self.rec_mode[:n_rec],
                "kappa": self.rec_kappa[:n_rec],
                "plan_index": self.rec_s[:n_rec],
                "goal_distance": self.rec_gd[:n_rec],
                "pairs": np.array([(ids[a], ids[b]) for a, b in zip(pi, pj)], dtype=np.int64).reshape(-1, 2),
                "beta_col": beta_col(self.rec_d2[:n_rec], self.radii[pi] + self.radii[pj],
                                     np.minimum(d_con[pi], d_con[pj]), gains.beta_col_bar),
                "initial_edges": np.array([(ids[a], ids[b]) for a, b in edges],
                                          dtype=np.int64).reshape(-1, 2),
                "beta_con": beta_con(self.rec_d2[:n_rec][:, cols], np.minimum(d_con[edge_i], d_con[edge_j]),
                                     gains.beta_con_bar),
            }

    def summary(self, wall_time: float, plans: Mapping[int, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
        """summary.json (keys: module doc) plus `extra` (which may override `backend`)."""
        sim = self.scenario.simulation
        ids = self.ids
        events = self.event_list()
        mon = self.monitor
        violations = mon.collisions + mon.connectivity_breaks + mon.non_finite + self.hybrid_violations
        steps = self.recorded - 1
        first_goal: dict[int, float | None] = {i: None for i in ids}
        order: list[int] = []
        for ev in events:
            if first_goal[ev.agent] is None:
                first_goal[ev.agent] = ev.time
                order.append(ev.agent)
        a_rec = self.rec_a[:self.recorded]
        last_a = a_rec[-1] if len(a_rec) else np.full(self.n, np.nan)
        return {
            "backend": "ros",
            "scenario": str(self.scenario.path) if self.scenario.path is not None else None,
            "scenario_name": getattr(self.scenario, "name", None),
            "seed": sim.seed,
            "duration": self.duration,
            "control_period": self.period,
            "integration_step": self.integrator.step,
            "substeps": self.integrator.substeps,
            "steps": steps,
            "sim_time": steps * self.period,
            "wall_time": wall_time,
            "steps_per_second": steps / wall_time if wall_time > 0 else None,
            "ok": not violations and not self.stop_reason,
            "stop_reason": self.stop_reason or None,
            "goals_reached": len(events),
            "goal_times": [{"turn": e.turn, "time": e.time, "agent": e.agent, "point": e.point}
                           for e in events],
            "first_goal_times": {str(i): first_goal[i] for i in ids},
            "first_goal_order": order,
            "behaviours": {str(i): [sorted(e.services) for e in events if e.agent == i] for i in ids},
            "plans": {
                str(i): {part: [{"point": s.point, "services": sorted(s.services)}
                                for s in getattr(plans[i], part)]
                         for part in ("prefix", "suffix")}
                for i in ids if i in plans
            },
            "initial_edges": [[ids[a], ids[b]] for a, b in self.initial_edges],
            **mon.summary(),
            "hybrid_violations": [v.to_dict() for v in self.hybrid_violations],
            "a_hat_final": {str(i): float(a) for i, a in zip(ids, last_a)},
            "a_hat_max": float(np.nanmax(a_rec)) if np.isfinite(a_rec).any() else None,
            **extra,
        }

    def write(self, out_dir: str | Path, wall_time: float, plans: Mapping[int, Any],
              extra: Mapping[str, Any], trajectory: Mapping[str, np.ndarray] | None = None) -> dict[str, Any]:
        """Write events.jsonl, trajectory.npz and summary.json (via `rundir`); returns the summary.

        `trajectory`: `self.trajectory()` when the caller already has it."""
        summary = self.summary(wall_time, plans, extra)
        rundir.write_trajectory(out_dir, dict(self.trajectory() if trajectory is None else trajectory))
        rundir.write_events(out_dir, [e.to_json() for e in self.event_list()])
        rundir.write_summary(out_dir, summary)
        if self.scenario.path:
            rundir.write_scenario_copy(out_dir, self.scenario.path)
        return summary
