"""How a run's record stays under a size bound: which exchanges trajectory.npz keeps, and the exact
per-window extremes that stand for the rows it leaves out.

A run of `steps` periods T records steps + 1 exchanges (more if holds were shortened). When they
would take more than `max_bytes`, the record keeps every exchange before `full_until` (about half
of the budget: the run's start at full rate) and after it only the exchanges at multiples of the
window W = stride T, the goal events' exchanges and the last one. The stride is the smallest that
keeps the rest within the budget, so a run of any length stays under it (shortened holds before
`full_until` and event rows add a few rows; 1 % of the budget is kept for them).

For every window [j W, (j + 1) W) of the whole run the record holds what the invariant monitor saw
in it, at every integration sub-step (`monitors.InvariantMonitor.take_window`): the smallest
clearance, the largest initial-edge ratio, and the largest |a_hat_i| of its exchanges, so the
run's headline figures remain checkable from the file (`ltl-coord check`) and nothing claims more
than was recorded. summary.json's `record` says how (`RecordPlan.to_json`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

RECORD_MAX_BYTES = 256 * 1024 * 1024
"""Default bound on trajectory.npz [bytes]: the 1000 s paper run (61 MB) is kept whole."""
WINDOW_BYTES = 32  # [bytes] per window: start time and three extremes, float64 each
MIN_BUDGET_ROWS = 64  # a smaller budget could not keep even a coarse record
EVENT_RESERVE = 0.01  # fraction of the budget kept for goal-event rows and shortened holds


@dataclass(frozen=True)
class RecordPlan:
    """Which exchanges the record keeps (module doc)."""

    max_bytes: int | None  # the bound [bytes]; None: every exchange
    row_bytes: int  # bytes of one exchange's row
    stride: int  # W / T; 1: every exchange kept
    window_ns: int  # W [ns]
    full_until_ns: int  # every exchange before this time is kept [ns]

    @property
    def decimated(self) -> bool:
        return self.stride > 1

    def keeps(self, t_ns: int) -> bool:
        """Whether the exchange at `t_ns` is kept by the time rule (events and the last row aside)."""
        return t_ns < self.full_until_ns or t_ns % self.window_ns == 0

    def to_json(self, rows: int, windows: int) -> dict[str, object]:
        """summary.json's `record`: `rows` exchanges and `windows` windows written."""
        return {
            "decimated": self.decimated,
            "max_bytes": self.max_bytes,
            "rows": rows,
            "stride": self.stride,
            "window": self.window_ns / 1e9,
            "full_rate_until": self.full_until_ns / 1e9 if self.decimated else None,
            "windows": windows,
        }


def plan_record(steps: int, period_ns: int, row_bytes: int, max_bytes: int | None) -> RecordPlan:
    """The plan for a run of `steps` periods of `period_ns` whose rows take `row_bytes` each."""
    everything = RecordPlan(max_bytes, row_bytes, 1, period_ns, (steps + 1) * period_ns)
    if max_bytes is None or (steps + 1) * row_bytes <= max_bytes:
        return everything
    budget = max_bytes // (row_bytes + WINDOW_BYTES)
    if budget < MIN_BUDGET_ROWS:
        raise ValueError(
            f"a record bound of {max_bytes} bytes holds {budget} rows of {row_bytes} bytes; "
            f"at least {MIN_BUDGET_ROWS} are needed"
        )
    full = budget // 2
    rest = max(1, math.floor((budget - full) * (1.0 - EVENT_RESERVE)))
    stride = max(2, math.ceil((steps - full) / rest))
    full_until = (full // stride) * stride * period_ns
    return RecordPlan(max_bytes, row_bytes, stride, stride * period_ns, full_until)
