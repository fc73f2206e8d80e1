"""The campaign's progress line (`ltl_coord_cli.campaign.progress`) on a clock of the test's own:
what it says (done / total, runs per minute, violations, ETA) and when (every 2 s on a terminal,
redrawn in place; once a minute into a log)."""

from __future__ import annotations

import io

from ltl_coord_cli.campaign.progress import LOG_PERIOD, TTY_PERIOD, Progress


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_the_line_counts_rate_violations_and_eta():
    clock = Clock()
    p = Progress(100, 0, stream=io.StringIO(), clock=clock)
    for k in range(10):
        p.run_finished(violated=k == 3, error=k == 7)
    clock.now += 30.0  # 10 runs in 30 s: 20 runs/min; 90 left: 4.5 min
    assert p.line() == "campaign: 10 / 100 runs, 20.0 runs/min, 1 violating, 1 errors, ETA 4 min 30 s"
    p.workers = 3
    assert p.line().endswith("1 errors, 3 workers, ETA 4 min 30 s")


def test_a_resumed_campaign_counts_what_it_holds_but_rates_only_this_session():
    clock = Clock()
    p = Progress(50, 40, violations=2, stream=io.StringIO(), clock=clock)
    p.run_finished(False, False)
    clock.now += 6.0  # 1 run in 6 s: 10 runs/min; 9 left: 54 s
    assert p.line() == "campaign: 41 / 50 runs, 10.0 runs/min, 2 violating, 0 errors, ETA 54 s"


def test_into_a_log_one_line_a_minute():
    clock = Clock()
    log = io.StringIO()
    p = Progress(10, 0, stream=log, clock=clock)
    for _ in range(int(LOG_PERIOD) - 1):
        clock.now += 1.0
        p.tick()
    assert log.getvalue() == ""
    clock.now += 1.0
    p.tick()
    p.say("campaign: run 4 (...): collision")
    assert log.getvalue().splitlines() == [
        "campaign: 0 / 10 runs, 0.0 runs/min, 0 violating, 0 errors, ETA n/a",
        "campaign: run 4 (...): collision",
    ]


def test_on_a_terminal_redrawn_in_place_every_two_seconds():
    clock = Clock()
    term = Terminal()
    p = Progress(10, 0, stream=term, clock=clock)
    steps = 0
    while term.getvalue().count("\r") < 3:
        clock.now += 0.5
        steps += 1
        p.tick()
    assert steps == 3 * int(TTY_PERIOD / 0.5)
    assert "\n" not in term.getvalue()  # one line, drawn over itself
    p.say("campaign: run 1 (...): collision")  # a line of its own: the progress line erased first
    assert term.getvalue().endswith("\r\x1b[Kcampaign: run 1 (...): collision\n")
    p.close()
    assert term.getvalue().endswith("ETA n/a\n")
