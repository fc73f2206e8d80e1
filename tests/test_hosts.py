"""A team across virtual hosts (`ltl_coord_cli.launch.hosts`, `ltl-coord run --hosts netns`): every node in
its own network namespace with a private /dev/shm, UDP over a bridge, packet loss by nftables.

Independent references: the announced locators are read off the wire by a parser of the RTPS
specification (tests/rtps_sniffer.py, not Fast DDS); the shared-memory check lists each node's own
/dev/shm through /proc/<pid>/root; the lockstep runs are compared with the in-process run, which
no network is part of; the namespaces left are read from /run/netns by `ip netns list`.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

from cli_run import start_run, wait_for_start
from ltl_coord_cli.errors import CliError
from ltl_coord_cli.launch import hosts as vhosts
from ltl_coord_core.sim import rundir
from ltl_coord_core.sim.inprocess import run_inprocess

REASON = vhosts.unsupported(need_nft=True)
pytestmark = [pytest.mark.integration, pytest.mark.skipif(REASON is not None, reason=REASON or "")]

ROOT = Path(__file__).resolve().parent.parent
# [s] sim: 3000 lockstep steps, every per-step message over the links; at about 300 steps/s the
# run outlasts the sniffer's 4 s after the start
DURATION = 30.0
LOSS_DURATION = 10.0  # [s] sim: at 5 % loss the steps that lost a datagram wait for its resend
TRAJECTORY_KEYS = ("x", "v", "u", "a_hat", "mode", "kappa", "plan_index")
FAST_EVENTS = ROOT / "tests" / "data" / "fast_events.yaml"  # goal events every ~0.6 s sim
FAST_DURATION = 6.0  # [s] sim
FAST_WIDE = ROOT / "tests" / "data" / "fast_events_wide.yaml"  # d_con 8 m, no gravity
SNIFF_SECONDS = 4.0  # [s] wall: longer than the 3 s period of the participants' announcements


def _netns_names() -> set[str]:
    out = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True, check=True).stdout
    return {line.split()[0] for line in out.splitlines() if line.strip()}


def _ours(pid: int) -> set[str]:
    return {n for n in _netns_names() if n.startswith(f"{vhosts.NAME_PREFIX}{pid}-")}


def _dead_pid() -> int:
    proc = subprocess.Popen(["true"])
    proc.wait()
    return proc.pid


@pytest.fixture(scope="module")
def reference(scenario, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("reference") / "run"
    run_inprocess(scenario, duration=DURATION, out_dir=out)
    return out


def _assert_same_run(out: Path, reference: Path) -> None:
    assert rundir.read_events(out) == rundir.read_events(reference)
    traj, ref = rundir.read_trajectory(out), rundir.read_trajectory(reference)

    for key in TRAJECTORY_KEYS:
        np.testing.assert_array_equal(traj[key], ref[key], err_msg=key)
    summary = rundir.read_summary(out)
    assert summary["ok"] and summary["backend"] == "ros" and not summary["stop_reason"]


def test_the_plan_names_every_host_in_the_benchmarking_range():
    plan = vhosts.NetworkPlan.for_nodes(["simulator", "agent_1", "observer"], run_id="7-abc")
    assert plan.switch == "ltlc-7-abc-switch"
    assert [h.netns for h in plan.hosts] == [
        "ltlc-7-abc-simulator",
        "ltlc-7-abc-agent_1",
        "ltlc-7-abc-observer",
    ]
    assert [h.address for h in plan.hosts] == ["198.18.0.1", "198.18.0.2", "198.18.0.3"]
    assert plan.static_peers() == "198.18.0.1;198.18.0.2;198.18.0.3"


def test_a_set_up_failing_half_way_removes_what_it_made():
    plan = vhosts.NetworkPlan.for_nodes(["a", "b", "c"])
    subprocess.run(["ip", "netns", "add", plan.host("b").netns], check=True)  # "b" cannot be made
    try:
        with pytest.raises(CliError, match="ip netns add"), vhosts.VirtualHosts(plan):
            pass
        assert _ours(os.getpid()) == {plan.host("b").netns}
    finally:
        subprocess.run(["ip", "netns", "del", plan.host("b").netns], check=True)


def test_leftovers_of_dead_runs_are_removed_and_live_ones_kept():
    dead = f"{vhosts.NAME_PREFIX}{_dead_pid()}-0badc0-simulator"
    live = f"{vhosts.NAME_PREFIX}{os.getpid()}-0badc0-simulator"
    for name in (dead, live):
        subprocess.run(["ip", "netns", "add", name], check=True)
    try:
        removed = vhosts.remove_leftovers()
        assert dead in removed and live not in removed
        assert live in _netns_names() and dead not in _netns_names()
    finally:
        for name in (dead, live):
            subprocess.run(["ip", "netns", "del", name], capture_output=True)


def test_loss_rules_drop_udp_both_ways():
    assert "meta l4proto udp numgen random mod 100 < 5 drop" in vhosts.loss_rules(5)
    assert vhosts.loss_rules(5).count("drop") == 2
    assert "drop" not in vhosts.loss_rules(0)


RUN_TIMEOUT = 300.0  # [s] wall: a generous bound on a short run over the links


def _run_cli(out: Path, *args: str, while_running=None, nodes: int = 6) -> tuple[subprocess.Popen, str, str]:
    """`ltl-coord run --hosts netns ARGS` in its own process (as a user runs it: a process that
    created a participant on the host's own network before cannot discover the team's), with
    `while_running(cli, children)` called once time has started (and its `nodes` nodes exist);
    returns the finished process, its standard output and its standard error."""
    cli = start_run("--hosts", "netns", "--out", str(out), "--no-plot", "--quiet", *args)
    try:
        if while_running is not None:
            children = wait_for_start(cli, out, count=nodes)
            while_running(cli, children)
        stdout, stderr = cli.communicate(timeout=RUN_TIMEOUT)
    finally:
        if cli.poll() is None:
            cli.kill()
            cli.communicate()
    return cli, stdout, stderr


class IsolationProbe:
    """While the run is on: every participant's announcements from the bridge, and the Fast DDS
    files in each node's own /dev/shm."""

    def __init__(self) -> None:
        self.announced: dict[str, dict] = {}
        self.shm: dict[str, list[str]] = {}
        self.shm_private: dict[str, bool] = {}

    def __call__(self, cli: subprocess.Popen, children: list[psutil.Process]) -> None:
        # the nodes' /dev/shm first, at the start, then the announcements while the run goes on
        host_shm = os.stat("/dev/shm").st_dev
        for c in children:
            # the snapshot also holds short-lived helpers of the host wrapper (mount, sh) that may
            # be gone by now; the nodes live until the run ends
            try:
                if "python" not in c.name():
                    continue
                shm = Path(f"/proc/{c.pid}/root/dev/shm")
                names = sorted(p.name for p in shm.iterdir())
                private = os.stat(shm).st_dev != host_shm
            except (psutil.NoSuchProcess, FileNotFoundError, ProcessLookupError):
                continue
            self.shm[str(c.pid)] = names
            self.shm_private[str(c.pid)] = private
        switch = next(n for n in _ours(cli.pid) if n.endswith("-switch"))
        sniff = subprocess.run(
            [
                "ip",
                "netns",
                "exec",
                switch,
                sys.executable,
                str(ROOT / "tests" / "rtps_sniffer.py"),
                vhosts.BRIDGE,
                str(SNIFF_SECONDS),
            ],
            capture_output=True,
            text=True,
            check=True,
        )
        self.announced = json.loads(sniff.stdout)


