"""Checks of a run that trust nothing they can recompute: summary.json's headline figures from the
trajectory and events, the kinematics step by step from eq. (1), the applied commands against the
agents' own recorded outputs (those with the team's tag, when the run directory holds its
team.key), and what the run refused.

Like `ltl_coord_cli.outputs.checker` this uses no control or simulator code: only the arrays, the
scenario's constants and the paper's equations restated here.
"""

from __future__ import annotations

import math
import struct
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ltl_coord_cli.outputs.check_result import CheckResult
from ltl_coord_cli.outputs.run_files import RunFiles
from ltl_coord_core.auth import tags
from ltl_coord_core.auth.keyfile import TEAM_KEY_FILE, KeyFileError, read_key_file
from ltl_coord_core.auth.tags import MessageAuth

# relative and absolute slack of a recomputed figure against summary.json (float64 round trips)
REL_TOL = 1e-9
ABS_TOL = 1e-9
# eq. (1) bounds hold along the continuous trajectory; between two samples ||x|| ||v|| is taken as
# at most this factor times its larger end value (holds are short against the motion's time scale)
INTERIOR_FACTOR = 1.5
# [1] relative slack of a braked row's applied force against the failsafe law recomputed here
FAILSAFE_TOL = 1e-9


def _close(a: float, b: float, scale: float = 1.0) -> bool:
    return abs(a - b) <= ABS_TOL * scale + REL_TOL * max(abs(a), abs(b))


def full_rate_until(run: RunFiles) -> float:
    """Time [s] before which the record holds every exchange (inf: a record kept whole)."""
    record = run.summary["record"]
    until = record["full_rate_until"]
    return float(until) if record["decimated"] and until is not None else math.inf


def consecutive_pairs(run: RunFiles) -> np.ndarray:
    """(K,) bool: rows k, k + 1 are consecutive exchanges (both before `full_rate_until`)."""
    t = np.asarray(run.trajectory["time"], dtype=float)
    return np.asarray(t[1:] < full_rate_until(run))


