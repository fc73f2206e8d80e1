"""The Fast DDS comparison benchmarks' bookkeeping, on hand-made inputs: medians and ratios to the
default (`bench messaging --compare`), ready lines of the logs (`bench startup`), the RTPS port
split of `--syscalls`. No ROS processes."""

from __future__ import annotations

import pytest

from ltl_coord_cli.bench.messaging import _is_discovery_port, summarize
from ltl_coord_cli.bench.startup import _ready_times


def _rec(variant: str, sps: float | None, executor: str = "events") -> dict:
    r = {"variant": variant, "transport": variant, "executor": executor, "traffic": "minimal"}
    r.update(serialization="raw", ok=sps is not None)
    if sps is not None:
        r["steps_per_second"] = sps
    return r


def test_summary_medians_and_ratio_to_the_default_of_the_same_executor():
    rows = summarize(
        [
            _rec("default", 600.0),
            _rec("async", 250.0),
            _rec("default", 400.0),
            _rec("async", None),  # a failed run: counted, not in the median
            _rec("default", 500.0),
            _rec("async", 350.0),
            _rec("default", 100.0, "single"),
        ]
    )
    by = {(r["variant"], r["executor"]): r for r in rows}
    assert by["default", "events"]["steps_per_second"] == 500.0  # median of 400, 500, 600
    assert by["async", "events"]["steps_per_second"] == 300.0  # median of 250, 350
    assert by["async", "events"]["failed"] == 1 and by["async", "events"]["runs"] == 3
    assert by["async", "events"]["vs_default"] == pytest.approx(0.6)
    assert by["default", "single"]["vs_default"] == pytest.approx(1.0)


def test_rtps_port_split():
    # domain 7: PB + DG * 7 = 9150; metatraffic multicast 9150, unicast 9160 + 2p; user 9151, 9161 + 2p
    assert _is_discovery_port(9150) and _is_discovery_port(9160) and _is_discovery_port(9164)
    assert not _is_discovery_port(9151) and not _is_discovery_port(9161) and not _is_discovery_port(9165)


def test_ready_lines(tmp_path):
    (tmp_path / "simulator.log").write_text(
        "[INFO] [1700000000.500000000] [simulator]: scenario paper, waiting for /simulator/start\n"
        "[INFO] [1700000003.000000000] [simulator]: every agent is matched: time starts\n"
    )
    (tmp_path / "agent_1.log").write_text(
        "[INFO] [1700000001.250000000] [agent_1.agent]: agent 1 (priority 1) task 'F a': plan prefix [a]\n"
    )
    (tmp_path / "agent_2.log").write_text("[WARN] [1700000002.000000000] [agent_2.agent]: something else\n")
    assert _ready_times(tmp_path) == {"simulator": 1700000000.5, "agent_1": 1700000001.25}
