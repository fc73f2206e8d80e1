"""In-process reference run: run directory format, invariants recomputed from the trajectory,
step/event timing, adaptation law, CLI behaviour. The full 1000 s paper run is one of them."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from ltl_coord_cli.main import main as cli_main
from ltl_coord_core.scenario import default_scenario_path, parse_scenario
from ltl_coord_core.sim import rundir
from ltl_coord_core.sim.inprocess import run_inprocess

SHORT = 100.0  # [s] of the paper run: agent 1's first goal and part of agent 2's turn

# independent of the generator: a 0.2 s zero-order hold with a stiff goal gain breaks an invariant
BAD_SCENARIO = (Path(__file__).parent / "data" / "planted_unstable.yaml").read_text()


@pytest.fixture(scope="module")
def short_run(scenario, plans, tmp_path_factory):
    out = tmp_path_factory.mktemp("short")
    result = run_inprocess(scenario, duration=SHORT, out_dir=out, plans=plans)
    return result, out


def test_run_directory_has_the_documented_files_and_keys(short_run):
    _result, out = short_run
    assert sorted(p.name for p in out.iterdir()) == [
        "events.jsonl",
        "scenario.yaml",
        "summary.json",
        "trajectory.npz",
    ]
    assert (out / "scenario.yaml").read_bytes() == default_scenario_path().read_bytes()
    events = rundir.read_events(out)
    assert events and all(list(e) == list(rundir.EVENT_KEYS) for e in events)
    traj = rundir.read_trajectory(out)
    assert set(traj) == set(rundir.TRAJECTORY_KEYS)
    summary = rundir.read_summary(out)
    for key in (
        "goals_reached",
        "behaviours",
        "min_clearance",
        "max_edge_ratio",
        "collisions",
        "connectivity_breaks",
        "sim_time",
        "wall_time",
        "steps",
        "scenario",
        "seed",
        "goal_times",
    ):
        assert key in summary
    assert summary["scenario"] == str(default_scenario_path())
    assert summary["seed"] == 1 and summary["ok"] is True
    assert summary["steps"] == 10000 and summary["sim_time"] == pytest.approx(SHORT)
    assert summary["goals_reached"] == len(events)


def test_trajectory_shapes_sampled_every_control_step(short_run, scenario):
    _, out = short_run
    t = rundir.read_trajectory(out)
    rows = 10001
    assert t["time"].shape == (rows,)
    np.testing.assert_allclose(np.diff(t["time"]), scenario.simulation.control_period)
    for key in ("x", "v", "u"):
        assert t[key].shape == (rows, 5, 3)
    for key in ("a_hat", "mode", "kappa", "plan_index", "goal_distance"):
        assert t[key].shape == (rows, 5)
    assert t["pairs"].shape == (10, 2) and t["beta_col"].shape == (rows, 10)
    assert t["initial_edges"].shape == (5, 2) and t["beta_con"].shape == (rows, 5)
    assert np.isnan(t["u"][-1]).all() and np.isfinite(t["u"][:-1]).all()
    np.testing.assert_array_equal(t["x"][0], [a.initial_position for a in scenario.agents])
    np.testing.assert_array_equal(t["v"][0], 0.0)


def test_initial_edges_found_by_sensing_are_the_papers(short_run):
    _, out = short_run
    edges = {tuple(e) for e in rundir.read_trajectory(out)["initial_edges"].tolist()}
    assert edges == {(1, 2), (1, 3), (3, 4), (3, 5), (1, 5)}


def test_first_goal_is_agent_1s_first_plan_point(short_run, plans):
    _result, out = short_run
    first_step = (plans[1].prefix + plans[1].suffix)[0]
    ev = rundir.read_events(out)[0]
    assert (ev["turn"], ev["agent"], ev["point"], ev["plan_index"]) == (0, 1, first_step.point, 0)
    assert ev["services"] == sorted(first_step.services)
    # the event is the first control step where agent 1 is inside its goal ball (Definition 1)
    t = rundir.read_trajectory(out)
    c = np.array(first_step.position)
    dist = np.linalg.norm(t["x"][:, 0, :] - c, axis=1)
    k = int(np.argmax(dist < 1.0))
    assert dist[k] < 1.0 and ev["time"] == pytest.approx(t["time"][k])
    np.testing.assert_allclose(ev["position"], t["x"][k, 0])


def test_no_collision_no_connectivity_break_recomputed(short_run, scenario):
    _result, out = short_run
    t = rundir.read_trajectory(out)
    x = t["x"]
    for a, b in itertools.combinations(range(5), 2):
        dist = np.linalg.norm(x[:, a] - x[:, b], axis=1)
        assert dist.min() > scenario.agents[a].radius + scenario.agents[b].radius
    index = {i: r for r, i in enumerate(t["agent_ids"].tolist())}
    for i, j in t["initial_edges"].tolist():
        dist = np.linalg.norm(x[:, index[i]] - x[:, index[j]], axis=1)
        assert dist.max() < 4.0
    s = rundir.read_summary(out)
    assert s["collisions"] == [] and s["connectivity_breaks"] == []
    assert s["min_clearance"] > 0.0 and s["max_edge_ratio"] < 1.0
    assert np.all(t["beta_col"] > 0) and np.all(t["beta_con"] > 0)


def test_exactly_one_active_agent_at_every_step(short_run, scenario):
    _, out = short_run
    t = rundir.read_trajectory(out)
    assert np.all(t["mode"].sum(axis=1) == 1)
    assert np.all(t["kappa"] == t["kappa"][:, :1])  # every agent holds the same kappa
    # kappa = (number of events before step k) mod N + 1
    events = rundir.read_events(out)
    k_event = np.array([round(e["time"] / scenario.simulation.control_period) for e in events])
    applied = np.searchsorted(k_event, np.arange(len(t["time"])), side="left")
    np.testing.assert_array_equal(t["kappa"][:, 0], applied % 5 + 1)


def test_a_hat_follows_eq_4_bounded_and_nondecreasing(short_run, scenario):
    _, out = short_run
    t = rundir.read_trajectory(out)
    a = t["a_hat"]
    assert np.isfinite(a).all() and np.all(np.diff(a, axis=0) >= 0.0)
    assert a.max() < 100.0
    period = scenario.simulation.control_period
    mu_a = scenario.gains.mu_a
    scale = np.array([s.fbar_scale for s in scenario.agents])
    # a_hat(t_{k+1}) - a_hat(t_k) = T mu_a fbar(x(t_k)) ||v(t_k)||^2
    rate = mu_a * scale * np.linalg.norm(t["x"][:-1], axis=2) * np.sum(t["v"][:-1] ** 2, axis=2)
    np.testing.assert_allclose(np.diff(a, axis=0), period * rate, rtol=1e-9, atol=1e-15)


def test_goal_distance_and_events_consistent(short_run, plans):
    _result, out = short_run
    t = rundir.read_trajectory(out)
    for e in rundir.read_events(out):
        k = round(e["time"] / 0.01)
        r = t["agent_ids"].tolist().index(e["agent"])
        assert t["mode"][k, r] == 1 and t["goal_distance"][k, r] < 1.0
        assert t["plan_index"][k, r] == e["plan_index"]
        prefix, total = (
            len(plans[e["agent"]].prefix),
            len(plans[e["agent"]].prefix + plans[e["agent"]].suffix),
        )
        following = e["plan_index"] + 1 if e["plan_index"] + 1 < total else prefix
        assert t["plan_index"][k + 1, r] == following
        assert t["mode"][k + 1, r] == 0  # the next priority takes over at step k + 1


def test_behaviours_are_provided_services(short_run, plans):
    _result, out = short_run
    s = rundir.read_summary(out)
    for agent, word in s["behaviours"].items():
        steps = plans[int(agent)].prefix + plans[int(agent)].suffix
        assert word == [sorted(st.services) for st in steps[: len(word)]]


def test_write_is_atomic_on_error(tmp_path, monkeypatch):
    def broken(fh, **arrays):
        fh.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(rundir.np, "savez", broken)
    with pytest.raises(OSError, match="disk full"):
        rundir.write_trajectory(tmp_path, {"time": np.zeros(3)})
    assert list(tmp_path.iterdir()) == []


def test_json_has_no_nan():
    assert rundir.json_safe({"a": float("inf"), "b": [np.float64(1.5), float("nan")]}) == {
        "a": None,
        "b": [1.5, None],
    }


def test_invariant_violation_writes_files_and_cli_exits_1(tmp_path, capsys):
    scenario = tmp_path / "unstable.yaml"
    scenario.write_text(BAD_SCENARIO)
    out = tmp_path / "run"
    code = cli_main(["run", "--backend", "inprocess", str(scenario), "--out", str(out), "--quiet"])
    assert code == 1
    err = capsys.readouterr().err
    # the adaptive hold shortens the 0.2 s hold (down to T / 2^7, where it saturates: the agents
    # are at 25-30 m/s within 0.05 s) but cannot keep this loop inside the barrier's basin
    assert "ltl-coord run: error: invariant violated: connectivity break at t = " in err
    assert "(agents 1, 2" in err
    summary = rundir.read_summary(out)
    assert summary["ok"] is False and summary["connectivity_breaks"][0]["agents"] == [1, 2]
    assert summary["saturated_holds"] > 0 and summary["min_hold"] == 0.2 / 128
    assert rundir.read_trajectory(out)["time"].shape == (summary["steps"] + 1,)
    assert rundir.read_events(out) == []


def test_cli_bad_scenario_is_a_clean_error(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(BAD_SCENARIO.replace("mu_c: 20.0", "mu_c: -1"))
    assert cli_main(["run", "--backend", "inprocess", str(bad)]) == 2
    assert capsys.readouterr().err == f"ltl-coord run: error: {bad}: gains.mu_c: must be > 0, got -1\n"


def test_cli_inprocess_short_run(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli_main(["run", "--backend", "inprocess", "--duration", "2", "--quiet"]) == 0
    (run_dir,) = (tmp_path / "runs").iterdir()
    assert run_dir.name.endswith("-paper")
    out = capsys.readouterr().out
    assert f"run directory: runs/{run_dir.name}" in out and "goals reached: 0" in out
    assert rundir.read_summary(run_dir)["steps"] == 200


def test_cli_rejects_nonpositive_duration(capsys):
    assert cli_main(["run", "--backend", "inprocess", "--duration", "0"]) == 2
    assert "--duration must be a positive number of seconds, got 0" in capsys.readouterr().err


@pytest.fixture(scope="module")
def full_run(scenario, plans, tmp_path_factory):
    """The 1000 s paper run (the default adaptation law) and its run directory."""
    out = tmp_path_factory.mktemp("full")
    return run_inprocess(scenario, out_dir=out, plans=plans), out


def test_full_paper_run_first_goals_in_priority_order(full_run):
    result, _ = full_run
    s = result.summary
    print(
        json.dumps(
            {
                k: s[k]
                for k in (
                    "goal_times",
                    "wall_time",
                    "steps_per_second",
                    "min_clearance",
                    "max_edge_ratio",
                    "a_hat_max",
                )
            }
        )
    )
    assert result.ok
    assert s["first_goal_order"] == [1, 2, 3, 4, 5]
    assert all(math.isfinite(v) for v in s["first_goal_times"].values())
    # the goal events of the 1000 s paper run as the program printed them before the bounded
    # adaptation law (eq. (4) alone; the default law must not change them: its estimates stay
    # below the projection's layer, 6.75 < 7.2, for these 1000 s)
    printed = [(g["turn"], g["agent"], g["point"], f"{g['time']:.2f}") for g in s["goal_times"]]
    assert printed == PAPER_GOALS_1000


# (turn, agent, point, t [s] as printed) of the paper run under eq. (4), 1000 s, seed 1
PAPER_GOALS_1000 = [
    (0, 1, "c2", "44.48"),
    (1, 2, "c4", "70.15"),
    (2, 3, "c4", "122.75"),
    (3, 4, "c3", "199.14"),
    (4, 5, "c1", "398.05"),
    (5, 1, "c1", "469.96"),
    (6, 2, "c2", "681.66"),
    (7, 3, "c2", "806.05"),
    (8, 4, "c2", "855.47"),
    (9, 5, "c2", "904.08"),
]


def test_paper_law_and_default_law_give_one_trajectory_over_the_paper_run(full_run, plans, tmp_path):
    """`gains.adaptation: paper` is eq. (4) as before; the default projection law is eq. (4) bit for
    bit while the estimates stay below its layer, which they do for the paper's 1000 s."""
    default, default_dir = full_run
    data = yaml.safe_load(default_scenario_path().read_text())
    data["gains"]["adaptation"] = "paper"
    paper = run_inprocess(parse_scenario(yaml.safe_dump(data)), out_dir=tmp_path, plans=plans)
    a = rundir.read_trajectory(tmp_path)
    b = rundir.read_trajectory(default_dir)
    assert set(a) == set(b)
    for key in a:
        assert a[key].tobytes() == b[key].tobytes(), key
    assert paper.summary["goal_times"] == default.summary["goal_times"]
    assert default.summary["a_hat_max"] < 0.9 * 8.0