def test_netns_lockstep_run_is_isolated_and_equals_the_inprocess_run(scenario, reference, tmp_path):
    out = tmp_path / "run"
    probe = IsolationProbe()
    cli, _, stderr = _run_cli(out, "--duration", f"{DURATION:g}", while_running=probe)
    assert cli.returncode == 0, stderr
    _assert_same_run(out, reference)
    plan_addresses = {f"{vhosts.SUBNET}.{i + 1}" for i in range(len(scenario.agents) + 2)}
    # simulator, every agent and the observer: each announces only UDPv4 locators; its unicast
    # ones carry the address its datagrams come from, which is its own host's
    assert len(probe.announced) == len(scenario.agents) + 2, probe.announced
    for prefix, entry in probe.announced.items():
        assert len(entry["sources"]) == 1 and entry["sources"][0] in plan_addresses, (prefix, entry)
        assert entry["locators"] and all(loc["kind"] == 1 for loc in entry["locators"]), (prefix, entry)
        unicast = {loc["address"] for loc in entry["locators"] if loc["pid"].endswith("unicast")}
        assert unicast == set(entry["sources"]), (prefix, entry)
    sources = [e["sources"][0] for e in probe.announced.values()]
    assert len(set(sources)) == len(sources)  # one participant per host
    # each node: a /dev/shm of its own, no Fast DDS segment in it
    assert len(probe.shm) == len(scenario.agents) + 1 and all(probe.shm_private.values()), probe.shm_private
    assert all(
        not any(n.startswith(("fastrtps_", "fast_datasharing")) for n in names)
        for names in probe.shm.values()
    ), probe.shm
    assert _ours(cli.pid) == set()  # torn down


