"""Randomized safety campaign (`ltl-coord campaign`): a small clean campaign and its JSON shape, a
planted violating scenario kept as a regression with a non-zero exit, and the replay of every kept
regression scenario in tests/data/regressions/. (Engine, journal and resume: test_campaign_dask.py.)"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np
import pytest

from ltl_coord_cli.campaign import cluster
from ltl_coord_cli.campaign import run as campaign
from ltl_coord_cli.main import main as cli_main
from ltl_coord_core.scenario import load_scenario, parse_scenario
from ltl_coord_core.sim.inprocess import run_inprocess

REGRESSIONS = sorted((Path(__file__).parent / "data" / "regressions").glob("*.yaml"))

# Independent of the generator: two agents, a 0.2 s zero-order hold with a stiff goal gain, so the
# sampled loop leaves the barrier's basin and the pair's edge or contact invariant breaks.
PLANTED = (Path(__file__).parent / "data" / "planted_unstable.yaml").read_text()

RUN_KEYS = {
    "index",
    "n_agents",
    "scenario_seed",
    "scenario_name",
    "ok",
    "error",
    "collisions",
    "connectivity_breaks",
    "non_finite",
    "hybrid_violations",
    "goals_reached",
    "min_clearance",
    "min_clearance_pair",
    "min_clearance_time",
    "max_edge_ratio",
    "max_edge_ratio_edge",
    "max_edge_ratio_time",
    "sim_time",
    "wall_time",
    "first_violation",
    "regression",
    "steps",
    "shrunk_steps",
    "short_holds",
    "saturated_holds",
    "min_hold",
}


def test_run_specs_depend_only_on_seed_and_index():
    specs = campaign.run_specs(7, 40, (2, 8), 5.0)
    again = campaign.run_specs(7, 10, (2, 8), 5.0)
    assert specs[:10] == again
    assert {s.n_agents for s in specs} <= set(range(2, 9))
    assert len({s.n_agents for s in specs}) >= 4  # 40 draws over 7 sizes cover several
    assert campaign.run_specs(8, 10, (2, 8), 5.0) != again


def test_small_campaign_has_no_violation_and_the_documented_json(tmp_path, capsys):
    out = tmp_path / "camp"
    reg = tmp_path / "reg"
    code = cli_main(
        [
            "campaign",
            "--runs",
            "6",
            "--seed",
            "3",
            "--duration",
            "4",
            "--jobs",
            "2",
            "--out",
            str(out),
            "--regressions",
            str(reg),
            "--json",
        ]
    )
    printed = json.loads(capsys.readouterr().out)
    assert code == 0
    data = json.loads((out / "campaign.json").read_text())
    assert data == printed
    assert data["ok"] is True and data["runs"] == 6 and data["duration"] == 4.0
    assert data["agents"] == [2, 8] and data["jobs"] == 2
    assert [r["index"] for r in data["runs_detail"]] == list(range(6))
    for r in data["runs_detail"]:
        assert set(r) == RUN_KEYS
        assert r["ok"] and not r["error"] and r["regression"] is None
        assert 2 <= r["n_agents"] <= 8
        assert r["sim_time"] == pytest.approx(4.0)
        assert r["min_clearance"] > 0 and 0 < r["max_edge_ratio"] < 1
    totals = data["totals"]
    assert totals["runs"] == 6 and totals["violating_runs"] == 0 and totals["errors"] == 0
    assert totals["collisions"] == totals["connectivity_breaks"] == totals["non_finite"] == 0
    assert totals["min_clearance"] == min(r["min_clearance"] for r in data["runs_detail"])
    assert totals["max_edge_ratio"] == max(r["max_edge_ratio"] for r in data["runs_detail"])
    assert sum(totals["agents_histogram"].values()) == 6
    assert not reg.exists()


def test_campaign_figures_match_a_direct_run_of_the_same_scenario(tmp_path):
    """Run 0 of a campaign re-simulated directly: the same clearance and edge ratio."""
    o = campaign.run_one(11, 0, (3, 3), 3.0).outcome
    spec = campaign.run_specs(11, 1, (3, 3), 3.0)[0]
    result = run_inprocess(parse_scenario(campaign.scenario_text(spec)), duration=3.0)
    x = result.trajectory["x"]
    pairs = [(a, b) for a in range(3) for b in range(a + 1, 3)]
    radii = np.array([a.radius for a in parse_scenario(campaign.scenario_text(spec)).agents])
    # clearance at the control steps (the monitor also sees RK4 sub-steps, so it can only be <=)
    sampled = min(
        float(np.min(np.linalg.norm(x[:, a] - x[:, b], axis=1) - radii[a] - radii[b])) for a, b in pairs
    )
    assert o.min_clearance <= sampled + 1e-12
    assert o.min_clearance == pytest.approx(sampled, abs=1e-3)


def test_planted_violation_is_saved_as_regression_and_exits_nonzero(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(campaign, "scenario_text", lambda spec: PLANTED)
    # worker threads in this process, so that they run the replaced scenario_text
    monkeypatch.setattr(cluster, "local_engine", functools.partial(cluster.local_engine, processes=False))
    out = tmp_path / "camp"
    reg = tmp_path / "reg"
    code = cli_main(
        [
            "campaign",
            "--runs",
            "1",
            "--seed",
            "5",
            "--duration",
            "20",
            "--jobs",
            "1",
            "--out",
            str(out),
            "--regressions",
            str(reg),
        ]
    )
    captured = capsys.readouterr()
    assert code == 1
    assert "1 violating run(s)" in captured.err
    saved = sorted(reg.glob("*.yaml"))
    spec = campaign.run_specs(5, 1, (2, 8), 20.0)[0]
    assert [p.name for p in saved] == [f"campaign-s5-r0-n{spec.n_agents}-g{spec.scenario_seed}.yaml"]
    text = saved[0].read_text()
    assert text.startswith("# Regression scenario kept by `ltl-coord campaign` (campaign seed 5, run 0")
    assert load_scenario(saved[0]).name == "planted-unstable"  # loadable as is, header a comment
    data = json.loads((out / "campaign.json").read_text())
    run = data["runs_detail"][0]
    assert data["ok"] is False and run["ok"] is False and run["regression"] == str(saved[0])
    assert run["collisions"] + run["connectivity_breaks"] + run["non_finite"] >= 1
    assert (out / "run-00000" / "trajectory.npz").exists()  # kept for diagnosis, by the client
    assert "run 0 (campaign seed 5" in captured.err
    # the same scenario on its own breaks an invariant too (the campaign did not invent it)
    assert not run_inprocess(parse_scenario(PLANTED)).ok


def test_bad_arguments_are_clean_errors(tmp_path, capsys):
    for argv in (
        ["--runs", "0"],
        ["--runs", "2", "--agents", "1-3"],
        ["--runs", "2", "--agents", "x"],
        ["--runs", "2", "--duration", "-1"],
        ["--runs", "2", "--jobs", "0"],
    ):
        assert cli_main(["campaign", *argv, "--out", str(tmp_path)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("ltl-coord campaign: error: ") and "Traceback" not in err


# Kept regressions whose fix is still open, with the diagnosis. Strict: once fixed the test XPASSes,
# fails, and the entry must be removed here.
OPEN: dict[str, str] = {}

# Fixed by the adaptive sample-and-hold (ltl_coord_core.control.sample_time): near-contact starts where the
# barrier's kick, held for a whole period T = 0.01 s, carried a pair through contact or an initial
# edge past d_con before the next sample (s2026-r458: pair (4,5) 0.022 m apart, |u| ~ 750 N, edge
# (5,6) 0.968 -> 1.0002 at t = 0.03 s; s7-r499: (1,3) driven to 0.003 m, |u| = 14158 N, collisions
# at t = 0.04 s).
NEAR_CONTACT = ("campaign-s2026-r458-n6-g869807267.yaml", "campaign-s7-r499-n8-g1524796876.yaml")


def _regression_params():
    for path in REGRESSIONS:
        marks = [pytest.mark.xfail(strict=True, reason=OPEN[path.name])] if path.name in OPEN else []
        yield pytest.param(path, id=path.name, marks=marks)


@pytest.mark.parametrize("path", list(_regression_params()))
def test_saved_regression_scenarios_no_longer_violate(path):
    result = run_inprocess(load_scenario(path))
    assert result.ok, f"{path.name}: {result.message or result.summary.get('stop_reason')}"


def test_open_regressions_exist():
    assert set(OPEN) <= {p.name for p in REGRESSIONS}
    assert set(NEAR_CONTACT) <= {p.name for p in REGRESSIONS}


def _fixed_hold_run(scenario, duration):
    """The in-process lockstep loop with every hold T (the adaptive hold off): the old behaviour."""
    from ltl_coord_core.agent_core import AgentCore, SensingSample, StateSample
    from ltl_coord_core.planning import plan_team
    from ltl_coord_core.sim.stepper import TeamStepper

    sim = TeamStepper(scenario, duration=duration)
    plans = plan_team(scenario)
    cores = [AgentCore.from_scenario(scenario, aid, plans[aid]) for aid in sim.ids]
    while not sim.finished:
        k = sim.k
        outs = []
        for r, core in enumerate(cores):
            s = sim.sensed(r)
            outs.append(
                core.answer(
                    StateSample(
                        sim.ids[r], k, sim.state[0][r], sim.state[1][r], sim.events_emitted, sim.t_ns
                    ),
                    SensingSample(sim.ids[r], k, s.ids, s.positions, s.radii, s.d_con, s.velocities),
                )
            )
        events = [o.event for o in outs if o.event is not None]
        sim.advance(
            np.array([o.u for o in outs]),
            np.array([int(o.active) for o in outs]),
            len(events),
        )
        for event in events:
            for core in cores:
                core.offer_event(event, k)
    return sim


@pytest.mark.parametrize("name", NEAR_CONTACT)
def test_near_contact_regressions_break_with_a_fixed_hold_and_not_with_the_adaptive_one(name):
    """The mechanism: a fixed hold T breaks an invariant within 0.05 s; the adaptive hold shortens
    the first holds (T / 2^j, j >= 1) and then returns to T, and no clearance is lost at the start."""
    scenario = load_scenario(REGRESSIONS[[p.name for p in REGRESSIONS].index(name)])
    fixed = _fixed_hold_run(scenario, 0.1)
    assert not fixed.monitor.ok and fixed.time <= 0.05
    result = run_inprocess(scenario, duration=2.0)
    s = result.summary
    assert result.ok and s["shrunk_steps"] > 0 and s["saturated_holds"] == 0
    time = result.trajectory["time"]
    holds = np.diff(time)
    assert holds[0] < 0.01 and np.all(np.isclose(holds[-50:], 0.01, rtol=0, atol=1e-12))
    assert time[-1] == 2.0 and np.all(holds > 0)
    # every t_k on the grid T / 2^7, every multiple of T a sample time (aligned holds)
    ticks = time / (0.01 / 128)
    assert np.allclose(ticks, np.round(ticks), rtol=0, atol=1e-6)
    assert set(np.round(np.arange(201) * 128).astype(int)) <= set(np.round(ticks).astype(int))
    # the held kick no longer eats the clearance: the closest approach is the start
    x = result.trajectory["x"]
    radii = np.array([a.radius for a in scenario.agents])
    n = len(radii)
    clear0 = min(
        np.linalg.norm(x[0, a] - x[0, b]) - radii[a] - radii[b] for a in range(n) for b in range(a + 1, n)
    )
    assert s["min_clearance"] >= 0.9 * clear0
