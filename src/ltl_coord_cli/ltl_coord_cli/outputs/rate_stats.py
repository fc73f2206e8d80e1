"""Message-rate statistics over a sliding window of arrival times (as `ros2 topic hz` prints them).

Plain Python, no rclpy: `topic hz` feeds it receipt times, tests feed it synthetic ones. Like
ros2topic's hz.py, the rate is 1 / mean interval over the last `window` intervals, and min, max
and the (population) standard deviation are of those intervals.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass


@dataclass(frozen=True)
class RateReport:
    rate: float  # [Hz]
    min_interval: float  # [s]
    max_interval: float  # [s]
    std_interval: float  # [s]
    window: int  # number of intervals the figures are over

    def format(self) -> str:
        return (
            f"average rate: {self.rate:.3f}\n"
            f"\tmin: {self.min_interval:.3f}s max: {self.max_interval:.3f}s "
            f"std dev: {self.std_interval:.5f}s window: {self.window}"
        )


class RateStats:
    """Arrival times in, rate figures out; keeps at most `window` intervals."""

    def __init__(self, window: int = 10000):
        if window < 1:
            raise ValueError(f"window must be at least 1 interval, got {window}")
        self.window = window
        self._intervals: deque[float] = deque(maxlen=window)
        self._last: float | None = None
        self.count = 0

    def add(self, stamp: float) -> None:
        """One message received at `stamp` [s] (monotonic clock)."""
        if self._last is not None:
            self._intervals.append(stamp - self._last)
        self._last = stamp
        self.count += 1

    def report(self) -> RateReport | None:
        """Figures over the window, or None before two messages (or if no time passed)."""
        n = len(self._intervals)
        if n == 0:
            return None
        mean = sum(self._intervals) / n
        if mean <= 0.0:
            return None
        var = sum((d - mean) ** 2 for d in self._intervals) / n
        return RateReport(1.0 / mean, min(self._intervals), max(self._intervals), math.sqrt(var), n)
