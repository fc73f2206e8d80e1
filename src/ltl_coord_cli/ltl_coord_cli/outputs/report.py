"""`RUN_DIR/report.html`: one self-contained page about a finished run (no network, no script).

Sections: the summary (scenario, backend, time, steps, real-time factor), the goal table
(`<table id="goals">`: turn, time, agent, point, services), each agent's plan and behaviour,
clearances and edge ratios, violations, the paper's figures (RUN_DIR/plots/*.png) and the
animation (`team.mp4` as a `<video>` with the last frame as poster, or `team.gif`). Every image
and the video are embedded as base64 `data:` URIs, so the file can be mailed or opened anywhere.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path
from typing import Any

from ltl_coord_cli.outputs.run_files import RunFiles, load_run

REPORT_FILE = "report.html"
FIGURES = (
    ("distance_errors.png", "Fig. 1: distance errors of the active agents"),
    ("beta_con.png", "Fig. 2: connectivity barrier of the initial edges"),
    ("beta_col.png", "Fig. 3: collision barrier of all pairs"),
    ("a_hat.png", "Fig. 4: adaptation estimates"),
    ("trajectories_3d.png", "Trajectories, points of interest and goal events"),
)
STYLE = """
body { font-family: sans-serif; margin: 1.5em auto; max-width: 1100px; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.15em; border-bottom: 1px solid #ccc; margin-top: 1.6em; }
table { border-collapse: collapse; margin: 0.5em 0; } td, th { border: 1px solid #ccc; padding: 3px 8px; }
th { background: #f0f0f0; text-align: left; } .ok { color: #070; font-weight: bold; }
.bad { color: #b00; font-weight: bold; } figure { margin: 0.8em 0; } img, video { max-width: 100%; }
figcaption { font-size: 0.9em; color: #555; } code { background: #f4f4f4; padding: 0 3px; }
"""


def _data_uri(path: Path, mime: str) -> str:
    return f"data:{mime};base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _e(value: Any) -> str:
    return html.escape(str(value))


def _fmt(value: Any, unit: str = "", digits: int = 4) -> str:
    if isinstance(value, float):
        return f"{value:.{digits}f}{unit}"
    if isinstance(value, int):
        return f"{value}{unit}"
    return "n/a"


def _row(*cells: str, header: bool = False) -> str:
    tag = "th" if header else "td"
    return "<tr>" + "".join(f"<{tag}>{c}</{tag}>" for c in cells) + "</tr>"


def _word(steps: Any) -> str:
    return " ".join(f"{_e(p)} {{{_e(', '.join(sorted(s)))}}}" for p, s in steps) or "&ndash;"


def _summary_section(run: RunFiles) -> list[str]:
    s = run.summary
    ok = bool(s.get("ok"))
    rtf = s.get("real_time_factor")
    sps = s.get("steps_per_second")
    rows = [
        _row("scenario", _e(s.get("scenario_name", "?"))),
        _row("backend / mode", _e(f"{s.get('backend', '?')} / {s.get('mode', 'lockstep')}")),
        _row("simulated time", _fmt(s.get("sim_time"), " s", 2)),
        _row("control steps", _fmt(s.get("steps"))),
        _row(
            "wall time",
            _fmt(s.get("wall_time"), " s", 2) + (f" ({sps:.0f} steps/s)" if isinstance(sps, float) else ""),
        ),
        _row(
            "real-time factor",
            _fmt(rtf, "", 2)
            if isinstance(rtf, float)
            else (_fmt(s["sim_time"] / s["wall_time"], "", 2) if s.get("wall_time") else "n/a"),
        ),
        _row("goals reached", _fmt(s.get("goals_reached"))),
        _row(
            "invariants",
            f'<span class="{"ok" if ok else "bad"}">{"kept" if ok else "violated"}</span>'
            + (f" ({_e(s['stop_reason'])})" if s.get("stop_reason") else ""),
        ),
    ]
    return ["<h2>Summary</h2>", '<table id="summary">', *rows, "</table>"]


def _goal_section(run: RunFiles) -> list[str]:
    out = [
        "<h2>Goals</h2>",
        '<table id="goals">',
        "<thead>" + _row("turn", "time [s]", "agent", "point", "services", header=True) + "</thead><tbody>",
    ]
    for e in run.events:
        out.append(
            _row(
                _e(e["turn"]),
                f"{float(e['time']):.2f}",
                _e(e["agent"]),
                _e(e["point"]),
                _e(", ".join(e["services"])),
            )
        )
    out.append("</tbody></table>")
    if not run.events:
        out.append("<p>No goal was reached in this run.</p>")
    return out


def _agent_section(run: RunFiles) -> list[str]:
    behaviours = run.summary.get("behaviours", {})
    out = [
        "<h2>Agents: plans and behaviours</h2>",
        '<table id="agents">',
        _row(
            "agent",
            "priority",
            "r [m]",
            "d_con [m]",
            "formula",
            "plan prefix",
            "plan suffix (repeated)",
            "behaviour (services provided, in order)",
            header=True,
        ),
    ]
    for a in run.agents:
        plan = run.plans[a.id]
        word = behaviours.get(str(a.id), [])
        shown = " ".join("{" + ", ".join(_e(s) for s in letter) + "}" for letter in word) or "&ndash;"
        out.append(
            _row(
                _e(a.id),
                _e(a.priority),
                f"{a.radius:g}",
                f"{a.d_con:g}",
                f"<code>{_e(a.formula)}</code>",
                _word(plan.prefix),
                _word(plan.suffix),
                shown,
            )
        )
    out.append("</table>")
    return out


def _safety_section(run: RunFiles) -> list[str]:
    s = run.summary
    out = [
        "<h2>Clearances, edges and violations</h2>",
        '<table id="safety">',
        _row("smallest clearance ||x_i - x_j|| - (r_i + r_j)", _fmt(s.get("min_clearance"), " m")),
        _row("largest initial-edge length / min(d_con)", _fmt(s.get("max_edge_ratio"))),
        _row("collisions", _fmt(len(s.get("collisions", [])))),
        _row("connectivity breaks", _fmt(len(s.get("connectivity_breaks", [])))),
        _row("non-finite states", _fmt(len(s.get("non_finite", [])))),
        _row("hybrid violations", _fmt(len(s.get("hybrid_violations", [])))),
    ]
    for key in ("late_commands", "missing_commands"):
        if key in s:
            out.append(_row(key.replace("_", " "), _fmt(s.get(key))))
    out.append("</table>")
    return out + _failsafe_section(run)


def _failsafe_section(run: RunFiles) -> list[str]:
    """The intervals in which a robot braked on its failsafe law (its commands had stopped)."""
    intervals = run.summary.get("failsafe_intervals") or {}
    if not isinstance(intervals, dict) or not intervals:
        return []
    out = [
        "<h3>Failsafe intervals (a robot braked and held: its commands had stopped)</h3>",
        '<table id="failsafe">',
        "<thead>"
        + _row("agent", "start [s]", "duration [s]", "travelled [m]", "from x_hold at most [m]", header=True)
        + "</thead><tbody>",
    ]
    for agent, spans in sorted(intervals.items(), key=lambda kv: int(kv[0])):
        for span in spans:
            out.append(
                _row(
                    _e(agent),
                    f"{float(span['start']):.2f}",
                    f"{float(span['duration']):.2f}",
                    f"{float(span['distance']):.4f}",
                    f"{float(span['displacement']):.4f}",
                )
            )
    out.append("</tbody></table>")
    return out


def _figures_section(plots: Path) -> list[str]:
    out = ["<h2>Figures</h2>"]
    for name, caption in FIGURES:
        path = plots / name
        if path.is_file():
            out.append(
                f'<figure><img alt="{_e(caption)}" src="{_data_uri(path, "image/png")}">'
                f"<figcaption>{_e(caption)}</figcaption></figure>"
            )
    return out


def _animation_section(plots: Path) -> list[str]:
    mp4, gif, poster = plots / "team.mp4", plots / "team.gif", plots / "team_poster.png"
    out = ["<h2>Animation</h2>"]
    caption = (
        "time-lapse of the run: top view and 3D, active agent orange, sensing edges grey, goal events flash"
    )
    if mp4.is_file():
        poster_attr = f' poster="{_data_uri(poster, "image/png")}"' if poster.is_file() else ""
        out.append(
            f'<figure><video controls loop muted{poster_attr} src="{_data_uri(mp4, "video/mp4")}">'
            f"</video><figcaption>{_e(caption)} (H.264)</figcaption></figure>"
        )
        if poster.is_file():
            out.append(
                f'<figure><img alt="last frame" src="{_data_uri(poster, "image/png")}">'
                "<figcaption>the last frame</figcaption></figure>"
            )
    elif gif.is_file():
        out.append(
            f'<figure><img alt="animation" src="{_data_uri(gif, "image/gif")}">'
            f"<figcaption>{_e(caption)}</figcaption></figure>"
        )
    else:
        out.append("<p>No animation (the run was made with <code>--no-animation</code>).</p>")
    return out


def write_report(run_dir: str | Path) -> Path:
    """Write `RUN_DIR/report.html` from the run files and RUN_DIR/plots/; its path.
    RunDirError when a run file is missing."""
    run = load_run(run_dir)
    plots = Path(run_dir) / "plots"
    title = f"ltl-coord run: {run.summary.get('scenario_name', Path(run_dir).name)}"
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{_e(title)}</title>",
        f"<style>{STYLE}</style></head><body>",
        f"<h1>{_e(title)}</h1>",
        f"<p>Run directory <code>{_e(Path(run_dir).resolve())}</code></p>",
        *_summary_section(run),
        *_goal_section(run),
        *_agent_section(run),
        *_safety_section(run),
        *_animation_section(plots),
        *_figures_section(plots),
        "</body></html>",
    ]
    path = Path(run_dir) / REPORT_FILE
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text("\n".join(parts) + "\n", encoding="utf-8")
    tmp.replace(path)
    return path