@pytest.fixture(scope="module")
def short_reference(scenario, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("reference") / "run"
    run_inprocess(scenario, duration=LOSS_DURATION, out_dir=out)
    return out


def test_netns_lockstep_run_with_5_percent_loss_equals_the_inprocess_run(scenario, short_reference, tmp_path):
    out = tmp_path / "run"
    cli, _, stderr = _run_cli(out, "--duration", f"{LOSS_DURATION:g}", "--loss", "5")
    assert cli.returncode == 0, stderr
    _assert_same_run(out, short_reference)
    assert _ours(cli.pid) == set()


def _active_and_passive_at(reference: Path, t: float) -> tuple[int, int]:
    """From the in-process run: the agent active at sim time t, and another one (passive then)."""
    traj = rundir.read_trajectory(reference)
    k = round(t / 0.01)
    ids = [int(a) for a in traj["agent_ids"]]
    active = [ids[r] for r in range(len(ids)) if traj["mode"][k, r] == 1]
    assert len(active) == 1, active
    return active[0], next(a for a in ids if a != active[0])


def test_netns_lockstep_partitions_of_the_active_and_of_a_passive_agent_wait_and_resume(
    scenario, short_reference, tmp_path
):
    """Each agent's link cut for 2 s (every datagram dropped, both ways): the team waits for the
    cut-off agent's command (2 s is inside the 10 s step timeout), the reliable topics deliver
    what was held back once the link is back, and the run is the in-process one."""
    active, passive = _active_and_passive_at(short_reference, 2.0)
    out = tmp_path / "run"
    cli, stdout, stderr = _run_cli(
        out,
        "--duration",
        f"{LOSS_DURATION:g}",
        "--fault",
        f"partition:{active}@2,for:2",
        "--fault",
        f"partition:{passive}@5,for:2",
    )
    assert cli.returncode == 0, stderr
    _assert_same_run(out, short_reference)
    summary = rundir.read_summary(out)
    assert summary["timed_out_agents"] == [] and summary["event_conflicts"] == 0
    for agent, at in ((active, 2), (passive, 5)):
        assert f"fault partition:{agent}@{at},for:2: agent_{agent}'s link cut at t = " in stdout, stdout
        back = re.search(
            rf"fault partition:{agent}@{at},for:2: agent_{agent}'s link back \(0% loss\) ([\d.]+) s after",
            stdout,
        )
        assert back and float(back[1]) >= 2.0, stdout
    assert _ours(cli.pid) == set()


def test_netns_lockstep_under_a_discovery_server_with_a_partition_equals_the_inprocess_run(
    scenario, short_reference, tmp_path
):
    """The run's discovery server on the observer's host, the others its clients across the
    switch: the active agent cut off for 2 s, still the in-process run."""
    active, _passive = _active_and_passive_at(short_reference, 2.0)
    out = tmp_path / "run"
    cli, stdout, stderr = _run_cli(
        out,
        "--duration",
        f"{LOSS_DURATION:g}",
        "--discovery",
        "server",
        "--fault",
        f"partition:{active}@2,for:2",
    )
    assert cli.returncode == 0, stderr
    _assert_same_run(out, short_reference)
    assert f"agent_{active}'s link back (0% loss)" in stdout, stdout
    observer_address = f"{vhosts.SUBNET}.{len(scenario.agents) + 2}"
    assert f"UDPv4:[{observer_address}]:" in (out / "discovery_server.log").read_text()
    assert _ours(cli.pid) == set()


def test_netns_realtime_partitions_hold_the_cut_agent_passive_and_lose_no_event(tmp_path):
    """Realtime, the fast-events team with d_con 8 m and no gravity: agents 1 and 3 cut off for
    2 s each. The wall clock goes on: the cut agent's commands are missing, its held command
    expires after held_age_max and it brakes on its failsafe law (passive); when its turn comes the
    team waits for its goal. After each heal it gets every event it missed (reliable,
    transient-local): at the end every agent's kappa_i is the one the event count gives, and the
    turns went round in priority order."""
    out = tmp_path / "run"
    cli, stdout, stderr = _run_cli(
        out,
        str(FAST_WIDE),
        "--mode",
        "realtime",
        "--rate",
        "0.5",
        "--force-rate",
        "--duration",
        "8",
        "--fault",
        "partition:1@1,for:2",
        "--fault",
        "partition:3@4,for:2",
    )
    assert cli.returncode == 0, stderr
    s = rundir.read_summary(out)
    assert s["ok"] and not (s["collisions"] or s["connectivity_breaks"] or s["hybrid_violations"])
    assert s["timed_out_agents"] == [] and s["missing_commands"] > 0 and s["expired_commands"] > 0
    assert "agent_1's link back" in stdout and "agent_3's link back" in stdout, stdout
    events = rundir.read_events(out)
    assert [e["turn"] for e in events] == list(range(len(events))) and len(events) >= 4, events
    order = [e["agent"] for e in events]
    assert order == [(1, 2, 3)[i % 3] for i in range(len(order))], order
    traj = rundir.read_trajectory(out)
    # kappa_i in 1..N moves on by one per event (kappa mod N + 1). From t = 6 s (both links back
    # for a second of sim time or more), at every step 0.2 s or more after the newest event
    # every agent's kappa_i is the one the number of events so far gives
    times = [e["time"] for e in events]
    checked = 0
    for k in np.flatnonzero(traj["time"] >= 6.0):
        t = float(traj["time"][k])
        if any(t - 0.2 < te <= t for te in times):
            continue
        expected = sum(te <= t for te in times) % 3 + 1
        assert set(traj["kappa"][k].tolist()) == {expected}, (t, traj["kappa"][k], expected)
        checked += 1
    assert checked >= 50, checked
    print(
        f"realtime partitions: {len(events)} events, missing {s['missing_commands']}, "
        f"late {s['late_commands']}, expired {s['expired_commands']}, "
        f"kappa divergence {s['kappa_divergence']}, longest without an active agent "
        f"{s['longest_no_active_steps']} steps, real-time factor {s['real_time_factor']:.2f}"
    )
    assert _ours(cli.pid) == set()


@pytest.fixture(scope="module")
def fast_reference(tmp_path_factory) -> Path:
    from ltl_coord_core.scenario import load_scenario

    out = tmp_path_factory.mktemp("reference") / "run"
    run_inprocess(load_scenario(FAST_EVENTS), duration=FAST_DURATION, out_dir=out)
    return out


def test_netns_an_agent_host_started_again_5_s_later_gets_the_event_history(fast_reference, tmp_path):
    """A late joiner: an agent's process killed at t = 3 s (after several goal events of the
    fast-events team) and started on its host 5 s later; it rebuilds its hybrid state from the
    event history it receives over the links, and the run is the in-process one."""
    events = rundir.read_events(fast_reference)
    before = [e for e in events if e["time"] < 3.0]
    assert len(before) >= 3, events  # there is a history to receive
    late = 2
    out = tmp_path / "run"
    cli, stdout, stderr = _run_cli(
        out,
        str(FAST_EVENTS),
        "--duration",
        f"{FAST_DURATION:g}",
        "--fault",
        f"kill-agent:{late}@3,restart-after:5",
    )
    assert cli.returncode == 0, stderr
    _assert_same_run(out, fast_reference)
    assert f"agent_{late} started again" in stdout, stdout
    assert f"agent_{late} asked to resume" in (out / "simulator.log").read_text()
    assert _ours(cli.pid) == set()


REALTIME_DURATION = 40.0  # [s] sim: the paper scenario's first events, 4,000 steps per agent
RATE_TOLERANCE = 0.05  # [1] the real-time factor within 5 % of the requested rate 1


@pytest.fixture(scope="module")
def realtime_reference(scenario, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("reference") / "run"
    run_inprocess(scenario, duration=REALTIME_DURATION, out_dir=out)
    return out


def _realtime_run(out: Path, loss: float, *args: str) -> dict:
    cli, _, stderr = _run_cli(
        out,
        "--mode",
        "realtime",
        "--rate",
        "1",
        "--force-rate",  # the claim is rate 1 itself, not the rate the calibration would allow
        "--loss",
        f"{loss:g}",
        *args,
    )
    assert cli.returncode == 0, stderr
    assert _ours(cli.pid) == set()
    s = rundir.read_summary(out)
    assert s["ok"] and s["mode"] == "realtime", s["stop_reason"]
    assert not (s["collisions"] or s["connectivity_breaks"] or s["non_finite"] or s["hybrid_violations"])
    return s


def _observations_sent(s: dict) -> int:
    return sum(
        c["on_time"] + c["late"] + c["lost"] + c["skipped"] + c["open"]
        for c in s["answers_by_agent"].values()
    )


@pytest.mark.parametrize("loss", [5.0, 20.0])
def test_netns_realtime_over_lossy_links_holds_rate_1_and_counts_what_was_lost(scenario, loss, tmp_path):
    """Best-effort per-step traffic: a lost observation or command is not resent, the team goes on
    with the next sample on time, so the wall clock is kept. The losses are counted per agent
    from the step numbers, at the rate the links drop datagrams: each link drops `loss` % of the
    UDP datagrams each way, an observation and its command cross four such drops, so a sample is
    lost with probability 1 - (1 - p)^4 (binomial; 18.5 % at 5 %, 59 % at 20 %): the observation
    with q = 1 - (1 - p)^2, its command with (1 - q) q (told apart by the commands' count)."""
    load = os.getloadavg()[0]
    s = _realtime_run(tmp_path / "run", loss, "--duration", f"{REALTIME_DURATION:g}")
    # sim time over the simulator's steady (wall) clock from the start to the last step
    factor = s["real_time_factor"]
    assert s["sim_time"] == pytest.approx(REALTIME_DURATION)
    warnings = [
        line for line in (tmp_path / "run" / "simulator.log").read_text().splitlines() if "WARN" in line
    ]
    assert abs(factor - 1.0) <= RATE_TOLERANCE, (factor, s["rate_changes"], f"load {load:.1f}", warnings)
    assert s["slowdowns"] == 0 and s["rate_final"] == 1.0, warnings
    expected = 1.0 - (1.0 - loss / 100.0) ** 4
    q = 1.0 - (1.0 - loss / 100.0) ** 2
    sent = _observations_sent(s)
    assert sent >= len(scenario.agents) * s["steps"] * 0.9  # the agents were observed every step, about
    share = s["lost_samples"] / sent
    assert expected / 2 <= share <= expected * 2, (share, expected, s["answers_by_agent"])
    assert s["lost_samples"] == s["lost_observations"] + s["lost_commands"]
    for key, want in (("lost_observations", q), ("lost_commands", (1 - q) * q)):
        assert want / 2 <= s[key] / sent <= want * 2, (key, s[key] / sent, want, s["answers_by_agent"])
    for aid, counts in s["answers_by_agent"].items():
        assert counts["lost_observations"] > 0 and counts["lost_commands"] > 0, (aid, counts)
    print(
        f"realtime, {loss:g} % loss: real-time factor {factor:.3f}, lost {share:.1%} of {sent} "
        f"observations (binomial {expected:.1%}; observations {s['lost_observations'] / sent:.1%}, "
        f"binomial {q:.1%}; commands {s['lost_commands'] / sent:.1%}, binomial {(1 - q) * q:.1%}), late {s['late_commands']}, expired "
        f"{s['expired_commands']}, per agent {s['answers_by_agent']} (load {load:.1f} at the start)"
    )


def test_netns_realtime_without_loss_gives_the_events_and_invariants_of_the_inprocess_run(
    realtime_reference, tmp_path
):
    """0 % loss: the team reaches the same goals in the same turns as the in-process run (the
    realtime one may have one event fewer or more at the end: its timing is the wall clock's),
    every invariant holds in both, nothing is lost."""
    out = tmp_path / "run"
    s = _realtime_run(out, 0.0, "--duration", f"{REALTIME_DURATION:g}")
    ref = rundir.read_summary(realtime_reference)
    assert ref["ok"]

    def sequence(run: Path) -> list[tuple]:
        return [(e["turn"], e["agent"], e["point"]) for e in rundir.read_events(run)]

    got, expected = sequence(out), sequence(realtime_reference)
    # (the paper team reaches no goal in the first 40 s: both lists are empty then, and equal)
    assert abs(len(got) - len(expected)) <= 1, (got, expected)
    n = min(len(got), len(expected))
    assert got[:n] == expected[:n]
    assert s["lost_samples"] <= _observations_sent(s) * 0.01, s["answers_by_agent"]
    assert abs(s["real_time_factor"] - 1.0) <= RATE_TOLERANCE, (s["real_time_factor"], s["rate_changes"])


def test_netns_realtime_a_slow_agent_is_overload_and_slowed_for_also_over_a_lossy_link(scenario, tmp_path):
    """Agent 2's control step takes 3 periods (30 ms wall at rate 1), with 5 % loss on every link:
    its commands come late, which the overload rules tell from loss: the rate is lowered for it,
    the simulator's log says it was overload, and what it never answered is not counted lost."""
    out = tmp_path / "run"
    s = _realtime_run(out, 5.0, "--duration", "6", "--fault", "slow-agent:2,step:0.03")
    assert s["slowdowns"] >= 1 and s["rate_min"] < 1.0 / 3.0, s["rate_changes"]
    assert 2 in s["overloaded_agents"], s["overloaded_agents"]
    slow = s["answers_by_agent"]["2"]
    assert slow["late"] > 0 and slow["skipped"] > 0, slow
    log = (out / "simulator.log").read_text(errors="replace")
    assert re.search(
        r"agent_2[^\n]* behind \(\d+% of the team's commands missing, \d+% not lost on the link: overload\)",
        log,
    ), log[-3000:]


def test_a_sigkilled_run_leaves_namespaces_the_next_run_removes(tmp_path):
    out = tmp_path / "run"
    cli = start_run("--hosts", "netns", "--duration", "1000", "--out", str(out), "--no-plot", "--quiet")
    try:
        children = wait_for_start(cli, out)
        ours = _ours(cli.pid)
        assert len(ours) == 8  # the switch, the simulator, 5 agents, the observer
        os.kill(cli.pid, signal.SIGKILL)
        cli.communicate()
        # the nodes die with the orchestrator (their parent-death signal)
        psutil.wait_procs(children, timeout=30)
        assert _ours(cli.pid) == ours  # nothing removed them yet
        deadline = time.monotonic() + 30
        while not set(vhosts.remove_leftovers()) >= ours and _ours(cli.pid):
            assert time.monotonic() < deadline, _ours(cli.pid)
            time.sleep(0.2)
        assert _ours(cli.pid) == set()
    finally:
        if cli.poll() is None:
            cli.kill()
            cli.communicate()
        for name in _ours(cli.pid):
            subprocess.run(["ip", "netns", "del", name], capture_output=True)


def test_without_the_rights_the_cli_says_so_in_one_line(monkeypatch, capsys):
    from ltl_coord_cli import main

    monkeypatch.setattr(vhosts, "_capabilities", lambda: 0)
    code = main.main(["run", "--hosts", "netns", "--duration", "1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "CAP_NET_ADMIN" in err[0], err
