"""The run's progress line on stderr while a distributed team runs."""

from __future__ import annotations

import time
from typing import IO, TYPE_CHECKING

from ltl_coord_core.sim.overload import SHARE_THRESHOLD

if TYPE_CHECKING:
    from ltl_coord_msgs.msg import MonitorStatus


class Progress:
    """One rewritten line on a TTY, a plain line every few seconds otherwise; in realtime the
    shares of late and missing commands over the last seconds (from `/monitor`) and a warning line
    (also with `--quiet`) whenever the missing share crosses the overload threshold."""

    def __init__(self, stream: IO[str], duration: float, enabled: bool, rate: float | None = None) -> None:
        self.stream = stream
        self.duration = duration
        self.enabled = enabled
        self.rate = rate  # realtime: the requested rate; None in lockstep
        self.threshold = SHARE_THRESHOLD
        self.above = False
        self.tty = stream.isatty()
        self.last = 0.0
        self.width = 0

    def _shares(self, monitor: MonitorStatus | None) -> str:
        if self.rate is None or monitor is None:
            return ""
        slowed = (
            f"  rate {monitor.rate:.3g} (asked {self.rate:g})"
            if monitor.rate < self.rate * (1 - 1e-9)
            else ""
        )
        return (
            f"  last {monitor.share_window:.0f} s: missing {monitor.missing_share:5.1%} "
            f"late {monitor.late_share:5.1%}{slowed}"
        )

    def warn(self, monitor: MonitorStatus | None) -> None:
        """A warning line when the missing share goes above the threshold (once per crossing)."""
        if self.rate is None or monitor is None:
            return
        above = monitor.missing_share > self.threshold
        if above and not self.above:
            who = ", ".join(f"agent_{a}" for a in monitor.slow_agents) or "no single agent"
            line = (
                f"run: warning: {monitor.missing_share:.1%} of the commands missing and "
                f"{monitor.late_share:.1%} late over the last {monitor.share_window:.1f} s "
                f"(above {self.threshold:.0%}; behind: {who}; rate {monitor.rate:.3g}, "
                f"{monitor.expired_commands} held commands expired so far)"
            )
            if self.tty and self.width:
                line = "\n" + line
                self.width = 0
            self.stream.write(line + "\n")
            self.stream.flush()
        self.above = above

    def show(
        self,
        sim_time: float,
        wall: float,
        events: dict,
        force: bool = False,
        monitor: MonitorStatus | None = None,
    ) -> None:
        self.warn(monitor)
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self.last < (0.5 if self.tty else 5.0):
            return
        self.last = now
        rtf = f"x{sim_time / wall:5.2f}" if wall >= 1.0 else "x  ---"
        last = "none"
        if events:
            e = events[max(events)]
            t = e.header.stamp.sec + e.header.stamp.nanosec * 1e-9
            last = f"turn {e.turn}: agent {e.agent_id} at {e.point} {{{','.join(e.services)}}} t={t:.2f}s"
        line = (
            f"run: t = {sim_time:8.2f} / {self.duration:g} s sim  {rtf} real time"
            f"{self._shares(monitor)}  goals {len(events)}  last: {last}"
        )
        if self.tty:
            pad = max(0, self.width - len(line))
            self.stream.write("\r" + line + " " * pad)
            self.width = len(line)
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def end(self) -> None:
        if self.enabled and self.tty and self.width:
            self.stream.write("\n")
            self.stream.flush()