def _window_mismatches(run: RunFiles, clearance: np.ndarray | None, ratio: np.ndarray | None) -> list[str]:
    """A decimated record's per-window extremes against the summary and the kept rows: the
    summary's figures are the windows' extremes; no kept row is beyond its window's extreme; a
    window wholly at full rate, when the monitor saw exactly the samples, equals its rows'."""
    traj = run.trajectory
    s = run.summary
    if "window_start" not in traj:
        return ["summary.json says the record is decimated, but trajectory.npz has no window arrays"]
    t = np.asarray(traj["time"], dtype=float)
    start = np.asarray(traj["window_start"], dtype=float)
    width = float(s["record"]["window"])
    out: list[str] = []
    if len(start) != s["record"]["windows"]:
        out.append(f"record.windows = {s['record']['windows']!r}, trajectory.npz has {len(start)} windows")
    if len(start) == 0 or not np.allclose(start, np.arange(len(start)) * width, rtol=0, atol=1e-9):
        return out + ["the window starts are not the consecutive multiples of record.window"]
    index = np.minimum(np.floor(t / width + 1e-9).astype(np.int64), len(start) - 1)
    exact = s["substeps"] == 1
    full = full_rate_until(run)
    # windows wholly before full_rate_until: every exchange of theirs is a row
    whole = (start + width) <= full + 1e-9
    a_hat = traj.get("a_hat")
    series = [
        ("min_clearance", "window_min_clearance", clearance, np.minimum, np.nanmin, "m"),
        ("max_edge_ratio", "window_max_edge_ratio", ratio, np.maximum, np.nanmax, ""),
        (
            "a_hat_max",
            "window_max_abs_a_hat",
            None if a_hat is None else np.abs(np.asarray(a_hat, dtype=float)),
            np.maximum,
            np.nanmax,
            "",
        ),
    ]
    for summary_key, key, per_row, better, pick, unit in series:
        claimed_windows = np.asarray(traj[key], dtype=float)
        if per_row is None or not np.isfinite(claimed_windows).any():
            continue
        overall = float(pick(claimed_windows))
        claimed = {"min_clearance": s["min_clearance"], "max_edge_ratio": s["max_edge_ratio"]}.get(
            summary_key, s["a_hat_max"]
        )
        if claimed is None or not _close(float(claimed), overall):
            out.append(f"{summary_key} = {claimed!r}, but the record's windows give {overall:.9g}")
        with np.errstate(invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a row with no finite value: skipped
            row_value = pick(per_row, axis=1) if per_row.ndim == 2 else per_row
        rows_per_window = np.full(len(start), np.inf if pick is np.nanmin else -np.inf)
        finite = np.isfinite(row_value)
        better.at(rows_per_window, index[finite], row_value[finite])
        seen = np.isfinite(rows_per_window)
        sign = 1.0 if pick is np.nanmin else -1.0
        tol = ABS_TOL + REL_TOL * np.abs(rows_per_window[seen])
        beyond = np.flatnonzero(sign * (claimed_windows[seen] - rows_per_window[seen]) > tol)
        if beyond.size:
            w = int(np.flatnonzero(seen)[beyond[0]])
            out.append(
                f"{key}[{w}] (t = {start[w]:g} s) = {claimed_windows[w]:.9g}{unit}, but a recorded "
                f"sample of that window gives {rows_per_window[w]:.9g}{unit} ({beyond.size} windows)"
            )
        if exact or key == "window_max_abs_a_hat":
            check = whole & seen
            differ = np.flatnonzero(
                check & ~np.isclose(claimed_windows, rows_per_window, rtol=REL_TOL, atol=ABS_TOL)
            )
            if differ.size:
                w = int(differ[0])
                out.append(
                    f"{key}[{w}] (t = {start[w]:g} s) = {claimed_windows[w]:.9g}{unit}, but its "
                    f"samples (all recorded) give {rows_per_window[w]:.9g}{unit} ({differ.size} windows)"
                )
    return out


def _pair_distances(run: RunFiles) -> tuple[list[tuple[int, int]], np.ndarray]:
    x = np.asarray(run.trajectory["x"], dtype=float)
    n = len(run.agents)
    pairs = [(a, b) for a in range(n) for b in range(a + 1, n)]
    if not pairs:
        return pairs, np.zeros((len(x), 0))
    return pairs, np.stack([np.linalg.norm(x[:, a] - x[:, b], axis=1) for a, b in pairs], axis=1)


def _figure_mismatches(run: RunFiles) -> list[str]:
    s = run.summary
    t = np.asarray(run.trajectory["time"], dtype=float)
    ids = [a.id for a in run.agents]
    out: list[str] = []

    def compare(key: str, recomputed: float | int | None, claimed: object, how: str) -> None:
        if recomputed is None or claimed is None:
            if recomputed is not claimed and not (recomputed is None and claimed is None):
                out.append(f"{key} = {claimed!r}, but {how} gives {recomputed!r}")
            return
        if isinstance(recomputed, int) and not isinstance(recomputed, bool):
            if claimed != recomputed:
                out.append(f"{key} = {claimed!r}, but {how} gives {recomputed}")
        elif not isinstance(claimed, (int, float)) or not _close(float(claimed), float(recomputed)):
            out.append(f"{key} = {claimed!r}, but {how} gives {recomputed:.9g}")

    decimated = bool(s["record"]["decimated"])
    compare("record.rows", len(t), s["record"]["rows"], "trajectory.npz")
    if decimated:
        if s["steps"] < len(t) - 1:
            out.append(f"steps = {s['steps']!r}, fewer than the {len(t)} recorded samples")
    else:
        compare("steps", len(t) - 1, s["steps"], f"{len(t)} recorded samples")
    compare("sim_time", float(t[-1]), s["sim_time"], "the last recorded time")
    if s["sim_time"] > s["duration"] * (1 + REL_TOL) + ABS_TOL:
        out.append(f"sim_time {s['sim_time']!r} s exceeds duration {s['duration']!r} s")
    compare("goals_reached", len(run.events), s["goals_reached"], "events.jsonl")
    recorded_goals = [
        (g.get("turn"), g.get("agent"), g.get("point")) if isinstance(g, dict) else g for g in s["goal_times"]
    ]
    if recorded_goals != [(e["turn"], e["agent"], e["point"]) for e in run.events]:
        out.append("goal_times differ from events.jsonl (turn, agent, point)")
    else:
        for g, e in zip(s["goal_times"], run.events):
            if not isinstance(g.get("time"), (int, float)) or not _close(float(g["time"]), e["time"]):
                out.append(f"goal_times turn {e['turn']}: time {g.get('time')!r}, events.jsonl {e['time']!r}")
    first: dict[str, float | None] = {str(i): None for i in ids}
    order: list[int] = []
    for e in run.events:
        if first.get(str(e["agent"]), 0.0) is None:
            first[str(e["agent"])] = e["time"]
            order.append(e["agent"])
    if s["first_goal_order"] != order:
        out.append(f"first_goal_order = {s['first_goal_order']!r}, events.jsonl gives {order}")
    for agent, when in first.items():
        claimed = s["first_goal_times"].get(agent)
        compare(f"first_goal_times[{agent}]", when, claimed, "events.jsonl")

    # clearance ||x_i - x_j|| - (r_i + r_j) [m] and initial-edge ratio ||x_i - x_j|| / d_con [1]
    pairs, dist = _pair_distances(run)
    radii = np.array([a.radius for a in run.agents])
    d_con = np.array([a.d_con for a in run.agents])
    # the monitor saw exactly the recorded samples
    sampled_only = s["substeps"] == 1 and not decimated
    clearance = ratio = None
    if pairs:
        clearance = dist - np.array([radii[a] + radii[b] for a, b in pairs])
        low = float(np.nanmin(clearance))
        claimed = s["min_clearance"]
        if (
            claimed is None
            or claimed > low + ABS_TOL + REL_TOL * abs(low)
            or (sampled_only and not _close(claimed, low))
        ):
            out.append(f"min_clearance = {claimed!r} m, but the recorded positions give {low:.9g} m")
        overlaps = int(np.count_nonzero(clearance < 0))
        if overlaps and not s["collisions"]:
            out.append(f"collisions is empty, but the recorded positions overlap at {overlaps} samples")
        if sampled_only and not overlaps and s["collisions"]:
            out.append(f"{len(s['collisions'])} collisions claimed, but no recorded sample overlaps")
    x0 = np.asarray(run.trajectory["x"][0], dtype=float)
    edges = [(a, b) for a, b in pairs if np.linalg.norm(x0[a] - x0[b]) < min(d_con[a], d_con[b])]
    claimed_edges = sorted(sorted(e) for e in s["initial_edges"] if isinstance(e, list))
    if claimed_edges != sorted(sorted((ids[a], ids[b])) for a, b in edges):
        out.append(
            f"initial_edges = {s['initial_edges']!r}, but x(0) gives {[[ids[a], ids[b]] for a, b in edges]}"
        )
    if edges:
        cols = [pairs.index(e) for e in edges]
        ratio = dist[:, cols] / np.array([min(d_con[a], d_con[b]) for a, b in edges])
        high = float(np.nanmax(ratio))
        claimed = s["max_edge_ratio"]
        if (
            claimed is None
            or claimed < high - ABS_TOL - REL_TOL * high
            or (sampled_only and not _close(claimed, high))
        ):
            out.append(f"max_edge_ratio = {claimed!r}, but the recorded positions give {high:.9g}")
        broken = int(np.count_nonzero(ratio >= 1.0))
        if broken and not s["connectivity_breaks"]:
            out.append(f"connectivity_breaks is empty, but initial edges are broken at {broken} samples")

    # holds T_k = t_{k+1} - t_k [s]: shorter than T are counted in short_holds, the least in min_hold
    holds = np.diff(t)[consecutive_pairs(run)]
    period = run.control_period
    short = holds < period * (1 - 1e-6)
    if decimated:  # the holds of the decimated part are not in the record: at least those seen
        if s["short_holds"] < int(np.count_nonzero(short)):
            out.append(f"short_holds = {s['short_holds']!r}, the recorded times show {int(short.sum())}")
        out.extend(_decimated_times(run, t))
        out.extend(_window_mismatches(run, clearance, ratio))
    else:
        compare("short_holds", int(np.count_nonzero(short)), s["short_holds"], "the recorded times")
        compare(
            "min_hold",
            float(holds[short].min()) if short.any() else period,
            s["min_hold"],
            "the recorded times",
        )
    if np.any(holds > period * (1 + 1e-6)):
        out.append(f"a recorded hold exceeds control_period {period:g} s: {float(holds.max()):.9g} s")

    a_hat = run.trajectory.get("a_hat")
    if a_hat is not None and not decimated:
        a_hat = np.asarray(a_hat, dtype=float)
        finite = np.isfinite(a_hat)
        compare(
            "a_hat_max",
            float(np.max(a_hat[finite])) if finite.any() else None,
            s["a_hat_max"],
            "the recorded a_hat",
        )
    if a_hat is not None:
        a_hat = np.asarray(a_hat, dtype=float)
        for col, aid in enumerate(ids):
            last = float(a_hat[-1, col])
            compare(
                f"a_hat_final[{aid}]",
                last if math.isfinite(last) else None,
                s["a_hat_final"].get(str(aid)),
                "the last recorded a_hat",
            )

    # the projection law keeps every estimate within its agent's bound (the scenario's a_bar)
    for col, aid in enumerate(ids):
        bar = s["adaptation"]["a_bar"].get(str(aid))
        if bar is not None and a_hat is not None:
            high = float(np.nanmax(np.abs(a_hat[:, col]), initial=-np.inf))
            if high > bar:
                out.append(f"agent {aid}: a recorded a_hat {high:.9g} exceeds its bound a_bar = {bar:g}")
    violations = (
        len(s["collisions"])
        + len(s["connectivity_breaks"])
        + len(s["non_finite"])
        + len(s["hybrid_violations"])
    )
    if s["ok"] and (violations or s["stop_reason"]):
        out.append(
            f"ok is true, but the summary lists {violations} violations"
            + (f" and stop_reason {s['stop_reason']!r}" if s["stop_reason"] else "")
        )
    return out


def _decimated_times(run: RunFiles, t: np.ndarray) -> list[str]:
    """Past full_rate_until a decimated record keeps the multiples of the window, the goal
    events' exchanges and the last one, nothing else, and none of the multiples is missing."""
    width = float(run.summary["record"]["window"])
    full = full_rate_until(run)
    late = t[t >= full]
    if not len(late):
        return []
    grid = np.isclose(late / width, np.round(late / width), rtol=0, atol=1e-6)
    events = np.array([e["time"] for e in run.events], dtype=float)
    at_event = np.isin(np.round(late * 1e9), np.round(events * 1e9))
    allowed = grid | at_event
    allowed[-1] = True
    out = []
    if not allowed.all():
        bad = late[~allowed]
        out.append(f"decimated record holds a sample at t = {bad[0]:.9g} s off its window grid ({bad.size})")
    first = math.ceil(full / width - 1e-9)
    expected = np.arange(first, math.floor(late[-1] / width + 1e-9) + 1) * width
    missing = ~np.isin(np.round(expected * 1e9), np.round(late[grid] * 1e9))
    if missing.any():
        out.append(
            f"decimated record lacks the window sample at t = {expected[missing][0]:.9g} s ({missing.sum()})"
        )
    return out


def check_summary_figures(run: RunFiles) -> CheckResult:
    mismatches = _figure_mismatches(run)
    return CheckResult(
        "summary matches the record",
        not mismatches,
        "steps, times, goals, clearance, edges, holds and a_hat recomputed"
        if not mismatches
        else f"{len(mismatches)} figures differ from the record",
        tuple(mismatches),
    )


def kinematic_residuals(run: RunFiles) -> tuple[list[str], int, int]:
    """(violations, steps checked, braked holds) of eq. (1) between consecutive samples k, k+1
    (hold h):

    Only consecutive exchanges (a decimated record's full-rate part) are pairs, and only holds of
    a held input: on a braked hold (trajectory key `failsafe`) the onboard failsafe law acts on
    the state at every sub-step, so the input is not u_k over the hold (`check_commands` checks
    that law against the recorded state; here such holds are counted, not checked).
    velocity: ||B_i (v_{k+1} - v_k) / h - (u_k - g_i)|| <= max ||f_i|| over the hold, with
    ||f_i|| = alpha_i ||x_i|| |sin(.)| ||v_i|| <= alpha_i ||x_i|| ||v_i|| (the uncertainty model);
    position: ||x_{k+1} - x_k - h v_k|| <= h^2 / 2 max ||dv/dt||, with
    ||dv/dt|| <= ||B_i^-1|| (||u_k - g_i|| + max ||f_i||) (Taylor with integral remainder).
    """
    traj = run.trajectory
    if "v" not in traj or "u" not in traj or not run.dynamics:
        return ["trajectory.npz lacks the 'v' or 'u' array (no kinematics to check)"], 0, 0
    t = np.asarray(traj["time"], dtype=float)
    x = np.asarray(traj["x"], dtype=float)
    v = np.asarray(traj["v"], dtype=float)
    u = np.asarray(traj["u"], dtype=float)
    h = np.diff(t)[:, None]  # [s]
    out: list[str] = []
    if len(t) < 2:
        return out, 0, 0
    u_k = u[:-1]
    apart = ~consecutive_pairs(run)[:, None]  # not one hold apart: not checked
    braked = np.zeros(u_k.shape[:2], dtype=bool)
    if "failsafe" in traj:
        braked = np.asarray(traj["failsafe"])[:-1] != 0
        braked &= ~apart
        apart = apart | braked
    missing = ~np.isfinite(u_k).all(axis=2) & ~apart
    if missing.any():
        k, c = map(int, np.argwhere(missing)[0])
        out.append(
            f"agent {run.agents[c].id}: no finite input recorded for the hold at t = {t[k]:.4f} s "
            f"({int(missing.sum())} holds)"
        )
    inertia = np.array([d.inertia for d in run.dynamics])  # (N, 3, 3) [kg]
    gravity = np.array([d.gravity for d in run.dynamics])  # (N, 3) [N]
    alpha = np.array([d.alpha for d in run.dynamics])  # (N,) [1/s]
    inv_norm = np.array([np.linalg.norm(np.linalg.inv(b), 2) for b in inertia])  # ||B^-1|| [1/kg]
    xv = np.linalg.norm(x, axis=2) * np.linalg.norm(v, axis=2)  # ||x_i|| ||v_i|| (K+1, N)
    # max ||f_i|| over the hold [N] (eq. (1)'s uncertainty bound, `INTERIOR_FACTOR` for the interior)
    f_max = alpha * INTERIOR_FACTOR * np.maximum(xv[:-1], xv[1:])
    drive = u_k - gravity  # u_k - g_i [N]
    scale = np.linalg.norm(drive, axis=2) + f_max + 1.0
    with np.errstate(invalid="ignore"):
        # eq. (1): B_i dv_i/dt = u_i - f_i - g_i, averaged over the hold
        residual_v = np.linalg.norm(
            np.einsum("nij,knj->kni", inertia, v[1:] - v[:-1]) / h[:, :, None] - drive, axis=2
        )
        bad_v = (residual_v > f_max + 1e-6 * scale) & ~missing & ~apart
        accel = inv_norm * (np.linalg.norm(drive, axis=2) + f_max)  # [m/s^2]
        residual_x = np.linalg.norm(x[1:] - x[:-1] - h[:, :, None] * v[:-1], axis=2)
        bound_x = 0.5 * h * h * accel
        bad_x = (residual_x > bound_x + 1e-9 * (1.0 + np.linalg.norm(x[1:], axis=2))) & ~missing & ~apart
    for name, bad, resid, bound, unit in (
        ("velocity", bad_v, residual_v, f_max, "N"),
        ("position", bad_x, residual_x, bound_x, "m"),
    ):
        if bad.any():
            k, c = map(int, np.argwhere(bad)[0])
            out.append(
                f"agent {run.agents[c].id}: {name} from t = {t[k]:.4f} s to {t[k + 1]:.4f} s does not "
                f"follow eq. (1): residual {resid[k, c]:.6g} {unit} > bound {bound[k, c]:.6g} {unit} "
                f"({int(bad.sum())} steps)"
            )
    return out, int((~missing & ~apart).sum()), int(braked.sum())


def check_kinematics(run: RunFiles) -> CheckResult:
    violations, checked, braked = kinematic_residuals(run)
    return CheckResult(
        "kinematics follow eq. (1)",
        not violations,
        f"{checked} agent-steps: positions from velocities, velocities from inputs"
        + (f" ({braked} braked on the failsafe law: see applied commands)" if braked else ""),
        tuple(violations),
    )


RECORDING_FILE = "run.mcap"


class RecordedCommand(NamedTuple):
    """What the checker reads of one ControlInput in the bag."""

    time_ns: int  # t of the observation it answers [ns]
    force: tuple[float, float, float]  # u_i [N]
    law: tuple[tuple[float, float, float], float, float]  # failsafe (g_hat [N], K_v [N*s/m], K_p [N/m])
    brake: bool  # the command asks for its failsafe law at once


def recorded_commands(path: Path, auth: MessageAuth | None = None) -> dict[int, dict[int, RecordedCommand]]:
    """agent id -> step -> `RecordedCommand` of every ControlInput on `/agent_<id>/control` in the
    bag; with `auth`, only those carrying the team's tag (the bag also holds what outsiders sent)."""
    from mcap.reader import make_reader

    from ltl_coord_ros.cdr_wire import decode_control_input_flat

    out: dict[int, dict[int, RecordedCommand]] = {}
    logged: dict[tuple[int, int], int] = {}  # (agent, step) -> log time of the copy kept
    with open(path, "rb") as stream:
        # in file order (sorting half a million messages by log time was most of a long run's
        # check); of two copies of one agent's step the later logged one is kept, as before
        for _schema, channel, message in make_reader(stream).iter_messages(log_time_order=False):
            parts = channel.topic.strip("/").split("/")
            if len(parts) != 2 or parts[1] != "control" or not parts[0].startswith("agent_"):
                continue
            if auth is not None and auth.check(tags.CONTROL, message.data) is not None:
                continue
            m = decode_control_input_flat(message.data)
            key = (int(m.agent_id), int(m.step))
            if logged.get(key, -1) > message.log_time:
                continue
            logged[key] = message.log_time
            out.setdefault(key[0], {})[key[1]] = RecordedCommand(
                int(m.sec) * 1_000_000_000 + int(m.nanosec),
                (m.force_x, m.force_y, m.force_z),
                (
                    (m.failsafe_gravity_x, m.failsafe_gravity_y, m.failsafe_gravity_z),
                    m.failsafe_kv,
                    m.failsafe_kp,
                ),
                bool(m.brake),
            )
    return out


def failsafe_force(
    law: tuple[tuple[float, float, float], float, float], x_hold: np.ndarray, x: np.ndarray, v: np.ndarray
) -> np.ndarray:
    """The onboard failsafe law restated: u_fs = g_hat - K_v v - K_p (x - x_hold) [N]."""
    g, k_v, k_p = law
    return np.array(g) - k_v * v - k_p * (x - x_hold)


def _law_matches(applied: np.ndarray, expected: np.ndarray) -> bool:
    scale = max(1.0, float(np.abs(expected).max()))
    return bool(np.all(np.abs(applied - expected) <= FAILSAFE_TOL * scale))


class _AgentCommands:
    """One agent's recorded commands in step order, and what the simulator may apply at step k
    (module doc of `check_commands`): a pointer `lo` to the oldest command it may still hold (the
    held command's step never decreases), moved forward only."""

    def __init__(self, mine: Mapping[int, RecordedCommand], realtime: bool, max_age_ns: int) -> None:
        self.steps = sorted(mine)
        self.cmds = [mine[s] for s in self.steps]
        self.by_step = dict(mine)
        self.realtime = realtime
        self.max_age_ns = max_age_ns
        self.lo = 0  # index into steps: the oldest command the simulator may hold from now on
        self.hi = 0  # index into steps: the first command of a step > k
        self.fresh = 0  # index into steps: the first command not expired at the last t_k asked
        self.matched = False  # some applied input was one of these commands (`lo` is one received)

    def advance_to(self, k: int) -> None:
        while self.hi < len(self.steps) and self.steps[self.hi] <= k:
            self.hi += 1

    def expired(self, i: int, t_ns: int) -> bool:
        return t_ns - self.cmds[i].time_ns > self.max_age_ns

    def force_of(self, k: int, t_ns: int, applied: tuple[float, float, float]) -> str | None:
        """Why `applied` is not a force the simulator may apply at step k (None: it may)."""
        if not self.realtime:
            c = self.by_step.get(k)
            if c is None or c.force == applied:
                return None
            return "is not the command the agent published for it"
        if self.hi == 0:  # no command yet: the simulator applies zero
            return None if applied == (0.0, 0.0, 0.0) else "comes before any command of the agent"
        # before the first command it received (none may have arrived yet) the simulator also
        # holds zero: `matched` says one was applied, so `lo` is a command it did receive
        # the newest candidates: from `lo` on, within held_age_max; the oldest that matches
        # becomes `lo` (older ones may not be applied any more)
        # the first command not expired at t_k (expiry only grows with t_k: moved forward only)
        while self.fresh < self.hi and self.expired(self.fresh, t_ns):
            self.fresh += 1
        for i in range(max(self.lo, self.fresh), self.hi):
            if self.cmds[i].force == applied and not self.cmds[i].brake:
                self.lo = i
                self.matched = True
                return None
        # the former rule (or a command that carries no law): zero force once the held one expired
        if applied == (0.0, 0.0, 0.0) and (not self.matched or self.expired(self.lo, t_ns)):
            return None
        return "is not a command the agent published within held_age_max"

    def law_of(
        self, k: int, t_ns: int, applied: np.ndarray, x_hold: np.ndarray, x: np.ndarray, v: np.ndarray
    ) -> str | None:
        """Why `applied` is not the failsafe law of a command the simulator may brake on at step k:
        held past held_age_max, or asking to brake (None: it is)."""
        if not self.realtime:
            c = self.by_step.get(k)
            if c is None:
                return None
            if not c.brake:
                return "braked although its command does not ask to"
            ok = _law_matches(applied, failsafe_force(c.law, x_hold, x, v))
            return None if ok else "is not the failsafe law of its command at the recorded state"
        early = False
        for i in range(self.lo, self.hi):
            c = self.cmds[i]
            if not _law_matches(applied, failsafe_force(c.law, x_hold, x, v)):
                continue
            if c.brake or self.expired(i, t_ns):
                self.lo = i
                self.matched = True
                return None
            early = True
        if early:
            return "braked on the law of a command still within held_age_max (too early)"
        return "is not the failsafe law of a command it may hold, at the recorded state"


def check_commands(run: RunFiles) -> CheckResult:
    """Every applied input u_k (trajectory 'u') is what the simulator may apply from the commands
    its agent published (run.mcap): lockstep, the command of step k (or, on a row the trajectory
    flags as braked, the failsafe law of a command asking to brake); realtime, a command of a step
    <= k that answers an observation within held_age_max of t_k, never older than one applied
    before it (the held command's step never decreases), or, flagged as braked, the failsafe law
    of a command held past held_age_max (or asking to brake) at the recorded state with x_hold =
    the position at the first braked step, or zero force once the held command expired (the former
    rule). One pass over the run (each agent's commands walked once): linear in its length."""
    from mcap.exceptions import McapError

    from ltl_coord_ros.cdr_wire import WireError

    path = run.run_dir / RECORDING_FILE
    if not path.is_file():
        return CheckResult(
            "applied commands are the agents'",
            True,
            f"not checked: no {RECORDING_FILE} (run without --record)",
        )
    key_path = run.run_dir / TEAM_KEY_FILE
    try:
        auth = MessageAuth(read_key_file(key_path)) if key_path.exists() else None
    except KeyFileError as exc:
        return CheckResult("applied commands are the agents'", False, "team key unreadable", (str(exc),))
    try:
        commands = recorded_commands(path, auth)
    except (McapError, WireError, struct.error, ValueError, OSError, EOFError) as exc:
        return CheckResult(
            "applied commands are the agents'",
            False,
            f"{path}: unreadable",
            (f"{path}: cannot read its commands ({type(exc).__name__}: {exc})",),
        )
    traj = run.trajectory
    # row k is step k while the record holds every exchange (a decimated record's first part)
    rows = int(np.count_nonzero(np.asarray(traj["time"], dtype=float) < full_rate_until(run))) + 1
    u = np.asarray(traj["u"], dtype=float)[:rows]
    x = np.asarray(traj["x"], dtype=float)[:rows]
    v = np.asarray(traj["v"], dtype=float)[:rows] if "v" in traj else np.zeros_like(x)
    braked = (
        np.asarray(traj["failsafe"])[:rows] if "failsafe" in traj else np.zeros(u.shape[:2], dtype=np.int8)
    )
    t_ns = np.rint(np.asarray(traj["time"], dtype=float)[:rows] * 1e9).astype(np.int64).tolist()
    realtime = run.summary.get("mode") == "realtime"
    age = run.summary.get("held_age_max")
    max_age_ns = round(float(age) * 1e9) if realtime and isinstance(age, (int, float)) else 2**62
    forged = compared = braked_steps = 0
    first = ""
    for c, agent in enumerate(run.agents):
        walk = _AgentCommands(commands.get(agent.id, {}), realtime, max_age_ns)
        u_c = u[:, c].tolist()
        x_hold = x[0, c]
        for k in range(len(u) - 1):
            walk.advance_to(k)
            applied = u_c[k]
            if not all(map(math.isfinite, applied)):
                continue
            if not realtime and k not in walk.by_step:
                continue
            compared += 1
            if braked[k, c]:
                braked_steps += 1
                if k == 0 or not braked[k - 1, c]:
                    x_hold = x[k, c]
                why = walk.law_of(k, t_ns[k], u[k, c], x_hold, x[k, c], v[k, c])
            else:
                why = walk.force_of(k, t_ns[k], (applied[0], applied[1], applied[2]))
            if why is not None:
                forged += 1
                first = first or f"agent {agent.id} at step {k}: applied {applied} N {why}"
    violations = (
        (f"{forged} of {compared} applied commands differ from the agents' recorded outputs; first: {first}",)
        if forged
        else ()
    )
    return CheckResult(
        "applied commands are the agents'",
        not forged,
        f"{compared} applied commands compared with {RECORDING_FILE}"
        + (" (those with the team's tag)" if auth is not None else "")
        + (f", {braked_steps} of them braked on the failsafe law" if braked_steps else "")
        + f", {forged} differ",
        violations,
    )


def check_refusals(run: RunFiles) -> CheckResult:
    """What the run refused (summary.json): messages without the team's tag or replayed, per
    receiver and topic, and goal claims the physics contradicts. They had no effect (the other
    checks say whether anything did), so this check reports and does not fail."""
    refused = run.summary.get("rejected_messages") or {}
    claims = int(run.summary.get("rejected_claims") or 0)
    lines = tuple(
        f"{receiver} refused on {topic}: "
        + ", ".join(f"{n} {reason}" for reason, n in sorted(reasons.items()))
        for receiver, by_topic in sorted(refused.items())
        for topic, reasons in sorted(by_topic.items())
    )
    total = sum(n for by_topic in refused.values() for reasons in by_topic.values() for n in reasons.values())
    return CheckResult(
        "refused messages and claims",
        True,
        f"{total} messages refused, {claims} goal claims rejected",
        lines,
    )


FIGURE_CHECKS: tuple[Callable[[RunFiles], CheckResult], ...] = (
    check_summary_figures,
    check_kinematics,
    check_commands,
    check_refusals,
)
