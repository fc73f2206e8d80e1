"""The simulator node's team bookkeeping without ROS: true state, what each agent senses, held-input
integration with the invariant monitor, the record of the run and its run directory.

Time: an integer number of ns (`t_ns`; every float time is ``ns / 1e9``, `sample_time.seconds`).
Exchange k (the step index) is sampled at t_k; its inputs are held for the T_k the caller passes
(`advance(..., hold_ns=)`: lockstep, the smallest of the agents' requests,
`ltl_coord_core.control.sample_time.team_hold`; T / 2^j, shorter than T only when an agent's rule
saw a pair near contact or an initial edge near d_con), so t_{k+1} = t_k + T_k and t_k = k T as
long as no hold is shortened. Without `hold_ns` (realtime mode) it holds T. The record rows
follow the exchanges (grown as needed); `trajectory()["time"]` holds every t_k. After
`stream_to(out_dir)` the record is a window of `RECORD_WINDOW` rows: older rows go to disk in
chunks (`rundir.TrajectorySpool`), so memory stays bounded however long the run; the newest
`RECORD_KEEP` rows stay in memory for late statuses. A streamed record stays under a size bound
(`stream_to(max_bytes=)`, default `record_plan.RECORD_MAX_BYTES`): past a window at full rate it
keeps every stride-th exchange and the exact per-window extremes (`ltl_coord_core.sim.record_plan`).

The one implementation of these for both backends: the simulator node drives it from messages,
the in-process reference run (`ltl_coord_core.sim.inprocess`) from a loop over the agents' `AgentCore`
objects. Sensing uses the pairwise distances in ascending agent order; the initial edges (for the
monitor) are where both ends have the other in their N0 (what each senses at t0). The agents'
quantities (u, mode, a_hat, kappa, plan index, goal distance) arrive in their answers and are
recorded per step.

`summary.json` keys (`ltl_coord_core.runformat.Summary`): format_version, backend, scenario,
scenario_name, seed, duration, control_period,
integration_step, substeps, steps, sim_time [s], wall_time [s], steps_per_second, ok,
stop_reason, goals_reached, goal_times (list of {turn, time, agent, point}), first_goal_times
(agent -> time or null), first_goal_order (agent ids in the order of their first goals),
behaviours (agent -> list of provided-service sets, one per goal event), plans (agent ->
{prefix, suffix: [{point, services}]}), initial_edges, min_clearance [m] (+ pair, time),
max_edge_ratio (+ edge, time), collisions, connectivity_breaks, non_finite, hybrid_violations
(lists of {kind, time, agents, value}), a_hat_final, a_hat_max, shrunk_steps (exchanges whose
hold the requests shortened below the aligned one), short_holds (exchanges held less than T, the
regrowth included), saturated_holds (held T / 2^J although an agent's rule wanted shorter: its
command said so), min_hold [s], kappa_divergence (+ _time) and active_overlap_steps
(`ltl_coord_core.sim.kappa_divergence`), record (how trajectory.npz was kept,
`record_plan.RecordPlan.to_json`), adaptation ({law, a_bar: agent -> bound or null}, the
scenario's `gains.adaptation` and `a_bar`), then the caller's extra keys.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ltl_coord_core.control.barrier import beta_col, beta_con
from ltl_coord_core.control.control_law import initial_neighbours
from ltl_coord_core.control.failsafe import FailsafeLaw
from ltl_coord_core.control.hybrid import GoalEvent, goal_distance
from ltl_coord_core.control.sample_time import HoldGrid, seconds
from ltl_coord_core.runformat import BACKENDS, FORMAT_VERSION
from ltl_coord_core.scenario import Scenario
from ltl_coord_core.sim import rundir
from ltl_coord_core.sim.dynamics import DynamicsParams
from ltl_coord_core.sim.integrator import Braked, HeldInputIntegrator
from ltl_coord_core.sim.kappa_divergence import DivergenceTracker
from ltl_coord_core.sim.monitors import InvariantMonitor, Violation
from ltl_coord_core.sim.record_plan import RECORD_MAX_BYTES, RecordPlan, plan_record

# [s] realtime: the longest two agents may both be active in the commands the simulator holds
HANDOVER_OVERLAP_MAX = 0.5
SENSED_CACHE_SIZE = 4096  # distinct team sensing patterns kept (a handful in a typical run)
RECORD_WINDOW = 16384  # record rows in memory when streaming to disk
RECORD_KEEP = 1024  # newest rows kept in memory at a flush (statuses and events may arrive late)
RECORD_START = 1024  # record rows allocated at construction, before `stream_to` or growth


class Sensed(NamedTuple):
    """What one agent senses at one step: parallel arrays in ascending agent order."""

    ids: tuple[int, ...]
    positions: np.ndarray  # (m, 3) [m]
    radii: np.ndarray  # (m,) [m]
    d_con: np.ndarray  # (m,) [m]
    velocities: np.ndarray  # (m, 3) [m/s]


class _SensedTable(NamedTuple):
    """What every row senses in one sensing pattern (mask (N, N): row i senses column j)."""

    rows: list[tuple[tuple[int, ...], np.ndarray, np.ndarray, np.ndarray]]  # (ids, rows, radii, d_con)
    gather: np.ndarray  # every row's sensed rows, concatenated
    spans: list[tuple[int, int]]  # row r's slice of `gather`

    @classmethod
    def of(cls, mask: np.ndarray, ids: list[int], radii: np.ndarray, d_con: np.ndarray) -> _SensedTable:
        rows = []
        for row in mask:
            sensed = np.flatnonzero(row)
            rows.append((tuple(ids[j] for j in sensed), sensed, radii[sensed], d_con[sensed]))
        bounds = np.cumsum([0] + [len(r[1]) for r in rows]).tolist()
        gather = np.concatenate([r[1] for r in rows]).astype(np.intp)
        return cls(rows, gather, list(itertools.pairwise(bounds)))


class TeamStepper:
    """State of the whole team at exchange `k` (time `t_ns`), advanced one hold at a time."""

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
        # regular steps of T in the run; the run ends at end_ns = steps T (holds never cross it)
        self.steps = math.floor(self.duration / self.period + 1e-9)
        self.integrator = HeldInputIntegrator(
            DynamicsParams.from_agents(agents), self.period, sim.integration_step
        )
        self.radii = np.array([a.radius for a in agents])
        self.d_con = np.array([a.d_con for a in agents])
        self._d_con2 = self.d_con * self.d_con
        self._d_con2_col = self._d_con2[:, None]
        self._not_self = ~np.eye(n, dtype=bool)
        # sensed-mask bytes -> per row (ids, rows, radii, d_con) of the agents that row senses
        # sensed-mask bytes -> what every row senses in that pattern (`_SensedTable`)
        self._sensed_cache: dict[bytes, _SensedTable] = {}
        self._sensed_table: _SensedTable | None = None  # the current step's
        self.state = np.zeros((2, n, 3))
        self.state[0] = np.array([a.initial_position for a in agents])
        self.pair_i, self.pair_j = np.triu_indices(n, 1)
        # selection matrix: (S x)_p = x_i - x_j for pair p = (i, j)
        self._pair_select = np.zeros((len(self.pair_i), n))
        self._pair_select[np.arange(len(self.pair_i)), self.pair_i] = 1.0
        self._pair_select[np.arange(len(self.pair_i)), self.pair_j] = -1.0
        self._dist2 = np.zeros((n, n))  # ||x_i - x_j||^2 [m^2], filled by _update_distances
        self._update_distances()
        x0 = self.state[0]
        n0_rows = []
        for r in range(n):
            seen = self._sensed_rows(r)[1]
            n0 = initial_neighbours(
                x0[r], self.d_con[r], [self.ids[j] for j in seen], x0[seen], self.d_con[seen]
            )
            n0_rows.append({self.row[j] for j in n0})
        self.initial_edges = [
            (r, c) for r in range(n) for c in range(r + 1, n) if c in n0_rows[r] and r in n0_rows[c]
        ]
        self.monitor = InvariantMonitor(self.ids, self.radii, self.d_con, self.initial_edges)
        self.monitor.observe(0.0, self.state)
        self.grid = HoldGrid.from_period(self.period)
        self.period_ns = self.grid.period_ns
        self.end_ns = self.steps * self.period_ns
        self.t_ns = 0  # t_k [ns]
        self._hold_s = self.period  # hold of the exchange being integrated [s]
        self._hold_substeps = self.integrator.substeps
        self.shrunk_steps = 0
        self.short_holds = 0
        self.saturated_holds = 0
        self.min_hold_ns = self.period_ns
        # the record starts small whatever the duration (a streamed run then holds one window); an
        # unstreamed one grows to steps + 1 rows at its first overflow (`_grow_records`)
        rows = min(self.steps + 1, RECORD_START)
        self.rec_x = np.full((rows, n, 3), np.nan)
        self.rec_v = np.full((rows, n, 3), np.nan)
        self.rec_u = np.full((rows, n, 3), np.nan)
        self.rec_a = np.full((rows, n), np.nan)
        self.rec_mode = np.zeros((rows, n), dtype=np.int8)
        self.rec_kappa = np.zeros((rows, n), dtype=np.int32)
        self.rec_s = np.zeros((rows, n), dtype=np.int32)
        self.rec_gd = np.full((rows, n), np.nan)
        self.rec_d2 = np.full((rows, len(self.pair_i)), np.nan)
        self.rec_t = np.zeros(rows, dtype=np.int64)  # t_k [ns]
        self.rec_fs = np.zeros((rows, n), dtype=np.int8)  # 1: the row braked over the hold from t_k
        self.k = 0
        self.recorded = 0
        self._base = 0  # exchange of record row 0 (> 0 once rows were streamed to disk)
        self._spool: rundir.TrajectorySpool | None = None
        self._keep = RECORD_KEEP  # newest window rows kept at a flush (`stream_to`)
        self._spilled_all = False  # write() moved every row of a streamed record to disk
        self._flushed = DivergenceTracker(n, self.period)  # over the rows already on disk
        self._flushed_a_max = -np.inf  # max a_hat of the rows already on disk
        self._plan: RecordPlan | None = None  # which exchanges a streamed record keeps
        self._next_window_ns = 0  # end of the current record window [ns] (0: no windows)
        self._window_extremes: list[tuple[int, float, float]] = []  # closed: (index, clearance, ratio)
        self._window_a: dict[int, float] = {}  # window index -> max |a_hat| of its spilled rows
        self._windows_written = 0
        self._event_where: dict[int, tuple[int, tuple[float, float, float]]] = {}  # turn -> (t_ns, x)
        self.events_emitted = 0  # events announced in the commands of steps < k
        self.events: dict[int, GoalEvent] = {}
        self.event_steps: dict[int, int] = {}  # turn -> exchange it was emitted at
        self.hybrid_violations: list[Violation] = []
        self.stop_reason = ""
        self.handover_steps = 0
        self.overlap_steps = 0  # realtime: samples with two active agents (a hand-over in flight)
        self.longest_overlap = 0.0  # [s] longest run of such samples
        self._overlap_since: float | None = None  # [s] start of the current run
        # failsafe (`advance(brakes=)`): holds braked per row, each row's x_hold while it brakes,
        # and the intervals [start s, duration s, distance travelled m, largest |x - x_hold| m]
        self.failsafe_steps = np.zeros(n, dtype=np.int64)
        self._x_hold: dict[int, tuple[float, float, float]] = {}
        self._brake_open: dict[int, list[float]] = {}
        self.failsafe_intervals: dict[int, list[list[float]]] = {r: [] for r in range(n)}
        self._record_state()

    # -- sensing -----------------------------------------------------------------------------

    def _update_distances(self) -> None:
        x = self.state[0]
        diff = self._pair_select @ x  # x_i - x_j for every pair i < j (M, 3) [m]
        self._pair_d2 = d2 = np.vecdot(diff, diff)  # ||x_i - x_j||^2 [m^2]
        full = self._dist2
        full[self.pair_i, self.pair_j] = d2
        full[self.pair_j, self.pair_i] = d2
        # agent i senses j iff ||x_i - x_j|| <= d_con,i (itself excluded)
        self._sensed_mask = (full <= self._d_con2_col) & self._not_self
        self._sensed_table = None

    def _table(self) -> _SensedTable:
        """What every row senses now: one lookup per step for the whole team (cached per pattern)."""
        table = self._sensed_table
        if table is None:
            key = self._sensed_mask.tobytes()
            table = self._sensed_cache.get(key)
            if table is None:
                if len(self._sensed_cache) >= SENSED_CACHE_SIZE:
                    self._sensed_cache.clear()
                table = self._sensed_cache[key] = _SensedTable.of(
                    self._sensed_mask, self.ids, self.radii, self.d_con
                )
            self._sensed_table = table
        return table

    def _sensed_rows(self, r: int) -> tuple[tuple[int, ...], np.ndarray, np.ndarray, np.ndarray]:
        return self._table().rows[r]

    def sensed(self, r: int) -> Sensed:
        """The agents row `r` senses now: ``||x_i - x_j|| <= d_con,i`` (itself excluded)."""
        ids, rows, radii, d_con = self._sensed_rows(r)
        return Sensed(ids, self.state[0][rows], radii, d_con, self.state[1][rows])

    def sensed_all(self) -> list[Sensed]:
        """`sensed(r)` of every row (the positions gathered with one index operation)."""
        table = self._table()
        positions = self.state[0][table.gather]
        velocities = self.state[1][table.gather]
        return [
            Sensed(ids, positions[a:b], radii, d_con, velocities[a:b])
            for (ids, _, radii, d_con), (a, b) in zip(table.rows, table.spans)
        ]

    @property
    def time(self) -> float:
        """t_k [s] (= k T while no hold was shortened)."""
        return self.t_ns / 1e9

    @property
    def finished(self) -> bool:
        return self.t_ns >= self.end_ns or bool(self.stop_reason)

    def last_controller_state_complete(self) -> bool:
        """Every agent's controller state (a_hat, from its command or status) is recorded for the
        last recorded exchange (its row is still in memory, streamed or not)."""
        return bool(np.isfinite(self.rec_a[self.recorded - 1 - self._base]).all())

    def step_time(self, step: int) -> float:
        """t of a recorded exchange still in memory [s]."""
        return int(self.rec_t[step - self._base]) / 1e9

    # -- recording ---------------------------------------------------------------------------

    _RECORDS = (
        "rec_x",
        "rec_v",
        "rec_u",
        "rec_a",
        "rec_mode",
        "rec_kappa",
        "rec_s",
        "rec_gd",
        "rec_d2",
        "rec_t",
        "rec_fs",
    )

    def _grow_records(self) -> None:
        """More record rows (shortened holds: more exchanges than duration / T)."""
        extra = max(64, len(self.rec_t) // 4, self.steps + 1 - len(self.rec_t))
        for name in self._RECORDS:
            arr = getattr(self, name)
            fill = np.nan if arr.dtype.kind == "f" else 0
            setattr(
                self, name, np.concatenate((arr, np.full((extra,) + arr.shape[1:], fill, dtype=arr.dtype)))
            )

    @property
    def streaming(self) -> bool:
        """Whether the record streams to disk (`stream_to`)."""
        return self._spool is not None

    def stream_to(
        self,
        out_dir: str | Path,
        window: int | None = None,
        keep: int | None = None,
        max_bytes: int | None = RECORD_MAX_BYTES,
    ) -> None:
        """Write the record to `out_dir` in chunks from now on (call before the first `advance`):
        `window` rows in memory (default `RECORD_WINDOW`), the newest `keep` of them kept at each
        flush (default `RECORD_KEEP`); trajectory.npz at most about `max_bytes` (None: no bound;
        `record_plan`)."""
        window = RECORD_WINDOW if window is None else window
        keep = RECORD_KEEP if keep is None else keep
        if self.k or self._spool is not None:
            raise RuntimeError("stream_to must be called once, before the first step")
        if not 0 < keep < window:
            raise ValueError(f"stream_to: keep must be in 1..window - 1, got keep {keep}, window {window}")
        row_bytes = sum(a.nbytes for a in self._rows(0, 1).values())
        self._plan = plan_record(self.steps, self.period_ns, row_bytes, max_bytes)
        if self._plan.decimated:
            self._next_window_ns = self._plan.window_ns
        self._spool = rundir.TrajectorySpool(out_dir)
        self._keep = keep
        for name in self._RECORDS:
            arr = getattr(self, name)
            window_arr = np.empty((window,) + arr.shape[1:], dtype=arr.dtype)
            window_arr[:1] = arr[:1]
            window_arr[1:] = np.nan if arr.dtype.kind == "f" else 0
            setattr(self, name, window_arr)

    def _flush(self) -> None:
        """Move all but the newest `keep` window rows (`stream_to`) to the spool."""
        assert self._spool is not None
        keep = self._keep
        count = len(self.rec_t) - keep
        self._spill(count)
        for name in self._RECORDS:
            arr = getattr(self, name)
            arr[:keep] = arr[count:]
            arr[keep:] = np.nan if arr.dtype.kind == "f" else 0
        self._base += count

    def _spill(self, count: int, last: bool = False) -> None:
        """Window rows [0, count) to the spool (those the record plan keeps; `last`: the run's
        final rows, the last one always kept), with the running summary figures."""
        assert self._spool is not None and self._plan is not None
        if count <= 0:
            if last and self._plan.decimated:
                self._write_windows(final=True)
            return
        rows = self._rows(0, count)
        plan = self._plan
        if plan.decimated:
            t_ns = self.rec_t[:count]
            keep = (t_ns < plan.full_until_ns) | (t_ns % plan.window_ns == 0)
            for step in self.event_steps.values():
                if 0 <= step - self._base < count:
                    keep[step - self._base] = True
            if last:
                keep[-1] = True
            self._note_window_a(t_ns, self.rec_a[:count])
            rows = {key: arr[keep] for key, arr in rows.items()}
        self._spool.append(rows)
        self._flushed.update(self.rec_kappa[:count], self.rec_mode[:count])
        a = self.rec_a[:count]
        if np.isfinite(a).any():
            self._flushed_a_max = max(self._flushed_a_max, float(np.nanmax(a)))
        if plan.decimated:
            self._write_windows(final=last)

    def _note_window_a(self, t_ns: np.ndarray, a_hat: np.ndarray) -> None:
        """The largest |a_hat| of spilled rows, per record window."""
        assert self._plan is not None
        index = t_ns // self._plan.window_ns
        with np.errstate(invalid="ignore"):
            row_max = np.max(np.where(np.isfinite(a_hat), np.abs(a_hat), -np.inf), axis=1)
        starts = np.flatnonzero(np.r_[True, index[1:] != index[:-1]])
        for w, m in zip(index[starts].tolist(), np.maximum.reduceat(row_max, starts).tolist()):
            self._window_a[w] = max(self._window_a.get(w, -math.inf), m)

    def _close_window(self) -> None:
        """The monitor's extremes of the record window ending now (`advance`, decimated records)."""
        assert self._plan is not None
        index = self._next_window_ns // self._plan.window_ns - 1
        clearance, ratio = self.monitor.take_window()
        self._window_extremes.append((index, clearance, ratio))
        self._next_window_ns += self._plan.window_ns

    def _write_windows(self, final: bool) -> None:
        """Append the windows whose rows are all on disk (all, at the end) to the spool."""
        assert self._spool is not None and self._plan is not None
        if final:
            self._close_window()
        done = max(self._window_a) if self._window_a and not final else math.inf
        ready = [w for w in self._window_extremes if w[0] < done]
        if not ready:
            return
        self._window_extremes = self._window_extremes[len(ready) :]
        a_max = [self._window_a.pop(w[0], -math.inf) for w in ready]
        self._spool.append(
            {
                "window_start": np.array([w[0] * self._plan.window_ns / 1e9 for w in ready]),
                "window_min_clearance": np.array([w[1] for w in ready]),
                "window_max_edge_ratio": np.array([w[2] for w in ready]),
                "window_max_abs_a_hat": np.array([a if a > -math.inf else math.nan for a in a_max]),
            }
        )
        self._windows_written += len(ready)

    def _record_state(self) -> None:
        k = self.k
        if k - self._base >= len(self.rec_t):
            if self._spool is not None:
                self._flush()
            else:
                self._grow_records()
        i = k - self._base
        self.rec_t[i] = self.t_ns
        self.rec_x[i] = self.state[0]
        self.rec_v[i] = self.state[1]
        self.rec_d2[i] = self._pair_d2
        self.recorded = k + 1

    def record_status(
        self, r: int, step: int, mode: int, a_hat: float, kappa: int, plan_index: int, goal_distance: float
    ) -> bool:
        """An agent's AgentStatus of `step` (False when the step is outside the record or already
        streamed to disk)."""
        if not self._base <= step < self.recorded:
            return False
        i = step - self._base
        self.rec_mode[i, r] = mode
        self.rec_a[i, r] = a_hat
        self.rec_kappa[i, r] = kappa
        self.rec_s[i, r] = plan_index
        self.rec_gd[i, r] = goal_distance
        return True

    def claim_problem(self, event: GoalEvent, step: int) -> str | None:
        """Why the physics contradicts `event` (emitted at `step`), or None: it must name a point
        of interest, come from the team member the turn order makes active, and that agent's true
        position at the step must be within its radius of the point (Definition 1:
        ||x_i(t_k) - c|| < r_i). A step outside the recorded window cannot be checked (None)."""
        c = self.scenario.points.get(event.point)
        if c is None:
            return f"names {event.point!r}, no point of interest of the scenario"
        r = self.row.get(event.agent)
        if r is None:
            return f"agent {event.agent} is not in the team"
        # Algorithm 1: kappa cycles through the priorities, so turn t is the agent of priority
        # (t mod N) + 1's, the one agent active then
        priority = event.turn % self.n + 1
        if self.scenario.agent(event.agent).priority != priority:
            return f"turn {event.turn} is the priority-{priority} agent's, not agent {event.agent}'s"
        if not self._base <= step < self.recorded:
            return None
        # the agent's own test (HybridState.goal_reached), on the state it was sent
        distance = goal_distance(self.rec_x[step - self._base, r], c)
        radius = self.scenario.agent(event.agent).radius
        if not distance < radius:
            return (
                f"agent {event.agent} was {distance:.3f} m from {event.point} at step {step} "
                f"(its radius {radius:g} m)"
            )
        return None

    def record_event(self, event: GoalEvent, step: int) -> bool:
        """A goal event from the event topic; kept once per turn, only for steps < the last one
        (a recorded exchange before the end time)."""
        if (
            event.turn in self.events
            or not self._base <= step < self.recorded
            or event.agent not in self.row
            or self.rec_t[step - self._base] >= self.end_ns
        ):
            return False
        self.events[event.turn] = event
        self.event_steps[event.turn] = step
        x = self.rec_x[step - self._base, self.row[event.agent]]
        self._event_where[event.turn] = (
            int(self.rec_t[step - self._base]),
            (float(x[0]), float(x[1]), float(x[2])),
        )
        return True

    # -- stepping ----------------------------------------------------------------------------

    # Over 60 lines, about half of it the docstring: the active-count rule, the input check and the
    # integration of one exchange, in the order they must run.
    def advance(
        self,
        u: np.ndarray,
        modes: np.ndarray,
        events: int,
        allow_handover: bool = False,
        hold_ns: int | None = None,
        saturated: bool = False,
        brakes: Mapping[int, FailsafeLaw] | None = None,
    ) -> str:
        """Hold `u` (N, 3) [N] over [t_k, t_{k+1}) and move to step k + 1.

        `brakes`: row -> the failsafe law that row's onboard controller applies over this hold
        instead of its `u` (`ltl_coord_core.control.failsafe`), on the current state at every RK4
        sub-step; x_hold is the row's position when it began to brake (kept while it brakes from
        hold to hold). The law's force at t_k is what the record shows as the row's u.

        `hold_ns` = T_k [ns]: a grid hold T / 2^j aligned at t_k (`sample_time.HoldGrid`; lockstep:
        `sample_time.team_hold` of the agents' requests); None (realtime mode): T. `saturated`: an
        agent's request of T / 2^J said its rule wanted shorter (counted in `saturated_holds`).
        `modes` (N,) are the modes the agents used at step k, `events` the number of goal events
        they emitted at step k. Returns the stop reason ('' while the run goes on).
        `allow_handover` (realtime mode): `modes` are those of the commands the simulator holds,
        which may be of different steps. No active agent is allowed (an event in flight: the
        emitter has moved on, the next agent has not received it yet), counted in
        `handover_steps`; two active agents are allowed for at most `HANDOVER_OVERLAP_MAX` [s] of
        consecutive samples (the next agent's first active command arrived before the emitter's
        first passive one: a command's propagation delay), counted in `overlap_steps`; longer, or
        three or more, stops the run.
        """
        k = self.k
        t = self.time
        self.rec_mode[k - self._base] = modes
        active = int(np.count_nonzero(modes))
        if allow_handover and active == 2:
            self.overlap_steps += 1
            self._overlap_since = t if self._overlap_since is None else self._overlap_since
            self.longest_overlap = max(self.longest_overlap, t - self._overlap_since + self.period)
        else:
            self._overlap_since = None
        if active == 0 and allow_handover:
            self.handover_steps += 1
        elif active != 1 and not (
            active == 2
            and allow_handover
            and self._overlap_since is not None
            and t - self._overlap_since < HANDOVER_OVERLAP_MAX
        ):
            who = tuple(self.ids[r] for r in range(self.n) if modes[r])
            self.hybrid_violations.append(Violation("active_count", t, who, float(active)))
            if active == 2 and allow_handover:
                self.stop_reason = (
                    f"agents {who[0]} and {who[1]} both active from t = {self._overlap_since:g} s "
                    f"to {t:g} s (a hand-over may overlap at most {HANDOVER_OVERLAP_MAX:g} s)"
                )
            else:
                self.stop_reason = f"{active} agents active at t = {t:g} s (exactly one expected)"
            return self.stop_reason
        braked = self._braked(brakes or {})
        if braked is not None:
            u = braked.apply(u, self.state)
        self.rec_u[k - self._base] = u
        # a NaN/inf anywhere makes the sum non-finite (cheaper than isfinite(u).all() for a handful)
        if not math.isfinite(float(np.add.reduce(u, axis=None))):
            bad = tuple(self.ids[r] for r in range(self.n) if not np.isfinite(u[r]).all())
            self.monitor.non_finite.append(Violation("non_finite", t, bad, float("nan")))
            self.stop_reason = f"non-finite control input at t = {t:g} s"
            return self.stop_reason
        integ = self.integrator
        hold_ns = self.period_ns if hold_ns is None else self._count_hold(hold_ns, saturated)
        hold = self._hold_s = hold_ns / 1e9  # T_k [s]
        self._hold_substeps = integ.substeps_for(hold)
        # the monitor sees every sub-step; the last one through the distances computed for sensing
        observer = self._observe_inner if self._hold_substeps > 1 else None
        x_before = self.state[0].copy() if braked is not None else None
        self.state = integ.advance(t, self.state, u, observer, hold, braked)
        self.events_emitted += events
        self.k = k + 1
        self.t_ns += hold_ns
        if braked is not None and x_before is not None:
            self._count_brakes(braked, x_before)
        self._update_distances()
        self._pair_dist = np.sqrt(self._pair_d2)  # [m]
        if self._next_window_ns and self.t_ns >= self._next_window_ns:
            self._close_window()
        self.monitor.observe_pairs(self.time, self.state, self._pair_dist)
        self._record_state()
        mon = self.monitor
        if not mon.ok:
            first = min(mon.collisions + mon.connectivity_breaks + mon.non_finite, key=lambda v: v.time)
            self.stop_reason = f"{first.kind.replace('_', ' ')} at t = {first.time:g} s"
        return self.stop_reason

    @property
    def braked_rows(self) -> list[int]:
        """The rows braking on their failsafe law over the last integrated hold."""
        return sorted(self._x_hold)

    def _braked(self, brakes: Mapping[int, FailsafeLaw]) -> Braked | None:
        """The `Braked` rows of this hold; a row that stopped braking forgets its x_hold."""
        for r in [r for r in self._x_hold if r not in brakes]:
            del self._x_hold[r]
            self._brake_open.pop(r, None)
        if not brakes:
            return None
        rows = tuple(sorted(brakes))
        x = self.state[0]
        for r in rows:
            if r not in self._x_hold:
                p = x[r].tolist()
                self._x_hold[r] = (p[0], p[1], p[2])
                interval = [self.time, 0.0, 0.0, 0.0]
                self._brake_open[r] = interval
                self.failsafe_intervals[r].append(interval)
        return Braked(
            rows,
            tuple(brakes[r].gravity for r in rows),
            tuple(brakes[r].k_v for r in rows),
            tuple(brakes[r].k_p for r in rows),
            tuple(self._x_hold[r] for r in rows),
        )

    def _count_brakes(self, braked: Braked, x_before: np.ndarray) -> None:
        """Count the hold just integrated (from step k - 1) in the braked rows' record and intervals."""
        i = self.k - 1 - self._base
        rows = list(braked.rows)
        self.rec_fs[i, rows] = 1
        self.failsafe_steps[rows] += 1
        x = self.state[0]
        for r, xh in zip(rows, braked.x_hold):
            interval = self._brake_open[r]
            interval[1] = self.time - interval[0]
            interval[2] += float(np.linalg.norm(x[r] - x_before[r]))
            interval[3] = max(interval[3], float(np.linalg.norm(x[r] - np.array(xh))))

    def _observe_inner(self, t: float, state: np.ndarray) -> None:
        """The monitor at the sub-steps before the last one of a hold."""
        if t < self.time + self._hold_s * (1.0 - 0.5 / self._hold_substeps):
            self.monitor.observe(t, state)

    def _count_hold(self, hold_ns: int, saturated: bool) -> int:
        """Check T_k [ns] is a grid hold aligned at t_k and count it in the hold statistics."""
        if hold_ns == self.period_ns and self.t_ns % hold_ns == 0:
            self.saturated_holds += saturated
            return hold_ns
        grid = self.grid
        j = grid.halvings_of(hold_ns)
        j_align = grid.aligned(self.t_ns)
        if grid.hold_ns(j) != hold_ns or j < j_align:
            raise ValueError(
                f"hold {hold_ns} ns from t = {self.t_ns} ns is not a grid hold T / 2^j aligned there"
            )
        self.short_holds += 1
        self.min_hold_ns = min(self.min_hold_ns, hold_ns)
        self.shrunk_steps += j > j_align
        self.saturated_holds += saturated
        return hold_ns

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
            if self.event_steps[turn] >= self.recorded:
                continue
            t_ns, x = self._event_where[turn]
            out.append(GoalEvent(e.turn, t_ns / 1e9, e.agent, e.point, e.services, e.plan_index, x))
        return out

    def _static(self) -> dict[str, np.ndarray]:
        """The trajectory arrays that are not per sample."""
        ids = self.ids
        return {
            "agent_ids": np.array(ids),
            "pairs": np.array(
                [(ids[a], ids[b]) for a, b in zip(self.pair_i, self.pair_j)], dtype=np.int64
            ).reshape(-1, 2),
            "initial_edges": np.array(
                [(ids[a], ids[b]) for a, b in self.initial_edges], dtype=np.int64
            ).reshape(-1, 2),
        }

    def _rows(self, a: int, b: int) -> dict[str, np.ndarray]:
        """The per-sample trajectory arrays of window rows [a, b)."""
        pi, pj = self.pair_i, self.pair_j
        d_con = self.d_con
        edges = self.initial_edges
        edge_i = np.array([e[0] for e in edges], dtype=np.intp)
        edge_j = np.array([e[1] for e in edges], dtype=np.intp)
        cols = [int(np.flatnonzero((pi == p) & (pj == q))[0]) for p, q in edges]
        gains = self.scenario.gains
        d2 = self.rec_d2[a:b]
        with np.errstate(invalid="ignore"):
            return {
                "time": self.rec_t[a:b] / 1e9,
                "x": self.rec_x[a:b],
                "v": self.rec_v[a:b],
                "u": self.rec_u[a:b],
                "a_hat": self.rec_a[a:b],
                "mode": self.rec_mode[a:b],
                "kappa": self.rec_kappa[a:b],
                "plan_index": self.rec_s[a:b],
                "goal_distance": self.rec_gd[a:b],
                "failsafe": self.rec_fs[a:b],
                "beta_col": beta_col(
                    d2, self.radii[pi] + self.radii[pj], np.minimum(d_con[pi], d_con[pj]), gains.beta_col_bar
                ),
                "beta_con": beta_con(
                    d2[:, cols], np.minimum(d_con[edge_i], d_con[edge_j]), gains.beta_con_bar
                ),
            }

    def trajectory(self) -> Mapping[str, np.ndarray]:
        """Every array of trajectory.npz (`rundir`): in memory, or, once a streamed run was written,
        read from its file on access."""
        if self._spool is not None:
            if not self._spilled_all:
                raise RuntimeError("a record streamed to disk is readable only after write()")
            return rundir.TrajectoryFile(self._spool.out_dir / rundir.TRAJECTORY_FILE)
        rows = self._rows(0, self.recorded)
        static = self._static()
        return {key: (rows[key] if key in rows else static[key]) for key in rundir.TRAJECTORY_KEYS}

    def summary(
        self, wall_time: float, plans: Mapping[int, Any], extra: Mapping[str, Any], *, backend: str
    ) -> dict[str, Any]:
        """summary.json (keys: module doc; `backend` one of `runformat.BACKENDS`) plus `extra`."""
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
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
        window = self.recorded - self._base
        a_rec = self.rec_a[:window]
        last_a = a_rec[-1] if len(a_rec) else np.full(self.n, np.nan)
        a_max = max([self._flushed_a_max] + ([float(np.nanmax(a_rec))] if np.isfinite(a_rec).any() else []))
        divergence = self._flushed.copy()
        if not self._spilled_all:
            divergence.update(self.rec_kappa[:window], self.rec_mode[:window])
        return {
            "format_version": FORMAT_VERSION,
            "backend": backend,
            "scenario": str(self.scenario.path) if self.scenario.path is not None else None,
            "scenario_name": getattr(self.scenario, "name", None),
            "seed": sim.seed,
            "duration": self.duration,
            "control_period": self.period,
            "integration_step": self.integrator.step,
            "substeps": self.integrator.substeps,
            "steps": steps,
            "sim_time": self.step_time(self.recorded - 1),
            "wall_time": wall_time,
            "steps_per_second": steps / wall_time if wall_time > 0 else None,
            "ok": not violations and not self.stop_reason,
            "stop_reason": self.stop_reason or None,
            "goals_reached": len(events),
            "goal_times": [
                {"turn": e.turn, "time": e.time, "agent": e.agent, "point": e.point} for e in events
            ],
            "first_goal_times": {str(i): first_goal[i] for i in ids},
            "first_goal_order": order,
            "behaviours": {str(i): [sorted(e.services) for e in events if e.agent == i] for i in ids},
            "plans": {
                str(i): {
                    part: [
                        {"point": s.point, "services": sorted(s.services)} for s in getattr(plans[i], part)
                    ]
                    for part in ("prefix", "suffix")
                }
                for i in ids
                if i in plans
            },
            "initial_edges": [[ids[a], ids[b]] for a, b in self.initial_edges],
            **mon.summary(),
            "hybrid_violations": [v.to_dict() for v in self.hybrid_violations],
            "a_hat_final": {str(i): float(a) for i, a in zip(ids, last_a)},
            "a_hat_max": a_max if math.isfinite(a_max) else None,
            "shrunk_steps": self.shrunk_steps,
            "short_holds": self.short_holds,
            "saturated_holds": self.saturated_holds,
            "min_hold": seconds(self.min_hold_ns),
            "failsafe_steps": {str(i): int(c) for i, c in zip(ids, self.failsafe_steps)},
            "failsafe_intervals": {
                str(ids[r]): [
                    {"start": a, "duration": d, "distance": s, "displacement": m} for a, d, s, m in spans
                ]
                for r, spans in self.failsafe_intervals.items()
                if spans
            },
            **divergence.summary(),
            "record": self._record_json(),
            "adaptation": {
                "law": self.scenario.gains.adaptation,
                "a_bar": {str(a.id): a.a_bar for a in self.scenario.agents},
            },
            **extra,
        }

    def _record_json(self) -> dict[str, object]:
        """summary.json's `record`: the plan and what was written (everything in memory, unstreamed)."""
        if self._plan is None or self._spool is None:
            plan = RecordPlan(None, 0, 1, self.period_ns, self.t_ns + self.period_ns)
            return plan.to_json(self.recorded, 0)
        return self._plan.to_json(self._spool.rows, self._windows_written)

    def write(
        self,
        out_dir: str | Path,
        wall_time: float,
        plans: Mapping[int, Any],
        extra: Mapping[str, Any],
        *,
        backend: str,
        trajectory: Mapping[str, np.ndarray] | None = None,
    ) -> dict[str, Any]:
        """Write events.jsonl, trajectory.npz and summary.json (via `rundir`); returns the summary.

        `trajectory`: `self.trajectory()` when the caller already has it."""
        if self._spool is not None:
            if Path(out_dir) != self._spool.out_dir:
                raise ValueError(
                    f"a record streamed to {self._spool.out_dir} is written there, not to {out_dir}"
                )
            if not self._spilled_all:
                self._spill(self.recorded - self._base, last=True)
                self._spilled_all = True
        summary = self.summary(wall_time, plans, extra, backend=backend)
        if self._spool is not None:
            self._spool.finish(self._static())
        else:
            rundir.write_trajectory(out_dir, dict(self.trajectory() if trajectory is None else trajectory))
        rundir.write_events(out_dir, [e.to_json() for e in self.event_list()])
        rundir.write_summary(out_dir, summary)
        if self.scenario.path:
            rundir.write_scenario_copy(out_dir, self.scenario.path)
        return summary
