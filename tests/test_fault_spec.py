"""`--fault` specs of process faults (`ltl_coord_cli.launch.fault_spec`): the dataclasses they parse to and
the exact message of every error (each names the spec and the problem)."""

from __future__ import annotations

import pytest

from ltl_coord_cli.errors import CliError
from ltl_coord_cli.launch.fault_spec import (
    KillAgent,
    KillSimulator,
    Partition,
    SlowAgent,
    Stall,
    check_faults,
    parse_fault,
)

IDS = (1, 2, 3, 4, 5)


def test_kill_agent_without_and_with_restart():
    assert parse_fault("kill-agent:3@12.5") == KillAgent("kill-agent:3@12.5", 3, 12.5, None)
    assert parse_fault("kill-agent:1@0,restart-after:2") == KillAgent(
        "kill-agent:1@0,restart-after:2", 1, 0.0, 2.0
    )
    assert parse_fault(" kill-agent:2@1e1,restart-after:0.5 ") == KillAgent(
        "kill-agent:2@1e1,restart-after:0.5", 2, 10.0, 0.5
    )


def test_kill_sim():
    assert parse_fault("kill-sim@30") == KillSimulator("kill-sim@30", 30.0)


def test_faults_are_frozen_values():
    f = parse_fault("kill-sim@1")
    with pytest.raises(AttributeError):
        f.at = 2.0  # type: ignore[misc]
    assert hash(f) == hash(KillSimulator("kill-sim@1", 1.0))


@pytest.mark.parametrize(
    "spec, message",
    [
        ("kill-agent:3@-1", "--fault 'kill-agent:3@-1': time T must not be negative, got -1"),
        ("kill-sim@-0.5", "--fault 'kill-sim@-0.5': time T must not be negative, got -0.5"),
        ("kill-sim@soon", "--fault 'kill-sim@soon': time T 'soon' is not a number"),
        ("kill-sim@inf", "--fault 'kill-sim@inf': time T must be finite, got 'inf'"),
        ("kill-sim:3", "--fault 'kill-sim:3': expected kill-sim@T"),
        ("kill-agent@3", "--fault 'kill-agent@3': expected kill-agent:ID@T[,restart-after:S]"),
        ("kill-agent:3", "--fault 'kill-agent:3': no time: expected kill-agent:ID@T[,restart-after:S]"),
        ("kill-agent:x@3", "--fault 'kill-agent:x@3': agent id 'x' is not a non-negative integer"),
        (
            "kill-agent:3@1,restart-after:-2",
            "--fault 'kill-agent:3@1,restart-after:-2': restart-after must not be negative, got -2",
        ),
        (
            "kill-agent:3@1,again:2",
            "--fault 'kill-agent:3@1,again:2': unknown option 'again:2': expected kill-agent:ID@T[,restart-after:S]",
        ),
    ],
)
def test_bad_specs_name_the_spec_and_the_problem(spec, message):
    with pytest.raises(CliError) as err:
        parse_fault(spec)
    assert str(err.value) == message
    assert err.value.code == 2


@pytest.mark.parametrize("spec, kind", [("explode@3", "'explode'"), ("@3", "'@3'")])
def test_unknown_kind_lists_the_kinds(spec, kind):
    with pytest.raises(CliError) as err:
        parse_fault(spec)
    # the list of kinds grows with other modules' kinds (events); ours are first
    assert str(err.value).startswith(
        f"--fault {spec!r}: unknown fault kind {kind} (kinds: kill-agent, kill-sim"
    )


def test_unknown_agent_id():
    with pytest.raises(CliError) as err:
        check_faults([parse_fault("kill-agent:9@1")], IDS, step_timeout=10.0)
    assert str(err.value) == "--fault 'kill-agent:9@1': unknown agent id 9 (scenario ids: 1, 2, 3, 4, 5)"


