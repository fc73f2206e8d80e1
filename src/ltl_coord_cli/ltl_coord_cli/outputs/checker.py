"""Independent re-verification of a finished run from its files alone.

Uses no control code (no `ltl_coord_core.control`, no `ltl_coord_sim`): positions from
`trajectory.npz`, goal events from `events.jsonl`, plans from `summary.json`, radii, sensing radii,
priorities, points and formulas from the run's scenario. The LTL semantics `holds` is the oracle
for "the plan word satisfies the formula". Checks:

- no overlap: ||x_i - x_j|| >= r_i + r_j for every pair at every recorded sample;
- connectivity: every initial edge E(x(0)) (||x_i - x_j|| < min(d_con,i, d_con,j) at t0,
  Assumption 2) keeps ||x_i - x_j|| < min(d_con,i, d_con,j) at every sample;
- turns: numbered 0, 1, 2, ... without gaps, times non-decreasing, turn t taken by the agent of
  priority (t mod N) + 1 (Algorithm 1: kappa cycles through the priorities);
- active agent: exactly one agent in mode 1 at every sample, the one whose priority is next after
  the events applied so far (an event of step k is applied before step k + 1); in a realtime run
  (held commands) at most one, and possibly still the previous turn's agent during a handover;
- goals: at each event the agent's centre is within r_i of the event's point (Definition 1);
- services: each agent's provided-services word (its events in order) is a prefix of its plan word
  (same points, same services, same plan indices), and matches `summary.behaviours`;
- plans: every plan word prefix . suffix^omega satisfies the agent's formula;
- summary: every headline figure of summary.json recomputed from the trajectory and events
  (`ltl_coord_cli.outputs.checker_figures`);
- kinematics: positions follow the recorded velocities and velocities the recorded inputs within
  the bound eq. (1) and the scenario's uncertainty parameters give, step by step;
- commands: the inputs the simulator applied against the agents' own recorded outputs (run.mcap of
  a `--record` run), the count of those that differ.

With `scenario` (`check RUN_DIR --scenario FILE`) the run is checked against the user's own
scenario instead of the copy inside the run directory (which the run could have altered).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from ltl_coord_cli.outputs.check_result import CheckResult
from ltl_coord_cli.outputs.checker_figures import FIGURE_CHECKS
from ltl_coord_cli.outputs.run_files import RunFiles, load_run

# [s] realtime: how long the previous and the next agent may both be active during a hand-over
# (the contract the simulator enforces, ltl_coord_core.sim.stepper.HANDOVER_OVERLAP_MAX; restated here:
# the checker imports no simulator code)
HANDOVER_OVERLAP_MAX = 0.5

MAX_MESSAGES = 5


__all__ = ["CHECKS", "CheckResult", "check_run", "format_table", "load_checked_run"]


def _fmt_set(services) -> str:
    return "{" + ",".join(sorted(services)) + "}"


def _event_step(run: RunFiles, time: float) -> int:
    """The record row of an event's time: the sample times are t_k (k T unless the adaptive
    sample-and-hold shortened holds), so the row whose time is closest."""
    times = np.asarray(run.trajectory["time"], dtype=float)
    if not len(times):
        return round(float(time) / run.control_period)
    return int(np.argmin(np.abs(times - float(time))))


def check_no_overlap(run: RunFiles) -> CheckResult:
    x = np.asarray(run.trajectory["x"], dtype=float)
    time = np.asarray(run.trajectory["time"], dtype=float)
    radii = np.array([a.radius for a in run.agents])
    ids = [a.id for a in run.agents]
    n = len(ids)
    violations = []
    worst: tuple[float, tuple[int, int] | None, float | None] = (np.inf, None, None)
    for a in range(n):
        for b in range(a + 1, n):
            # clearance ||x_i - x_j|| - (r_i + r_j) [m]
            clearance = np.linalg.norm(x[:, a] - x[:, b], axis=1) - (radii[a] + radii[b])
            bad = np.flatnonzero(~(clearance >= 0.0))
            k = int(np.nanargmin(clearance)) if np.isfinite(clearance).any() else 0
            if clearance[k] < worst[0]:
                worst = (float(clearance[k]), (ids[a], ids[b]), float(time[k]))
            if bad.size:
                k0 = int(bad[0])
                violations.append(
                    f"agents {ids[a]} and {ids[b]} overlap at t = {time[k0]:.2f} s: distance "
                    f"{clearance[k0] + radii[a] + radii[b]:.4f} m < r_{ids[a]} + r_{ids[b]} = "
                    f"{radii[a] + radii[b]:g} m ({bad.size} samples)"
                )
    clearance, pair, when = worst
    detail = (
        f"min clearance {clearance:.4f} m (agents {pair[0]}-{pair[1]}, t = {when:.2f} s) "
        f"over {len(time)} samples"
        if pair
        else "fewer than two agents"
    )
    return CheckResult("no overlap", not violations, detail, tuple(violations))


def initial_edges(run: RunFiles) -> list[tuple[int, int]]:
    """Column pairs (a, b), a < b, of E(x(0)): ||x_a - x_b|| < min(d_con,a, d_con,b) at t0."""
    x0 = np.asarray(run.trajectory["x"][0], dtype=float)
    n = len(run.agents)
    return [
        (a, b)
        for a in range(n)
        for b in range(a + 1, n)
        if np.linalg.norm(x0[a] - x0[b]) < min(run.agents[a].d_con, run.agents[b].d_con)
    ]


def check_connectivity(run: RunFiles) -> CheckResult:
    x = np.asarray(run.trajectory["x"], dtype=float)
    time = np.asarray(run.trajectory["time"], dtype=float)
    ids = [a.id for a in run.agents]
    edges = initial_edges(run)
    violations = []
    recorded = run.trajectory.get("initial_edges")
    if recorded is not None:
        mine = {(ids[a], ids[b]) for a, b in edges}
        theirs = {tuple(sorted(int(v) for v in e)) for e in np.asarray(recorded).reshape(-1, 2)}
        if mine != theirs:
            violations.append(f"recorded initial edges {sorted(theirs)} differ from E(x(0)) = {sorted(mine)}")
    worst: tuple[float, tuple[int, int] | None, float | None] = (-np.inf, None, None)
    for a, b in edges:
        limit = min(run.agents[a].d_con, run.agents[b].d_con)
        ratio = np.linalg.norm(x[:, a] - x[:, b], axis=1) / limit  # [1]
        k = int(np.nanargmax(ratio))
        if ratio[k] > worst[0]:
            worst = (float(ratio[k]), (ids[a], ids[b]), float(time[k]))
        bad = np.flatnonzero(~(ratio < 1.0))
        if bad.size:
            k0 = int(bad[0])
            violations.append(
                f"initial edge ({ids[a]}, {ids[b]}) broken at t = {time[k0]:.2f} s: distance "
                f"{ratio[k0] * limit:.4f} m >= d_con = {limit:g} m ({bad.size} samples)"
            )
    ratio, edge, when = worst
    detail = (
        f"{len(edges)} initial edges, max length/d_con {ratio:.4f} (edge {edge[0]}-{edge[1]}, "
        f"t = {when:.2f} s)"
        if edge
        else "no initial edges"
    )
    return CheckResult("connectivity", not violations, detail, tuple(violations))


def check_turns(run: RunFiles) -> CheckResult:
    n = len(run.agents)
    by_priority = {a.priority: a.id for a in run.agents}
    priority = {a.id: a.priority for a in run.agents}
    violations = []
    last_time = -np.inf
    for expected, event in enumerate(run.events):
        turn, agent, time = int(event["turn"]), int(event["agent"]), float(event["time"])
        if turn != expected:
            what = f"turn {expected} skipped" if turn > expected else f"turn {turn} repeated"
            violations.append(
                f"{what}: event {expected} of events.jsonl has turn {turn} (agent {agent}, t = {time:.2f} s)"
            )
        if agent not in priority:
            violations.append(f"turn {turn}: agent {agent} is not in the team")
            continue
        want = expected % n + 1
        if priority[agent] != want:
            violations.append(
                f"turn {turn} taken by agent {agent} (priority {priority[agent]}); "
                f"priority order wants priority {want} (agent {by_priority.get(want)})"
            )
        if time < last_time:
            violations.append(
                f"turn {turn} at t = {time:.2f} s is earlier than the turn before (t = {last_time:.2f} s)"
            )
        last_time = time
    order = " ".join(str(int(e["agent"])) for e in run.events) or "none"
    return CheckResult(
        "turns in priority order",
        not violations,
        f"{len(run.events)} turns, agents {order}",
        tuple(violations),
    )


def check_active_agent(run: RunFiles) -> CheckResult:
    mode = run.trajectory.get("mode")
    if mode is None:
        return CheckResult(
            "one active agent",
            False,
            "trajectory.npz has no 'mode' array",
            ("trajectory.npz lacks the 'mode' array (md_i per sample)",),
        )
    mode = np.asarray(mode)
    time = np.asarray(run.trajectory["time"], dtype=float)
    n = len(run.agents)
    ids = [a.id for a in run.agents]
    column_of_priority = {a.priority: c for c, a in enumerate(run.agents)}
    violations = []
    counts = (mode != 0).sum(axis=1)
    # Realtime runs record the mode of the command the simulator held at each sample: before an
    # agent's first command and while a goal event propagates, that may be nobody (a handover),
    # still the agent whose turn just ended, or both the agent whose turn just ended and the next
    # one (the next one's first active command overtook the other's first passive command) — the
    # latter for at most HANDOVER_OVERLAP_MAX consecutive seconds. Anything else is a violation.
    realtime = run.summary.get("mode") == "realtime"
    handovers = int(np.sum(counts == 0)) if realtime else 0
    # expected active column per sample: priority (applied events mod N) + 1, an event of step k
    # being applied before step k + 1
    applied = np.zeros(len(time), dtype=np.int64)
    for event in run.events:
        applied[_event_step(run, event["time"]) + 1 :] += 1
    expected = np.array([column_of_priority[int(a) % n + 1] for a in applied])
    overlap = np.zeros(len(time), dtype=bool)
    if realtime:
        previous_col = np.array([column_of_priority[(int(a) - 1) % n + 1] for a in applied])
        rows = np.arange(len(time))
        # (before the first event there is no previous turn, so no hand-over to overlap)
        overlap = (
            (counts == 2) & (applied > 0) & (mode[rows, expected] != 0) & (mode[rows, previous_col] != 0)
        )
        longest = _longest_run(overlap, time)
        if longest > HANDOVER_OVERLAP_MAX:
            violations.append(
                f"two agents active during a hand-over for {longest:.2f} s "
                f"(at most {HANDOVER_OVERLAP_MAX:g} s allowed)"
            )
    wrong_count = np.flatnonzero(((counts > 1) & ~overlap) if realtime else counts != 1)
    if wrong_count.size:
        k = int(wrong_count[0])
        active = [ids[c] for c in np.flatnonzero(mode[k])]
        violations.append(
            f"{counts[k]} agents active at t = {time[k]:.2f} s (agents {active}); "
            f"exactly one expected ({wrong_count.size} samples)"
        )
    single = counts == 1
    actual = np.where(single, np.argmax(mode != 0, axis=1), -1)
    wrong = actual != expected
    if realtime:
        previous = np.array([column_of_priority[(int(a) - 1) % n + 1] for a in applied])
        wrong &= actual != previous
    wrong_agent = np.flatnonzero(single & wrong)
    if wrong_agent.size:
        k = int(wrong_agent[0])
        violations.append(
            f"agent {ids[actual[k]]} active at t = {time[k]:.2f} s, but after "
            f"{applied[k]} turns agent {ids[expected[k]]} should be "
            f"({wrong_agent.size} samples)"
        )
    detail = f"{len(time)} samples, {len(run.events)} switches"
    if realtime:
        detail += (
            f", realtime: {handovers} handover samples with no active agent, "
            f"{int(overlap.sum())} with both the previous and the next one"
        )
    return CheckResult("one active agent", not violations, detail, tuple(violations))


def _longest_run(flags: np.ndarray, time: np.ndarray) -> float:
    """Longest duration [s] of consecutive flagged samples (a run's last sample counts one period)."""
    longest, start = 0.0, None
    for k, flag in enumerate(flags.tolist()):
        if flag and start is None:
            start = k
        if start is not None and (not flag or k == len(flags) - 1):
            end = k if not flag else k + 1
            stop = (
                time[end] if end < len(time) else time[-1] + (time[-1] - time[-2] if len(time) > 1 else 0.0)
            )
            longest = max(longest, float(stop - time[start]))
            start = None
    return longest


def check_goals_reached(run: RunFiles) -> CheckResult:
    x = np.asarray(run.trajectory["x"], dtype=float)
    violations = []
    for event in run.events:
        agent, point, turn = int(event["agent"]), event["point"], int(event["turn"])
        if point not in run.points:
            violations.append(f"turn {turn}: point {point!r} is not a point of the scenario")
            continue
        try:
            col = run.column(agent)
        except ValueError:
            continue
        k = _event_step(run, event["time"])
        if not 0 <= k < len(x):
            violations.append(f"turn {turn}: t = {event['time']} s is outside the trajectory")
            continue
        # Definition 1: agent i is at c iff ||x_i - c|| < r_i
        dist = float(np.linalg.norm(x[k, col] - run.points[point]))
        radius = run.agents[col].radius
        if not dist < radius:
            violations.append(
                f"turn {turn}: agent {agent} is {dist:.4f} m from {point} at "
                f"t = {float(event['time']):.2f} s, not within r = {radius:g} m"
            )
    return CheckResult(
        "goal reached at events",
        not violations,
        f"{len(run.events)} events within r_i of their point",
        tuple(violations),
    )


def check_services(run: RunFiles) -> CheckResult:
    violations = []
    taken: dict[int, list[frozenset[str]]] = {a.id: [] for a in run.agents}
    for event in run.events:
        agent, turn = int(event["agent"]), int(event["turn"])
        if agent not in taken:
            continue
        plan = run.plans[agent]
        j = len(taken[agent])
        point, services = plan.step(j)
        got = frozenset(event["services"])
        taken[agent].append(got)
        if got != services or event["point"] != point:
            violations.append(
                f"agent {agent} turn {turn}: provided {_fmt_set(got)} at {event['point']}, plan "
                f"step {plan.index(j)} says {_fmt_set(services)} at {point}"
            )
        if "plan_index" in event and int(event["plan_index"]) != plan.index(j):
            violations.append(
                f"agent {agent} turn {turn}: plan_index {event['plan_index']}, "
                f"expected {plan.index(j)} (its goal number {j})"
            )
    behaviours = run.summary.get("behaviours")
    if behaviours is not None:
        for agent, word in taken.items():
            recorded = [frozenset(letter) for letter in behaviours.get(str(agent), [])]
            if recorded != word:
                violations.append(
                    f"agent {agent}: summary behaviour {' '.join(map(_fmt_set, recorded)) or '-'} "
                    f"differs from its events {' '.join(map(_fmt_set, word)) or '-'}"
                )
    words = ", ".join(f"{a}: {len(w)}" for a, w in taken.items())
    return CheckResult(
        "services prefix of plan", not violations, f"letters provided per agent {words}", tuple(violations)
    )


def check_plans_satisfy(run: RunFiles) -> CheckResult:
    from ltl_coord_core.ltl.errors import LtlSyntaxError
    from ltl_coord_core.ltl.parser import parse_ltl
    from ltl_coord_core.ltl.semantics import holds

    violations = []
    for agent in run.agents:
        plan = run.plans[agent.id]
        try:
            formula = parse_ltl(agent.formula)
        except LtlSyntaxError as exc:
            violations.append(f"agent {agent.id}: formula does not parse: {exc}")
            continue
        prefix = [services for _, services in plan.prefix]
        suffix = [services for _, services in plan.suffix]
        if not holds(formula, prefix, suffix):
            word = " ".join(map(_fmt_set, prefix)) + " (" + " ".join(map(_fmt_set, suffix)) + ")^w"
            violations.append(f"agent {agent.id}: plan word {word.strip()} does not satisfy {agent.formula}")
    return CheckResult(
        "plans satisfy formulas",
        not violations,
        f"{len(run.agents)} plans checked by LTL semantics",
        tuple(violations),
    )


CHECKS: tuple[Callable[[RunFiles], CheckResult], ...] = (
    check_no_overlap,
    check_connectivity,
    check_turns,
    check_active_agent,
    check_goals_reached,
    check_services,
    check_plans_satisfy,
    *FIGURE_CHECKS,
)


def load_checked_run(run_dir: str | Path, scenario: str | Path | None = None) -> RunFiles:
    """The run's files (RunDirError if one is missing or malformed)."""
    return load_run(run_dir, scenario)


def check_run(run_dir: str | Path, scenario: str | Path | None = None) -> list[CheckResult]:
    """Every check on the run directory (RunDirError if a file or key is missing), against
    `scenario` when given, else the run's own copy."""
    run = load_run(run_dir, scenario)
    return [check(run) for check in CHECKS]


def format_table(results: list[CheckResult]) -> str:
    width = max(len(r.name) for r in results)
    lines = [f"{'check':<{width}}  verdict  detail"]
    for r in results:
        lines.append(f"{r.name:<{width}}  {'PASS' if r.ok else 'FAIL':<7}  {r.detail}")
        shown = r.violations[:MAX_MESSAGES]
        lines.extend(f"{'':<{width}}    - {msg}" for msg in shown)
        if len(r.violations) > len(shown):
            lines.append(f"{'':<{width}}    - ... {len(r.violations) - len(shown)} more")
    failed = sum(not r.ok for r in results)
    lines.append(
        f"verdict: {'PASS' if not failed else 'FAIL'} ({len(results) - failed}/{len(results)} checks passed)"
    )
    return "\n".join(lines)
