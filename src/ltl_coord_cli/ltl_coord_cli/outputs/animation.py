"""The team moving, as a time-lapse: `RUN_DIR/plots/team.mp4` (ffmpeg on PATH) else `team.gif`.

Two panels, the top view (x-y) and a 3D view, of the agents (active one orange), their sensing
edges E(x(t)) (pairs within min(d_con,i, d_con,j)), the points of interest and the paths so far;
the simulation time and the active agent in the corner; each goal event flashes (a star at the
agent and a caption) for a moment. However long the run, the animation lasts at most
`MAX_SECONDS` at `FPS` frames per second: each frame advances the simulation by duration / frames.
Frames are drawn into one matplotlib figure by blitting: the static background (axes, ticks,
points) is rendered once, each frame restores it and draws only the moving artists; the frames
are piped as raw RGBA to ffmpeg (H.264, yuv420p); without ffmpeg they are collected into an animated GIF at a
lower size (Pillow). `team_poster.png` is the last frame (the report's still image).
"""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ltl_coord_cli.outputs.run_files import RunFiles, load_run
from ltl_coord_core.sim.monitors import communication_edges

FPS = 10  # frames per second of the animation [1/s]
MAX_SECONDS = 24.0  # longest animation [s], whatever the run's length
GIF_FPS = 6  # the GIF fallback: fewer, smaller frames (size)
FLASH_FRAMES = 6  # how many frames a goal event stays visible
ACTIVE = "#ff8c00"
PASSIVE = "#3366dd"


@dataclass(frozen=True)
class Animation:
    path: Path  # team.mp4 or team.gif
    poster: Path  # the last frame, PNG
    frames: int
    seconds: float  # length of the animation [s]
    sim_per_second: float  # simulated seconds per animation second [1]


def frame_rows(times: NDArray[np.float64], fps: int, max_seconds: float) -> NDArray[np.int64]:
    """Trajectory rows shown by the frames: at most fps * max_seconds, evenly spaced in simulated
    time from the first to the last row (the row at or just before each frame time)."""
    t = np.asarray(times, dtype=float)
    n = int(min(len(t), max(2, int(fps * max_seconds))))
    if len(t) <= 1:
        return np.zeros(len(t), dtype=np.int64)
    wanted = np.linspace(t[0], t[-1], n)
    rows = np.searchsorted(t, wanted, side="right") - 1
    return np.clip(rows, 0, len(t) - 1).astype(np.int64)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


