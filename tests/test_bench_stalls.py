"""`ltl-coord bench stalls`: its schedule of random stalls (the runs themselves are the benchmark's;
the stall faults have their own integration tests in test_faults_stall.py)."""

from __future__ import annotations

import itertools
import re

from ltl_coord_cli.bench.stalls import ALL_EVERY, GAP_MIN, STALL_MAX, STALL_MIN, schedule
from ltl_coord_cli.launch.fault_spec import Stall, check_faults, parse_fault
from ltl_coord_cli.main import main


def test_the_schedule_is_50_stalls_one_after_the_other_a_few_of_all_agents():
    ids = [1, 2, 3, 4, 5]
    specs, duration = schedule(ids, 50, seed=7)
    faults = [parse_fault(s) for s in specs]
    assert len(faults) == 50 and all(isinstance(f, Stall) for f in faults)
    check_faults(faults, ids, 10.0)
    every = [f for f in faults if f.agent_ids is None]
    assert len(every) == 50 // ALL_EVERY
    assert all(STALL_MIN <= f.duration <= STALL_MAX + 0.005 for f in faults)
    for a, b in itertools.pairwise(faults):  # no overlap: the next starts after the last one ended
        assert b.at >= a.at + a.duration + GAP_MIN - 0.02
    assert duration >= faults[-1].at + faults[-1].duration
    assert schedule(ids, 50, seed=7) == (specs, duration)  # the seed decides everything


def test_the_bench_is_a_kind_of_ltl_coord_bench(capsys):
    try:
        main(["bench", "stalls", "--help"])
    except SystemExit as exc:
        assert exc.code == 0
    out = capsys.readouterr().out
    assert re.search(r"--stalls N", out) and "--rule" in out
