"""The realtime budget: how many control steps per second this machine serves the team, measured by
a short lockstep run of the same team on the ROS backend before a realtime run, and the highest
`--rate` allowed from it.

Lockstep is the fastest the team can go: a step is integrated as soon as every agent answered, so
its steps/s is one over the mean round trip (simulator -> every agent -> simulator). Realtime needs
more than the mean: each answer must arrive within the period (the simulator's tick comes at the
step's due time), on time for almost every step, so the round trip's tail counts. `HEADROOM` is the
fraction of the lockstep steps/s a realtime rate may ask for.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

# Steps of the calibration run: long enough that the first, slower steps (caches, first messages
# of each topic) are a small part, short next to the processes' start-up.
CALIBRATION_STEPS = 300
# [1] share of the lockstep steps/s a realtime rate may use: answers within the period for
# (nearly) every step on a loaded machine, and the calibration's own noise
HEADROOM = 0.5


@dataclass(frozen=True)
class Budget:
    """What the calibration measured: `steps_per_second` [1/s] in lockstep over `steps` steps of
    period `period` [s]; `wall` [s] the whole calibration took (start-up included)."""

    steps_per_second: float
    steps: int
    period: float
    wall: float

    @property
    def measured_rate(self) -> float:
        """[1] sim seconds per wall second the lockstep run achieved."""
        return self.steps_per_second * self.period

    @property
    def max_rate(self) -> float:
        """[1] the highest realtime rate allowed: `HEADROOM` of the measured one."""
        return HEADROOM * self.measured_rate


class CalibrationError(RuntimeError):
    """The calibration run did not complete (its cause in the message)."""


def calibrate(options, period: float) -> Budget:
    """Run `CALIBRATION_STEPS` lockstep steps of `options`' team (an `orchestrate.RunOptions`;
    no faults, no recording, no progress, no live view, and on virtual hosts no packet loss) in a
    scratch directory; its steps/s. Loss is left out because lockstep waits for every lost
    datagram's resend and realtime does not: what it costs realtime are late and missing
    commands, which the run counts, not a lower budget."""
    from ltl_coord_cli.launch.orchestrate import run_distributed
    from ltl_coord_core.exit_codes import ExitCode
    from ltl_coord_core.sim import rundir

    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="ltl-coord-calibration-") as scratch:
        out = Path(scratch)
        calib = replace(
            options,
            out_dir=out,
            mode="lockstep",
            duration=CALIBRATION_STEPS * period,
            progress=False,
            record=False,
            faults=(),
            event_faults="",
            foxglove=None,
            loss=0.0,
        )
        outcome = run_distributed(calib)
        if outcome.exit_code == ExitCode.INTERRUPTED:
            raise KeyboardInterrupt
        if outcome.cause or outcome.exit_code != 0 or not (out / rundir.SUMMARY_FILE).exists():
            raise CalibrationError(outcome.cause or f"exit code {outcome.exit_code}")
        summary = rundir.read_summary(out)
    sps = summary.get("steps_per_second")
    if not sps or summary.get("steps", 0) < CALIBRATION_STEPS:
        raise CalibrationError(f"{summary.get('steps')} of {CALIBRATION_STEPS} steps integrated")
    return Budget(float(sps), int(summary["steps"]), period, time.monotonic() - t0)


def refusal(rate: float, budget: Budget) -> str | None:
    """The one-line refusal of a `rate` [1] above the budget, or None when it fits."""
    if rate <= budget.max_rate:
        return None
    return (
        f"--rate {rate:g} needs {rate / budget.period:.0f} steps/s, but this machine served "
        f"{budget.steps_per_second:.0f} steps/s of this team in lockstep "
        f"(rate {budget.measured_rate:.2f}, {budget.steps} calibration steps): the highest --rate it "
        f"can hold is {budget.max_rate:.2f} "
        f"({HEADROOM:.0%} of that); --force-rate runs anyway"
    )
