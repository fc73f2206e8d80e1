"""What `ltl-coord run` tells the user about realtime overload without starting a team: the refusal
line of a rate above the calibrated budget (`ltl_coord_cli.launch.rate_budget`), the progress line's
late/missing shares and the warning line when the missing share crosses 5% (`launch.progress.Progress`
fed MonitorStatus messages), and the flags that need realtime mode."""

from __future__ import annotations

import io

import pytest

from ltl_coord_cli.launch.progress import Progress
from ltl_coord_cli.launch.rate_budget import HEADROOM, Budget, refusal
from ltl_coord_cli.main import main
from ltl_coord_msgs.msg import MonitorStatus


def test_budget_figures():
    b = Budget(steps_per_second=160.0, steps=300, period=0.01, wall=9.0)
    assert b.measured_rate == pytest.approx(1.6)  # 160 steps/s x 0.01 s
    assert b.max_rate == pytest.approx(HEADROOM * 1.6)


def test_refusal_names_the_rate_and_the_highest_measured():
    b = Budget(steps_per_second=160.0, steps=300, period=0.01, wall=9.0)
    assert refusal(0.8, b) is None  # exactly half of 1.6
    text = refusal(4.0, b)
    assert text is not None and "\n" not in text
    assert text.startswith("--rate 4 needs 400 steps/s, but this machine served 160 steps/s")
    assert "the highest --rate it can hold is 0.80" in text and "--force-rate" in text


def _monitor(missing: float, late: float, rate: float = 4.0, slow=(3, 4)) -> MonitorStatus:
    return MonitorStatus(
        missing_share=missing,
        late_share=late,
        share_window=2.0,
        rate=rate,
        slow_agents=list(slow),
        expired_commands=17,
    )


def test_progress_line_shows_the_shares_and_a_lowered_rate():
    out = io.StringIO()
    p = Progress(out, 160.0, True, rate=4.0)
    p.show(10.0, 5.0, {}, force=True, monitor=_monitor(0.012, 0.004))
    p.show(12.0, 6.0, {}, force=True, monitor=_monitor(0.01, 0.0, rate=1.5))
    first, second = out.getvalue().splitlines()
    assert "last 2 s: missing  1.2% late  0.4%" in first and "rate" not in first.split("real time")[1]
    assert "rate 1.5 (asked 4)" in second


def test_warning_once_per_crossing_of_five_percent():
    out = io.StringIO()
    p = Progress(out, 160.0, True, rate=4.0)
    for missing in (0.01, 0.049, 0.2, 0.3, 0.04, 0.06):
        p.show(1.0, 1.0, {}, force=True, monitor=_monitor(missing, missing / 2))
    warnings = [ln for ln in out.getvalue().splitlines() if ln.startswith("run: warning:")]
    assert len(warnings) == 2  # at 0.2 (first crossing) and at 0.06 (after falling back to 0.04)
    assert warnings[0].startswith(
        "run: warning: 20.0% of the commands missing and 10.0% late over the "
        "last 2.0 s (above 5%; behind: agent_3, agent_4; rate 4"
    )
    assert "17 held commands expired" in warnings[0]


def test_warning_also_without_progress_lines():
    out = io.StringIO()
    p = Progress(out, 160.0, False, rate=4.0)  # --quiet
    p.show(1.0, 1.0, {}, force=True, monitor=_monitor(0.5, 0.1))
    assert out.getvalue().startswith("run: warning: 50.0% of the commands missing")


def test_lockstep_progress_has_no_shares():
    out = io.StringIO()
    p = Progress(out, 160.0, True, rate=None)
    p.show(1.0, 1.0, {}, force=True, monitor=_monitor(0.5, 0.1))
    assert "missing" not in out.getvalue()


@pytest.mark.parametrize(
    "args, flag",
    [
        (["--force-rate"], "--force-rate"),
        (["--on-overload", "stop"], "--on-overload"),
        (["--held-age", "0.5"], "--held-age"),
        (["--backend", "inprocess", "--mode", "realtime", "--force-rate"], "--force-rate"),
    ],
)
def test_realtime_flags_need_realtime_mode(args, flag, capsys):
    assert main(["run", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"ltl-coord run: error: {flag} needs --mode realtime (ros backend)"


@pytest.mark.parametrize("value", ["-0.1", "nan", "2e6"])
def test_held_age_outside_the_parameter_range(value, capsys):
    assert main(["run", "--mode", "realtime", "--held-age", value, "--duration", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"ltl-coord run: error: --held-age must be between 0 and 1e+06 s, got {float(value):g}"


def test_rate_above_the_parameter_range(capsys):
    assert main(["run", "--mode", "realtime", "--rate", "5000", "--force-rate", "--duration", "1"]) == 2
    assert "--rate must be a positive number up to 1000, got 5000" in capsys.readouterr().err