class _Drawer:
    """One figure, its artists, and `draw(row)` updating them for a trajectory row."""

    def __init__(self, run: RunFiles, size: tuple[float, float], dpi: int) -> None:
        from matplotlib.collections import LineCollection
        from matplotlib.patches import Circle
        from mpl_toolkits.mplot3d.art3d import Line3DCollection

        plt = _pyplot()
        self.plt = plt
        self.run = run
        traj = run.trajectory
        self.t = np.asarray(traj["time"], dtype=float)
        self.x = np.asarray(traj["x"], dtype=float)
        self.mode = np.asarray(traj["mode"]) if "mode" in traj else np.zeros(self.x.shape[:2])
        self.radii = np.array([a.radius for a in run.agents])
        self.d_con = np.array([a.d_con for a in run.agents])
        self.ids = [a.id for a in run.agents]
        self.fig = plt.figure(figsize=size, dpi=dpi)
        self.top = self.fig.add_subplot(1, 2, 1)
        self.view = self.fig.add_subplot(1, 2, 2, projection="3d")
        points = np.array(list(run.points.values())).reshape(-1, 3)
        every = np.concatenate([self.x.reshape(-1, 3), points])
        lo, hi = np.nanmin(every, axis=0) - 1.0, np.nanmax(every, axis=0) + 1.0
        self.top.set_xlim(lo[0], hi[0])
        self.top.set_ylim(lo[1], hi[1])
        self.top.set_aspect("equal")
        self.top.set_xlabel("x [m]")
        self.top.set_ylabel("y [m]")
        self.top.set_title("top view", fontsize=9)
        self.view.set_xlim(lo[0], hi[0])
        self.view.set_ylim(lo[1], hi[1])
        self.view.set_zlim(lo[2], hi[2])
        self.view.set_box_aspect(np.maximum(hi - lo, 1e-3))
        self.view.set_title("3D", fontsize=9)
        for name, p in run.points.items():
            self.top.plot(p[0], p[1], "k*", markersize=9)
            self.top.annotate(name, (p[0], p[1]), textcoords="offset points", xytext=(4, 4), fontsize=7)
            self.view.scatter(*p, color="k", marker="*", s=50)
            self.view.text(p[0], p[1], p[2] + 0.8, name, fontsize=7)
        self.trails = [
            self.top.plot([], [], color=plt.get_cmap("tab10")(c % 10), linewidth=0.8, alpha=0.6)[0]
            for c in range(len(self.ids))
        ]
        self.circles = [Circle((0.0, 0.0), float(r), color=PASSIVE, alpha=0.8) for r in self.radii]
        for c in self.circles:
            self.top.add_patch(c)
        self.edges2d = LineCollection([], colors="0.55", linewidths=0.8)
        self.top.add_collection(self.edges2d)
        # a placeholder segment: mplot3d cannot add an empty collection
        self.edges3d = Line3DCollection([self.x[0, [0, 0]]], colors="0.55", linewidths=0.8)
        self.view.add_collection3d(self.edges3d, autolim=False)
        self.dots = self.view.scatter(
            self.x[0, :, 0], self.x[0, :, 1], self.x[0, :, 2], s=60, depthshade=False
        )
        self.flash2d = self.top.scatter([], [], marker="*", s=260, color="gold", edgecolors="red", zorder=5)
        self.clock = self.fig.text(0.01, 0.97, "", fontsize=10, va="top", family="monospace")
        self.caption = self.fig.text(0.5, 0.03, "", fontsize=10, ha="center", color="red", weight="bold")
        self.fig.tight_layout(rect=(0.0, 0.06, 1.0, 0.93))
        self.moving_2d = [*self.trails, *self.circles, self.edges2d, self.flash2d]
        self.moving_3d = [self.edges3d, self.dots]
        self.moving_fig = [self.clock, self.caption]
        for artist in (*self.moving_2d, *self.moving_3d, *self.moving_fig):
            artist.set_animated(True)
        self.fig.canvas.draw()  # the background, once (animated artists are left out)
        self.background = self.fig.canvas.copy_from_bbox(self.fig.bbox)
        self.event_rows = [
            (min(len(self.t) - 1, int(np.argmin(np.abs(self.t - float(e["time"]))))), e) for e in run.events
        ]

    def draw(self, n: int, rows: NDArray[np.int64]) -> NDArray[np.uint8]:
        row = int(rows[n])
        x = self.x[row]
        active = [self.ids[c] for c in range(len(self.ids)) if self.mode[row, c]]
        colours = [ACTIVE if self.mode[row, c] else PASSIVE for c in range(len(self.ids))]
        for c, circle in enumerate(self.circles):
            circle.center = (float(x[c, 0]), float(x[c, 1]))
            circle.set_color(colours[c])
            self.trails[c].set_data(
                self.x[: row + 1 : max(1, row // 400 + 1), c, 0],
                self.x[: row + 1 : max(1, row // 400 + 1), c, 1],
            )
        pairs = communication_edges(x, self.d_con)
        self.edges2d.set_segments([x[[i, j], :2] for i, j in pairs])
        self.edges3d.set_segments([x[[i, j]] for i, j in pairs])
        self.dots._offsets3d = (x[:, 0], x[:, 1], x[:, 2])
        self.dots.set_color(colours)
        first = int(rows[max(0, n - FLASH_FRAMES)])
        flashing = [(r, e) for r, e in self.event_rows if first < r <= row or (n == 0 and r == 0)]
        if flashing:
            spots = np.array(
                [
                    e["position"][:2]
                    if e.get("position")
                    else self.x[r, self.run.column(int(e["agent"])), :2]
                    for r, e in flashing
                ],
                dtype=float,
            )
            self.flash2d.set_offsets(spots)
            last = flashing[-1][1]
            self.caption.set_text(
                f"goal: agent {last['agent']} at {last['point']} "
                f"{{{', '.join(last['services'])}}} (turn {last['turn']})"
            )
        else:
            self.flash2d.set_offsets(np.empty((0, 2)))
            self.caption.set_text("")
        who = ", ".join(f"agent {a}" for a in active) or "none"
        self.clock.set_text(f"t = {self.t[row]:7.1f} s   active: {who}")
        canvas = self.fig.canvas
        canvas.restore_region(self.background)
        for artist in self.moving_2d:
            self.top.draw_artist(artist)
        for artist in self.moving_3d:
            artist.do_3d_projection()  # the view is fixed: the projection of the first draw holds
            self.view.draw_artist(artist)
        for artist in self.moving_fig:
            self.fig.draw_artist(artist)
        return np.asarray(canvas.buffer_rgba())

    def close(self) -> None:
        self.plt.close(self.fig)


def _ffmpeg(path: Path, width: int, height: int, fps: int) -> subprocess.Popen[bytes]:
    exe = shutil.which("ffmpeg")
    assert exe is not None
    return subprocess.Popen(
        [
            exe,
            "-y",
            "-loglevel",
            "error",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgba",
            "-s",
            f"{width}x{height}",
            "-r",
            str(fps),
            "-i",
            "-",
            "-an",
            "-vcodec",
            "libx264",
            "-preset",
            "veryfast",
            "-crf",
            "28",
            "-pix_fmt",
            "yuv420p",
            "-movflags",
            "+faststart",
            str(path),
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )


def animate_run(
    run_dir: str | Path, out_dir: str | Path | None = None, use_ffmpeg: bool | None = None
) -> Animation:
    """Write the animation of `run_dir` (see the module doc); RunDirError when a file is missing,
    OSError when ffmpeg fails (its message)."""
    from PIL import Image

    run = load_run(run_dir)
    out = Path(out_dir) if out_dir is not None else Path(run_dir) / "plots"
    out.mkdir(parents=True, exist_ok=True)
    video = shutil.which("ffmpeg") is not None if use_ffmpeg is None else use_ffmpeg
    fps = FPS if video else GIF_FPS
    rows = frame_rows(np.asarray(run.trajectory["time"], dtype=float), fps, MAX_SECONDS)
    # even pixel sizes (yuv420p): 10 x 5 in at 80 dpi = 800 x 400
    drawer = _Drawer(run, (10.0, 5.0) if video else (8.0, 4.0), 80 if video else 70)
    poster = out / "team_poster.png"
    try:
        if video:
            path = out / "team.mp4"
            first = drawer.draw(0, rows)
            height, width = first.shape[:2]
            proc = _ffmpeg(path, width, height, fps)
            assert proc.stdin is not None
            proc.stdin.write(first.tobytes())
            last = first
            for n in range(1, len(rows)):
                last = drawer.draw(n, rows)
                proc.stdin.write(last.tobytes())
            proc.stdin.close()
            err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
            if proc.wait() != 0:
                raise OSError(f"ffmpeg failed writing {path}: {err.strip()[-300:]}")
            gif = out / "team.gif"
            gif.unlink(missing_ok=True)
        else:
            path = out / "team.gif"
            frames = []
            for n in range(len(rows)):
                last = drawer.draw(n, rows)
                frames.append(Image.fromarray(last).convert("RGB").quantize(colors=64))
            frames[0].save(
                path,
                save_all=True,
                append_images=frames[1:],
                duration=int(1000 / fps),
                loop=0,
                optimize=False,
            )
            (out / "team.mp4").unlink(missing_ok=True)
        Image.fromarray(last).convert("RGB").save(poster)
    finally:
        drawer.close()
    t = np.asarray(run.trajectory["time"], dtype=float)
    seconds = len(rows) / fps
    return Animation(path, poster, len(rows), seconds, float(t[-1] - t[0]) / seconds if seconds else 0.0)