def test_restart_must_come_before_the_step_timeout():
    check_faults([parse_fault("kill-agent:2@1,restart-after:9.5")], IDS, step_timeout=10.0)
    with pytest.raises(CliError) as err:
        check_faults([parse_fault("kill-agent:2@1,restart-after:10")], IDS, step_timeout=10.0)
    assert str(err.value) == (
        "--fault 'kill-agent:2@1,restart-after:10': restart-after 10 s is not "
        "shorter than the step timeout 10 s: the simulator would stop the run "
        "before the agent is back (raise --step-timeout)"
    )


def test_a_process_is_killed_again_only_after_a_restart():
    check_faults(
        [
            parse_fault("kill-agent:2@1"),
            parse_fault("kill-agent:3@1"),
            parse_fault("kill-sim@5"),
            parse_fault("kill-agent:1@9,restart-after:1"),
            parse_fault("kill-agent:1@3,restart-after:1"),
            parse_fault("kill-agent:1@20"),
        ],
        IDS,
        step_timeout=10.0,
    )
    with pytest.raises(CliError) as err:
        check_faults([parse_fault("kill-sim@5"), parse_fault("kill-sim@1")], IDS, step_timeout=10.0)
    assert str(err.value) == "--fault 'kill-sim@5': simulator is already killed (no restart) by 'kill-sim@1'"
    with pytest.raises(CliError) as err:  # in sim-time order, whatever the order on the command line
        check_faults(
            [parse_fault("kill-agent:4@7,restart-after:1"), parse_fault("kill-agent:4@2")],
            IDS,
            step_timeout=10.0,
        )
    assert str(err.value) == (
        "--fault 'kill-agent:4@7,restart-after:1': agent_4 is already killed (no restart) by 'kill-agent:4@2'"
    )


def test_partition():
    assert parse_fault("partition:2@3.5,for:2") == Partition("partition:2@3.5,for:2", 2, 3.5, 2.0)
    check_faults([parse_fault("partition:2@1,for:30")], IDS, step_timeout=10.0)  # a stop is allowed
    with pytest.raises(CliError) as err:
        check_faults([parse_fault("partition:7@1,for:2")], IDS, step_timeout=10.0)
    assert str(err.value) == "--fault 'partition:7@1,for:2': unknown agent id 7 (scenario ids: 1, 2, 3, 4, 5)"


@pytest.mark.parametrize(
    "spec, message",
    [
        ("partition:2@1", "--fault 'partition:2@1': no duration: expected partition:ID@T,for:S"),
        ("partition:2@1,for:0", "--fault 'partition:2@1,for:0': duration S must be positive, got 0"),
        ("partition:2,for:1", "--fault 'partition:2,for:1': no time: expected partition:ID@T,for:S"),
        ("partition@1", "--fault 'partition@1': expected partition:ID@T,for:S"),
    ],
)
def test_bad_partitions_name_the_spec_and_the_problem(spec, message):
    with pytest.raises(CliError) as err:
        parse_fault(spec)
    assert str(err.value) == message


def test_the_link_injector_cuts_at_the_sim_time_and_heals_after_the_wall_duration(monkeypatch):
    from ltl_coord_cli.launch import fault_injection

    now = [100.0]
    monkeypatch.setattr(fault_injection.time, "monotonic", lambda: now[0])
    calls: list[tuple[str, float]] = []
    injector = fault_injection.LinkFaultInjector(
        [parse_fault("partition:3@2,for:1.5"), parse_fault("kill-sim@9")],
        lambda node, percent: calls.append((node, percent)),
        loss=5.0,
    )
    injector.tick(1.99)
    assert calls == []
    injector.tick(2.0)
    assert calls == [("agent_3", 100.0)]
    now[0] += 1.49
    injector.tick(2.0)  # lockstep: sim time stands still while the agent is cut off
    assert calls == [("agent_3", 100.0)]
    now[0] += 0.01
    injector.tick(2.0)
    injector.tick(50.0)
    assert calls == [("agent_3", 100.0), ("agent_3", 5.0)]
    assert len(injector.log) == 2 and "link back (5% loss) 1.50 s after the cut" in injector.log[1]


