"""PNG figures of a finished run (matplotlib, Agg): the paper's Figures 1-4 and a 3D view.

- `distance_errors.png` (Fig. 1): ||md_i gamma_i|| = md_i mu_c ||x_i - c_i|| [N] per agent
  (gamma_i = mu_c (x_i - c_i), eq. (3); zero while the agent is passive);
- `beta_con.png` (Fig. 2): beta_con,m for the initial edges E(x(0)) [1];
- `beta_col.png` (Fig. 3): beta_col,m for all pairs [1];
- `a_hat.png` (Fig. 4): the adaptation estimates a_hat_i [N s/m^2] (eq. (4));
- `trajectories_3d.png`: the agents' paths with start/end, the points of interest and the goal
  events (numbered by turn).
Vertical dotted lines in the time plots mark the goal events, coloured by agent.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ltl_coord_cli.outputs.run_files import RunFiles, load_run

PLOT_DIR = "plots"
MAX_POINTS = 4000  # samples drawn per curve (decimated evenly; events are marked exactly)
DPI = 90


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _stride(n: int) -> int:
    return max(1, int(np.ceil(n / MAX_POINTS)))


def _agent_colour(plt, column: int):
    return plt.get_cmap("tab10")(column % 10)


def _mark_events(ax, run: RunFiles, plt) -> None:
    for event in run.events:
        try:
            col = run.column(int(event["agent"]))
        except ValueError:
            continue
        ax.axvline(
            float(event["time"]), color=_agent_colour(plt, col), linestyle=":", linewidth=1.0, alpha=0.8
        )


def _time_figure(plt, run: RunFiles, title: str, ylabel: str):
    fig, ax = plt.subplots(figsize=(9, 4.8), dpi=DPI)
    ax.set_title(title)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    return fig, ax


def _finish(fig, ax, path: Path, legend_title: str, ncol: int = 1) -> Path:
    ax.legend(
        title=legend_title,
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        ncol=ncol,
        fontsize="small",
        title_fontsize="small",
        frameon=False,
    )
    fig.text(
        0.99,
        0.01,
        "dotted lines: goal events (colour of the agent)",
        ha="right",
        va="bottom",
        fontsize="x-small",
        color="0.4",
    )
    fig.tight_layout()
    fig.savefig(path)
    return path


def _plot_distance_errors(plt, run: RunFiles, out: Path) -> Path:
    traj = run.trajectory
    t = np.asarray(traj["time"])
    step = _stride(len(t))
    # Fig. 1: ||md_i gamma_i|| with gamma_i = mu_c (x_i - c_i), eq. (3) [N]
    # every `step`-th sample only: a long run's record is memory-mapped, never read whole
    values = (
        np.asarray(traj["mode"][::step], dtype=float) * run.mu_c * np.asarray(traj["goal_distance"][::step])
    )
    fig, ax = _time_figure(
        plt,
        run,
        "Distance errors of the active agents (paper Fig. 1)",
        r"$\|md_i\,\gamma_i\| = md_i\,\mu_c\,\|x_i - c_i\|$ [N]",
    )
    for col, agent in enumerate(run.agents):
        ax.plot(
            t[::step],
            values[:, col],
            color=_agent_colour(plt, col),
            linewidth=1.2,
            label=f"agent {agent.id}",
        )
    _mark_events(ax, run, plt)
    ax.set_ylim(bottom=0.0)
    return _finish(fig, ax, out / "distance_errors.png", "agent")


def _plot_barrier(
    plt, run: RunFiles, out: Path, key: str, pairs_key: str, title: str, symbol: str, filename: str
) -> Path | None:
    traj = run.trajectory
    if key not in traj or pairs_key not in traj:
        return None
    t = np.asarray(traj["time"])
    step = _stride(len(t))
    values = np.asarray(traj[key][::step])
    pairs = np.asarray(traj[pairs_key]).reshape(-1, 2)
    fig, ax = _time_figure(plt, run, title, f"{symbol} [1]")
    cmap = plt.get_cmap("tab10" if len(pairs) <= 10 else "tab20")
    for m, (i, j) in enumerate(pairs):
        ax.plot(t[::step], values[:, m], color=cmap(m % cmap.N), linewidth=1.2, label=f"({int(i)}, {int(j)})")
    _mark_events(ax, run, plt)
    ax.set_ylim(bottom=0.0)
    return _finish(fig, ax, out / filename, "agent pair", ncol=1 if len(pairs) <= 12 else 2)


def _plot_a_hat(plt, run: RunFiles, out: Path) -> Path | None:
    traj = run.trajectory
    if "a_hat" not in traj:
        return None
    t = np.asarray(traj["time"])
    step = _stride(len(t))
    values = np.asarray(traj["a_hat"][::step])
    fig, ax = _time_figure(plt, run, "Adaptation estimates (paper Fig. 4)", r"$\hat a_i$ [N$\cdot$s/m$^2$]")
    for col, agent in enumerate(run.agents):
        ax.plot(
            t[::step],
            values[:, col],
            color=_agent_colour(plt, col),
            linewidth=1.2,
            label=f"agent {agent.id}",
        )
    _mark_events(ax, run, plt)
    return _finish(fig, ax, out / "a_hat.png", "agent")


def _plot_3d(plt, run: RunFiles, out: Path) -> Path:
    x = np.asarray(run.trajectory["x"])
    traj_time = np.asarray(run.trajectory["time"], dtype=float)
    step = _stride(len(x))
    fig = plt.figure(figsize=(8.5, 7), dpi=DPI)
    ax = fig.add_subplot(projection="3d")
    ax.set_title("Trajectories, points of interest and goal events")
    for col, agent in enumerate(run.agents):
        colour = _agent_colour(plt, col)
        path = x[::step, col]
        ax.plot(path[:, 0], path[:, 1], path[:, 2], color=colour, linewidth=1.3, label=f"agent {agent.id}")
        ax.scatter(*x[0, col], color=colour, marker="o", s=40, edgecolors="k", linewidths=0.5)
        ax.scatter(*x[-1, col], color=colour, marker="s", s=40, edgecolors="k", linewidths=0.5)
    for name, p in run.points.items():
        ax.scatter(*p, color="k", marker="*", s=160)
        ax.text(p[0], p[1], p[2] + 1.6, name, fontsize=11, fontweight="bold", ha="center")
    turns_at: dict[str, list[str]] = {}
    for event in run.events:
        try:
            col = run.column(int(event["agent"]))
        except ValueError:
            continue
        # the record row at the event's sample time (t_k is not k T after shortened holds)
        k = min(len(x) - 1, int(np.argmin(np.abs(traj_time - float(event["time"])))))
        ax.scatter(
            *x[k, col], color=_agent_colour(plt, col), marker="X", s=90, edgecolors="k", linewidths=0.6
        )
        turns_at.setdefault(event["point"], []).append(str(int(event["turn"])))
    # one label per point listing its turns, so that labels of repeated visits do not overlap
    for name, turns in turns_at.items():
        point = run.points.get(name)
        if point is not None:
            ax.text(
                point[0],
                point[1],
                point[2] - 2.2,
                ("turn " if len(turns) == 1 else "turns ") + ", ".join(turns),
                fontsize=8,
                ha="center",
                color="0.15",
            )
    every = np.concatenate([x[::step].reshape(-1, 3), np.array(list(run.points.values())).reshape(-1, 3)])
    span = np.nanmax(every, axis=0) - np.nanmin(every, axis=0)
    ax.set_box_aspect(np.maximum(span, 1e-3))  # equal scale on the three axes [m]
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    handles, labels = ax.get_legend_handles_labels()
    marker = plt.Line2D
    handles += [
        marker([], [], color="k", marker="*", linestyle="", markersize=12),
        marker([], [], color="0.5", marker="o", linestyle="", markeredgecolor="k"),
        marker([], [], color="0.5", marker="s", linestyle="", markeredgecolor="k"),
        marker([], [], color="0.5", marker="X", linestyle="", markeredgecolor="k", markersize=9),
    ]
    labels += ["point of interest", "start", "end", "goal event"]
    ax.legend(handles, labels, loc="upper left", fontsize="small", frameon=False)
    fig.tight_layout()
    png = out / "trajectories_3d.png"
    fig.savefig(png)
    return png


def plot_run(run_dir: str | Path, out_dir: str | Path | None = None) -> list[Path]:
    """Write the PNGs of `run_dir` into `out_dir` (default RUN_DIR/plots); their paths, in order.

    Raises `run_files.RunDirError` when a file or key is missing.
    """
    run = load_run(run_dir)
    out = Path(out_dir) if out_dir is not None else Path(run_dir) / PLOT_DIR
    out.mkdir(parents=True, exist_ok=True)
    plt = _pyplot()
    written: list[Path | None] = []
    try:
        written.append(_plot_distance_errors(plt, run, out))
        written.append(
            _plot_barrier(
                plt,
                run,
                out,
                "beta_con",
                "initial_edges",
                "Connectivity barrier of the initial edges (paper Fig. 2)",
                r"$\beta_{con,m}$",
                "beta_con.png",
            )
        )
        written.append(
            _plot_barrier(
                plt,
                run,
                out,
                "beta_col",
                "pairs",
                "Collision barrier of all pairs (paper Fig. 3)",
                r"$\beta_{col,m}$",
                "beta_col.png",
            )
        )
        written.append(_plot_a_hat(plt, run, out))
        written.append(_plot_3d(plt, run, out))
    finally:
        plt.close("all")
    return [p for p in written if p is not None]
