"""What the simulator publishes for observers (RViz, progress displays): `/team/poses`,
`/monitor` and `/team/markers`, built from the stepper and the session's counters."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import Point, Pose, PoseArray
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from ltl_coord_core.scenario import Scenario
from ltl_coord_core.sim import overload
from ltl_coord_core.sim.stepper import TeamStepper
from ltl_coord_core.sim.team_session import TeamSession
from ltl_coord_msgs.msg import MonitorStatus
from ltl_coord_ros.conversions import WORLD


def _point(p: Sequence[float] | np.ndarray) -> Point:
    return Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def poses(sim: TeamStepper, stamp: TimeMsg) -> PoseArray:
    out = PoseArray()
    out.header.stamp = stamp
    out.header.frame_id = WORLD
    for x in sim.state[0]:
        pose = Pose()
        pose.position = _point(x)
        pose.orientation.w = 1.0
        out.poses.append(pose)
    return out


def progress_line(session: TeamSession) -> str:
    """The node's periodic progress log line; realtime: the rate and the late/missing shares."""
    sim, elapsed = session.sim, session.wall_time()
    line = (
        f"t = {sim.time:.2f} s sim, {elapsed:.1f} s wall "
        f"(x{sim.time / elapsed if elapsed > 0 else 0.0:.2f}), {len(sim.events)} goals"
    )
    guard = session.overload
    if guard is None:
        return line
    w = guard.shares()
    return (
        line + f", rate {guard.pace.rate:.3g}, last {w.span:.1f} s: {w.missing_share:.1%} missing, "
        f"{w.late_share:.1%} late"
    )


def finish_line(summary: Mapping[str, Any]) -> str:
    """The node's last log line from the run's summary; realtime: the rate history and the expired
    held commands."""
    line = (
        f"finished at t = {summary['sim_time']:.2f} s sim after {summary['wall_time']:.1f} s wall: "
        f"{summary['goals_reached']} goals, min clearance {summary['min_clearance']:.4f} m, "
        f"max edge ratio {summary['max_edge_ratio']:.4f}"
    )
    if summary.get("rate_requested") is not None:
        line += (
            f"; rate asked {summary['rate_requested']:g}, lowest {summary['rate_min']:.3g}, final "
            f"{summary['rate_final']:.3g} ({summary['slowdowns']} slow-downs), "
            f"{summary['expired_commands']} held commands expired"
        )
    return line + (f"; stopped: {summary['stop_reason']}" if summary["stop_reason"] else "")


def monitor_status(session: TeamSession, stamp: TimeMsg) -> MonitorStatus:
    sim = session.sim
    mon = sim.monitor
    m = MonitorStatus(
        step=sim.k,
        min_clearance=float(mon.min_clearance),
        max_edge_ratio=float(mon.max_edge_ratio) if math.isfinite(mon.max_edge_ratio) else 0.0,
        collisions=len(mon.collisions),
        connectivity_breaks=len(mon.connectivity_breaks),
        nonfinite=len(mon.non_finite),
        late_commands=session.late_commands,
        missing_commands=session.missing_commands,
    )
    guard = session.overload
    if guard is not None:  # realtime: the shares of the last seconds, the rate, expired commands
        w = guard.shares()
        m.missing_share, m.late_share, m.share_window = w.missing_share, w.late_share, w.span
        m.slow_agents = list(guard.slow_agents(w, overload.SHARE_THRESHOLD, silent_too=True))
        m.expired_commands = guard.expired_commands
        m.rate = guard.pace.rate
    m.braked_agents = [sim.ids[r] for r in sim.braked_rows]
    m.header.stamp = stamp
    if mon.min_clearance_pair:
        m.min_clearance_pair = list(mon.min_clearance_pair)
    if mon.max_edge_ratio_edge:
        m.max_edge_pair = list(mon.max_edge_ratio_edge)
    return m


def markers(sim: TeamStepper, scenario: Scenario, modes: np.ndarray, stamp: TimeMsg) -> MarkerArray:
    """Agent spheres (green = active), points of interest with labels, initial edges coloured
    by margin (green far inside d_con, red at the limit)."""
    x = sim.state[0]
    out = MarkerArray()

    def marker(ns: str, mid: int, kind: int) -> Marker:
        mk = Marker(ns=ns, id=mid, type=kind, action=Marker.ADD)
        mk.header.stamp = stamp
        mk.header.frame_id = WORLD
        mk.pose.orientation.w = 1.0
        return mk

    for r, a in enumerate(sim.ids):
        mk = marker("agents", a, Marker.SPHERE)
        mk.pose.position = _point(x[r])
        mk.scale.x = mk.scale.y = mk.scale.z = 2.0 * float(sim.radii[r])
        active = bool(modes[r])
        mk.color = ColorRGBA(r=0.1, g=0.8 if active else 0.4, b=0.1 if active else 0.9, a=0.8)
        out.markers.append(mk)
    labels: dict[str, set[str]] = {}
    for agent in scenario.agents:
        for point, services in agent.labels.items():
            labels.setdefault(point, set()).update(services)
    for i, (name, pos) in enumerate(scenario.points.items()):
        mk = marker("points", i, Marker.CUBE)
        mk.pose.position = _point(pos)
        mk.scale.x = mk.scale.y = mk.scale.z = 0.5
        mk.color = ColorRGBA(r=1.0, g=0.8, b=0.0, a=1.0)
        out.markers.append(mk)
        text = marker("point_labels", i, Marker.TEXT_VIEW_FACING)
        text.pose.position = _point(np.asarray(pos) + np.array([0.0, 0.0, 0.8]))
        text.scale.z = 0.5
        text.color = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
        text.text = f"{name} {{{', '.join(sorted(labels.get(name, ())))}}}"
        out.markers.append(text)
    for e, (i, j) in enumerate(sim.initial_edges):
        mk = marker("initial_edges", e, Marker.LINE_LIST)
        mk.points = [_point(x[i]), _point(x[j])]
        mk.scale.x = 0.05
        ratio = float(np.linalg.norm(x[i] - x[j]) / min(sim.d_con[i], sim.d_con[j]))
        margin = min(max(1.0 - ratio, 0.0), 1.0)
        mk.color = ColorRGBA(r=1.0 - margin, g=margin, b=0.0, a=1.0)
        out.markers.append(mk)
    return out