def test_stalls_of_agents_all_agents_and_the_simulator():
    assert parse_fault("stall-agent:3@15+1") == Stall("stall-agent:3@15+1", (3,), False, 15.0, 1.0)
    assert parse_fault("stall-agents:1,4@2.5+0.2") == Stall(
        "stall-agents:1,4@2.5+0.2", (1, 4), False, 2.5, 0.2
    )
    assert parse_fault("stall-all@3+2") == Stall("stall-all@3+2", None, False, 3.0, 2.0)
    assert parse_fault("stall-sim@6+2") == Stall("stall-sim@6+2", (), True, 6.0, 2.0)


@pytest.mark.parametrize(
    "spec, message",
    [
        ("stall-agent:3@15", "--fault 'stall-agent:3@15': no duration: expected stall-agent:ID@T+D"),
        ("stall-agent:3@15+0", "--fault 'stall-agent:3@15+0': duration D must be positive, got 0"),
        (
            "stall-agent:1,2@1+1",
            "--fault 'stall-agent:1,2@1+1': one agent id: expected stall-agent:ID@T+D "
            "(several: stall-agents:ID,ID@T+D)",
        ),
        ("stall-agents:1,1@1+1", "--fault 'stall-agents:1,1@1+1': an agent id is named twice"),
        ("stall-agents:a@1+1", "--fault 'stall-agents:a@1+1': agent id 'a' is not a non-negative integer"),
        ("stall-all+2", "--fault 'stall-all+2': expected stall-all@T+D"),
        ("stall-sim@x+1", "--fault 'stall-sim@x+1': time T 'x' is not a number"),
    ],
)
def test_stall_errors_name_the_spec(spec, message):
    with pytest.raises(CliError) as err:
        parse_fault(spec)
    assert str(err.value) == message


def test_a_stall_of_an_unknown_agent_is_refused():
    with pytest.raises(CliError) as err:
        check_faults([parse_fault("stall-agents:2,9@1+1")], IDS, 10.0)
    assert (
        str(err.value) == "--fault 'stall-agents:2,9@1+1': unknown agent id 9 (scenario ids: 1, 2, 3, 4, 5)"
    )


def test_slow_agent():
    assert parse_fault("slow-agent:2,step:0.03") == SlowAgent("slow-agent:2,step:0.03", 2, 0.03)
    check_faults([parse_fault("slow-agent:5,step:1")], IDS, 10.0)


@pytest.mark.parametrize(
    "spec, message",
    [
        ("slow-agent:2", "--fault 'slow-agent:2': expected slow-agent:ID,step:S"),
        ("slow-agent:2,delay:1", "--fault 'slow-agent:2,delay:1': expected slow-agent:ID,step:S"),
        ("slow-agent:x,step:1", "--fault 'slow-agent:x,step:1': agent id 'x' is not a non-negative integer"),
        ("slow-agent:2,step:0", "--fault 'slow-agent:2,step:0': step 0 s is not in (0, 60] s"),
        ("slow-agent:2,step:fast", "--fault 'slow-agent:2,step:fast': step 'fast' is not a number"),
    ],
)
def test_bad_slow_agents_name_the_spec_and_the_problem(spec, message):
    with pytest.raises(CliError) as err:
        parse_fault(spec)
    assert str(err.value) == message


def test_a_slow_agent_must_be_in_the_scenario():
    with pytest.raises(CliError) as err:
        check_faults([parse_fault("slow-agent:9,step:0.1")], IDS, 10.0)
    assert (
        str(err.value) == "--fault 'slow-agent:9,step:0.1': unknown agent id 9 (scenario ids: 1, 2, 3, 4, 5)"
    )
