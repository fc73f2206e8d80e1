"""Bounded inputs: only regular files of a stated size are read, LTL translation stops inside its
budget with a clear message, a ROS team larger than Fast DDS can start on localhost is refused
before anything starts, and a streamed record keeps a fixed number of rows in memory."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from ltl_coord_cli.main import main
from ltl_coord_core.ltl.budget import Budget
from ltl_coord_core.ltl.parser import parse_ltl
from ltl_coord_core.ltl.translate import TranslationLimitError, translate
from ltl_coord_core.scenario import MAX_SCENARIO_BYTES, ScenarioError, default_scenario_path, load_scenario
from ltl_coord_core.textfile import InputFileError, read_input_text


def _cli(capsys, *argv: str) -> tuple[int, str]:
    code = main(list(argv))
    return code, capsys.readouterr().err


# --------------------------------------------------------------------------- files


def test_buchi_from_dev_zero_is_refused_before_reading(capsys):
    code, err = _cli(capsys, "buchi", "--from-file", "/dev/zero")
    assert code == 2 and "cannot read /dev/zero: a device, not a regular file" in err


def test_scenario_dev_zero_is_refused(capsys):
    code, err = _cli(capsys, "plan", "/dev/zero")
    assert code == 2 and "/dev/zero: cannot read scenario file: a device, not a regular file" in err


def test_a_fifo_is_refused_without_blocking(tmp_path):
    """No writer ever opens the FIFO: a blocking open or read would hang here."""
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    with pytest.raises(ScenarioError, match="a FIFO, not a regular file"):
        load_scenario(fifo)
    with pytest.raises(InputFileError, match="a FIFO"):
        read_input_text(fifo, 100)


def test_a_directory_is_refused(tmp_path):
    with pytest.raises(ScenarioError, match="a directory, not a regular file"):
        load_scenario(tmp_path)


def test_an_oversize_scenario_states_the_limit(tmp_path):
    path = tmp_path / "big.yaml"
    text = default_scenario_path().read_text()
    path.write_text(text + "#" * (MAX_SCENARIO_BYTES + 1 - len(text.encode())) + "\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert "over the limit of 1 MiB" in str(info.value) and str(path) in str(info.value)


def test_a_file_at_the_limit_is_read(tmp_path):
    path = tmp_path / "f.txt"
    path.write_bytes(b"a" * 1000)
    assert read_input_text(path, 1000) == "a" * 1000
    with pytest.raises(InputFileError, match="1000 bytes, over the limit of 999 bytes"):
        read_input_text(path, 999)


def test_an_oversize_formula_file_is_refused(capsys, tmp_path):
    from ltl_coord_cli.commands.buchi import MAX_FORMULA_FILE_BYTES

    path = tmp_path / "f.ltl"
    path.write_text("F a\n" * (MAX_FORMULA_FILE_BYTES // 4 + 1))
    code, err = _cli(capsys, "buchi", "--from-file", str(path))
    assert code == 2 and "over the limit of 1 MiB" in err


# --------------------------------------------------------------------------- LTL budget


def _conjunction(op: str, n: int) -> str:
    return " & ".join(f"{op} p{i}" for i in range(n))


def test_many_eventualities_stop_at_the_state_bound():
    """`F p0 & ... & F p11` has 2^12 tableau states: it stops at the state bound, naming it."""
    with pytest.raises(TranslationLimitError) as info:
        translate(parse_ltl(_conjunction("F", 12)), Budget(max_states=100))
    text = str(info.value)
    assert "tableau states exceed the limit of 100" in text and "--max-states" in text


@pytest.mark.parametrize("op", ["F", "G F"])
def test_forty_conjuncts_stop_at_the_edge_bound(op):
    """The expansion of the first state of `F p0 & ... & F p39` alone has 2^40 terms: the edge
    bound is checked while it grows."""
    with pytest.raises(TranslationLimitError) as info:
        translate(parse_ltl(_conjunction(op, 40)), Budget(max_edges=2000))
    assert "tableau edges exceed the limit of 2000" in str(info.value) and "--max-edges" in str(info.value)


def test_the_seconds_bound_names_its_option():
    """The deadline is checked while a state expands (the smallest positive budget: already past at
    the first check)."""
    with pytest.raises(TranslationLimitError) as info:
        translate(parse_ltl(_conjunction("F", 40)), Budget(seconds=1e-9))
    assert "longer than the limit of 1e-09 s" in str(info.value) and "--plan-seconds" in str(info.value)


@pytest.mark.parametrize("depth", [100])
def test_a_nested_until_chain_stops_inside_the_budget(depth):
    formula = "p0"
    for i in range(1, depth):
        formula = f"({formula}) U p{i}"
    with pytest.raises(TranslationLimitError, match=r"exceed the limit|longer than the limit"):
        translate(parse_ltl(formula), Budget(max_states=500, max_edges=5000, seconds=1e-9))


def test_a_raised_budget_translates_what_the_default_refuses():
    formula = parse_ltl(_conjunction("G F", 8))  # 2^8 = 256 guards per state
    with pytest.raises(TranslationLimitError):
        translate(formula, Budget(max_edges=100))
    assert translate(formula, Budget(max_edges=100_000)).num_states >= 1


@pytest.mark.parametrize(
    "option, value", [("--max-states", "0"), ("--max-edges", "-5"), ("--plan-seconds", "nan")]
)
def test_budget_options_must_be_positive(capsys, option, value):
    code, err = _cli(capsys, "buchi", "F a", option, value)
    assert code == 2 and option in err


def test_buchi_reports_the_budget_cleanly(capsys):
    code, err = _cli(capsys, "buchi", _conjunction("F", 12), "--max-states", "300")
    assert code == 2 and "tableau states exceed the limit of 300" in err and "Traceback" not in err


# --------------------------------------------------------------------------- ROS team size


def test_a_ros_team_over_the_participant_limit_is_refused_before_starting(capsys, tmp_path):
    from ltl_coord_cli.launch.team_size import LOCALHOST_PARTICIPANTS
    from ltl_coord_core.scenario_gen import generate_scenario

    agents = LOCALHOST_PARTICIPANTS - 1  # + simulator + observer = limit + 1
    path = tmp_path / "team.yaml"
    path.write_text(generate_scenario(agents, 3)[0])
    out = tmp_path / "run"
    code, err = _cli(capsys, "run", str(path), "--out", str(out), "--discovery", "localhost")
    assert code == 2
    assert f"a ROS team of {agents} agents needs {agents + 2} DDS participants" in err
    assert (
        f"at most {LOCALHOST_PARTICIPANTS} per domain, so at most {LOCALHOST_PARTICIPANTS - 2} agents" in err
    )
    assert "--discovery server" in err
    assert not out.exists() and not list(tmp_path.glob(".run.partial-*"))


def test_the_participant_limit_follows_the_discovery():
    from ltl_coord_cli.errors import CliError
    from ltl_coord_cli.launch.team_size import DOMAIN_PARTICIPANTS, check_ros_team

    plenty = 2**40  # [B]
    check_ros_team(50, record=True, foxglove=True, discovery="server", available=plenty)
    check_ros_team(DOMAIN_PARTICIPANTS - 2, record=False, discovery="server", available=plenty)
    with pytest.raises(CliError, match=f"at most {DOMAIN_PARTICIPANTS} per domain"):
        check_ros_team(DOMAIN_PARTICIPANTS - 1, record=False, discovery="server", available=plenty)


def test_a_team_larger_than_the_available_memory_is_refused():
    from ltl_coord_cli.errors import CliError
    from ltl_coord_cli.launch.team_size import PROCESS_RSS, check_ros_team

    # 40 agents + the simulator = 41 processes: room for exactly 41, not for 42
    check_ros_team(40, record=False, discovery="server", available=41 * PROCESS_RSS)
    with pytest.raises(CliError, match=r"needs 42 processes .* so at most 40 agents"):
        check_ros_team(41, record=False, discovery="server", available=41 * PROCESS_RSS)


def test_recording_counts_one_more_participant():
    from ltl_coord_cli.errors import CliError
    from ltl_coord_cli.launch.team_size import LOCALHOST_PARTICIPANTS, check_ros_team

    check_ros_team(LOCALHOST_PARTICIPANTS - 2, record=False, available=2**40)
    with pytest.raises(CliError, match="recorder"):
        check_ros_team(LOCALHOST_PARTICIPANTS - 2, record=True, available=2**40)


# --------------------------------------------------------------------------- bounded record


def test_a_streamed_record_keeps_a_fixed_window_and_equals_the_in_memory_one(tmp_path, monkeypatch):
    """A run of 2,000 exchanges streamed with a 300-row window: the same trajectory.npz and summary
    as the in-memory run, and the record never holds more than the window."""
    from ltl_coord_core.sim import stepper
    from ltl_coord_core.sim.inprocess import run_inprocess
    from ltl_coord_core.sim.rundir import read_summary, read_trajectory

    scenario = load_scenario(default_scenario_path())
    reference = run_inprocess(scenario, duration=20.0)
    monkeypatch.setattr(stepper, "RECORD_WINDOW", 300)
    monkeypatch.setattr(stepper, "RECORD_KEEP", 40)
    windows: list[int] = []
    original = stepper.TeamStepper.advance

    def watched(self, *args, **kwargs):
        windows.append(len(self.rec_x))
        return original(self, *args, **kwargs)

    monkeypatch.setattr(stepper.TeamStepper, "advance", watched)
    streamed = run_inprocess(scenario, duration=20.0, out_dir=tmp_path)
    assert max(windows) == 300 and len(windows) >= 2000
    on_disk = read_trajectory(tmp_path)
    assert set(on_disk) == set(reference.trajectory)
    for key, arr in reference.trajectory.items():
        assert on_disk[key].dtype == arr.dtype and np.array_equal(on_disk[key], arr, equal_nan=True), key
    summary = read_summary(tmp_path)
    for key in (
        "steps",
        "sim_time",
        "a_hat_max",
        "a_hat_final",
        "kappa_divergence",
        "active_overlap_steps",
        "longest_no_active_steps",
        "goal_times",
        "min_clearance",
        "max_edge_ratio",
    ):
        assert summary[key] == streamed.summary[key] == reference.summary[key], key
    assert not list(Path(tmp_path).glob(".trajectory.*"))  # spool files removed


# --------------------------------------------------------------------------- the agents' own budget


def test_agent_command_passes_a_raised_budget_to_the_agent_node():
    from ltl_coord_cli.launch.node_commands import agent_command

    plain = agent_command(2, Path("/s.yaml"), "lockstep")
    assert agent_command(2, Path("/s.yaml"), "lockstep", budget=Budget()) == plain
    raised = agent_command(2, Path("/s.yaml"), "lockstep", budget=Budget(70_000, 900_000, 45.0))
    assert raised[: len(plain)] == plain
    assert raised[len(plain) :] == [
        "-p", "max_states:=70000", "-p", "max_edges:=900000", "-p", "plan_seconds:=45.0"
    ]  # fmt: skip


def test_the_agent_node_plans_within_the_budget_it_is_given():
    # A raised budget must reach the node: the same parameters rclpy hands the node by hand or
    # from the orchestrator, read by the node's own parameter declaration.
    import rclpy
    from rclpy.node import Node

    from ltl_coord_agent.parameters import declare_parameters

    args = ["--ros-args", "-p", "agent_id:=2", "-p", "scenario:=/s.yaml", "-p", "max_states:=70000",
            "-p", "max_edges:=900000", "-p", "plan_seconds:=45.0"]  # fmt: skip
    context = rclpy.Context()
    rclpy.init(args=args, context=context)
    try:
        node = Node("budget_probe", context=context, start_parameter_services=False)
        try:
            params = declare_parameters(node)
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert params.budget == Budget(70_000, 900_000, 45.0)
