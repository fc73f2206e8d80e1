"""The campaign on Dask: the same runs whatever executes them, nothing lost, nothing counted twice.

- a local cluster of 1 and of 2 worker processes give the same runs.jsonl (order aside) and report;
- a real cluster on the project's virtual hosts (`ltl_coord_cli.campaign.virtual_cluster`: the
  scheduler, two `dask worker`s and the campaign's client each in its own network namespace)
  gives the local campaign's figures, ROS runs included; with one worker SIGKILLed mid-campaign
  it still does, every run exactly once; with the scheduler killed mid-campaign the runs so far are
  kept and the campaign resumes on a local cluster to the same figures;
- Ctrl-C part-way, then `--resume`, equals the uninterrupted campaign; SIGTERM to the client stops
  it the same way, its workers with it; a resume with other options is refused naming the
  difference; a half-written last journal line is run again;
- a run that kills its worker every time is an error naming its (seed, index), not retried for
  ever, and a run whose task raises keeps its traceback; the other runs complete;
- a bad `--scheduler` is exit 2, an unreachable one a single line after a bounded wait.

The reference is always another execution of the same campaign (the figures are a pure function
of seed and index, `ltl_coord_cli.campaign.run`); the journal is read here with json, line by line.
Waits are on conditions (journal lines, exit of a process), never on sleeps.
"""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path

import pytest

import campaign_tasks
from ltl_coord_cli.campaign import cluster, directory, engine, journal
from ltl_coord_cli.campaign.progress import Progress
from ltl_coord_cli.campaign.run import EXECUTION_FIELDS, CampaignOptions, run_one
from ltl_coord_cli.launch import hosts
from ltl_coord_cli.main import main as cli_main

ROOT = Path(__file__).resolve().parent.parent
SEED = 7
RUNS = 20
DURATION = "2"  # [s] sim per run
AGENTS = "2-5"
CAMPAIGN = ["--runs", str(RUNS), "--seed", str(SEED), "--duration", DURATION, "--agents", AGENTS]
NETNS = hosts.unsupported()
WAIT = 300.0  # [s] wall: the bound of every wait on a condition here (a failure, never a figure)


def journal_lines(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]


def runs_of(out: Path) -> list[dict]:
    """The run records of out/runs.jsonl, as many as there are lines (duplicates kept)."""
    return [line["run"] for line in journal_lines(out) if "run" in line]


def figures(runs: list[dict]) -> list[dict]:
    """The per-run figures, index order, without what depends on where and when a run executed."""
    return sorted(
        ({k: v for k, v in r.items() if k not in EXECUTION_FIELDS} for r in runs), key=lambda r: r["index"]
    )


def report_figures(out: Path) -> tuple[list[dict], dict]:
    data = json.loads((out / "campaign.json").read_text())
    totals = {k: v for k, v in data["totals"].items() if k not in ("ros_runs", "ros_mismatches")}
    return figures(data["runs_detail"]), totals


def held_runs(out: Path) -> int:
    try:
        return sum(1 for line in (out / "runs.jsonl").read_text().splitlines() if line.startswith('{"run"'))
    except OSError:
        return 0


def wait_for_runs(proc: subprocess.Popen, out: Path, count: int) -> int:
    """Block until out/runs.jsonl holds `count` runs (the campaign still running); how many it holds."""
    deadline = time.monotonic() + WAIT
    while (held := held_runs(out)) < count:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f"{out}: {held} runs after {WAIT:g} s"
        time.sleep(0.02)
    return held


def campaign_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "ltl_coord_cli.main", "campaign", *args]


def start(cmd: list[str]) -> subprocess.Popen:
    """A campaign in a process group of its own (a Ctrl-C reaches the group, as on a terminal)."""
    return subprocess.Popen(
        cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )


def assert_every_run_once_and_equal(out: Path, reference: Path) -> None:
    runs = runs_of(out)
    assert sorted(r["index"] for r in runs) == list(range(RUNS))  # each exactly once
    assert figures(runs) == figures(runs_of(reference))
    assert report_figures(out) == report_figures(reference)


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The campaign on a local cluster of one worker process."""
    out = tmp_path_factory.mktemp("jobs1") / "camp"
    assert cli_main(["campaign", *CAMPAIGN, "--jobs", "1", "--out", str(out)]) == 0
    return out


def test_one_and_two_local_workers_give_the_same_journal_and_report(reference, tmp_path):
    out = tmp_path / "camp"
    assert cli_main(["campaign", *CAMPAIGN, "--jobs", "2", "--out", str(out)]) == 0
    assert_every_run_once_and_equal(out, reference)
    one, two = (json.loads((d / "campaign.json").read_text()) for d in (reference, out))
    assert (one["jobs"], two["jobs"]) == (1, 2)
    assert journal_lines(out)[0]["campaign"] == journal_lines(reference)[0]["campaign"]
    assert two["ok"] and two["totals"]["runs"] == RUNS and two["workers_lost"] == 0


def test_ctrl_c_part_way_then_resume_equals_the_uninterrupted_campaign(reference, tmp_path):
    out = tmp_path / "camp"
    proc = start(campaign_cmd(*CAMPAIGN, "--jobs", "2", "--out", str(out)))
    held = wait_for_runs(proc, out, 5)
    os.killpg(proc.pid, signal.SIGINT)  # the whole group, workers included, as Ctrl-C does
    _, err = proc.communicate(timeout=WAIT)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    kept = len(runs_of(out))
    assert held <= kept < RUNS
    assert err.strip().splitlines()[-1] == (
        f"ltl-coord campaign: error: interrupted; {kept} of {RUNS} runs kept in {out / 'runs.jsonl'}; "
        f"resume with: ltl-coord campaign --resume {out} --jobs 2"
    )
    assert not (out / "campaign.json").exists()  # written at the end only
    resumed = subprocess.run(
        campaign_cmd("--resume", str(out), "--jobs", "2"), cwd=ROOT, capture_output=True, text=True
    )
    assert resumed.returncode == 0, resumed.stderr
    assert f"resuming {out}: {kept} of {RUNS} runs held" in resumed.stderr
    assert_every_run_once_and_equal(out, reference)
    assert json.loads((out / "campaign.json").read_text())["resumed_runs"] == kept
    assert sum(1 for line in journal_lines(out) if "session" in line) == 2


def test_sigterm_to_the_client_stops_it_and_its_workers_resumably(tmp_path):
    """A batch system's SIGTERM, to the campaign's process only: the same clean stop as Ctrl-C, and
    the local cluster's worker processes end with it."""
    import psutil

    out = tmp_path / "camp"
    proc = start(campaign_cmd(*CAMPAIGN, "--jobs", "2", "--out", str(out)))
    wait_for_runs(proc, out, 3)
    workers = psutil.Process(proc.pid).children(recursive=True)
    assert len(workers) >= 2
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=WAIT)
    assert proc.returncode == 130 and "Traceback" not in err
    kept = len(runs_of(out))
    assert kept < RUNS and f"interrupted; {kept} of {RUNS} runs kept" in err
    _, alive = psutil.wait_procs(workers, timeout=WAIT)
    assert not alive


def test_resume_with_other_options_is_refused_naming_the_difference(tmp_path, capsys):
    out = tmp_path / "camp"
    requested = directory.Requested(seed=3, runs=4, duration=2.0, agents=(2, 3))
    log, _ = directory.new_campaign(out, requested)
    log.close()
    before = (out / "runs.jsonl").read_bytes()
    for args, difference in (
        (["--seed", "4"], "--seed 4 (the campaign's is 3)"),
        (["--runs", "5"], "--runs 5 (the campaign's is 4)"),
        (["--duration", "3"], "--duration 3 (the campaign's is 2)"),
        (["--agents", "2-4"], "--agents 2-4 (the campaign's is 2-3)"),
        (["--ros-runs", "1"], "--ros-runs 1 (the campaign's is 0)"),
        (
            ["--regressions", str(tmp_path / "elsewhere")],
            f"--regressions {tmp_path / 'elsewhere'} (the campaign's is regressions/ in the campaign directory)",
        ),
    ):
        assert cli_main(["campaign", "--resume", str(out), *args]) == 2
        err = capsys.readouterr().err
        assert err == (
            f"ltl-coord campaign: error: --resume {out}: {difference}: a resumed campaign keeps its options\n"
        )
    assert (out / "runs.jsonl").read_bytes() == before  # nothing written
    assert cli_main(["campaign", "--resume", str(tmp_path / "none")]) == 2
    assert "no runs.jsonl there" in capsys.readouterr().err
    # a new campaign into a campaign directory: refused, naming --resume
    assert cli_main(["campaign", "--runs", "4", "--out", str(out)]) == 2
    assert f"continue it with `ltl-coord campaign --resume {out}`" in capsys.readouterr().err
    (out / "runs.jsonl").write_text('{"format": "something else"}\n')
    assert cli_main(["campaign", "--resume", str(out)]) == 2
    assert "runs.jsonl:1: not a campaign journal" in capsys.readouterr().err


def test_a_half_written_last_line_is_not_a_result_and_runs_again(tmp_path):
    out = tmp_path / "camp"
    log, _ = directory.new_campaign(out, directory.Requested(seed=3, runs=3, duration=1.0, agents=(2, 3)))
    first = run_one(3, 0, (2, 3), 1.0).outcome
    log.run(first)
    log.close()
    whole = (out / "runs.jsonl").read_bytes()
    second = json.dumps({"run": {**json.loads(whole.splitlines()[-1])["run"], "index": 1}})
    (out / "runs.jsonl").write_bytes(whole + second[: len(second) // 2].encode())  # killed mid-line
    contents = journal.read(out / "runs.jsonl")
    assert sorted(contents.runs) == [0] and contents.cut_bytes == len(second) // 2
    reopened, contents = journal.Journal.open_for_resume(out / "runs.jsonl")
    reopened.close()
    assert (out / "runs.jsonl").read_bytes() == whole
    assert contents.runs[0] == first


def _planted_campaign(tmp_path, runs, run_fn):
    """A new campaign of `runs` runs (seed 5, N = 2..3, 1 s) on a local cluster of 2 workers
    with a planted `run_fn`: its directory, its report and what it said."""
    out = tmp_path / "camp"
    requested = directory.Requested(seed=5, runs=runs, duration=1.0, agents=(2, 3))
    log, contents = directory.new_campaign(out, requested)
    said = io.StringIO()
    with cluster.local_engine(2) as eng:
        report = engine.run_campaign(
            contents.header.options,
            out,
            None,
            eng,
            log,
            contents,
            Progress(runs, 0, stream=said),
            run_fn=run_fn,
        )
    log.close()
    return out, report, said


def test_a_run_that_kills_its_worker_every_time_is_an_error_and_the_others_complete(tmp_path):
    out, report, said = _planted_campaign(tmp_path, 5, campaign_tasks.crash_or_raise)
    runs = {r["index"]: r for r in runs_of(out)}
    assert sorted(runs) == list(range(5)) and len(runs_of(out)) == 5
    crashed = runs[campaign_tasks.CRASHING_RUN]["error"]
    assert crashed == (
        f"crashed its worker {cluster.ALLOWED_FAILURES + 1} times running alone (Dask KilledWorker; "
        f"campaign seed 5, run {campaign_tasks.CRASHING_RUN}): not retried again"
    )
    raised = runs[campaign_tasks.RAISING_RUN]["error"]
    trace = out / f"run-{campaign_tasks.RAISING_RUN:05d}" / "error.txt"
    assert (
        raised.startswith("the task raised RuntimeError: planted failure of run 1") and str(trace) in raised
    )
    assert "campaign_tasks.py" in trace.read_text()
    fine = [k for k in range(5) if k not in (campaign_tasks.CRASHING_RUN, campaign_tasks.RAISING_RUN)]
    direct = [json.loads(json.dumps(asdict(run_one(5, k, (2, 3), 1.0).outcome))) for k in fine]
    assert figures([runs[k] for k in fine]) == figures(direct)
    assert len(report.errors) == 2 and not report.violating
    # the crashing run: up to allowed + 1 deaths beside the others, then as many alone
    assert 1 <= report.workers_lost <= 2 * (cluster.ALLOWED_FAILURES + 1)
    assert "left the cluster" in said.getvalue()
    assert f"run {campaign_tasks.CRASHING_RUN} (campaign seed 5" in said.getvalue()


def test_a_run_given_up_beside_a_dying_worker_runs_alone_and_counts_as_any_other(tmp_path, monkeypatch):
    """Dask counts a worker's death against every task the worker held: a run that only waited
    beside the one that killed it can be given up (KilledWorker). Planted: run 0 dies with its
    worker its first allowed + 1 times. Executed once more alone, it completes with the figures
    of a direct run, and no run is an error."""
    counter = tmp_path / "executions"
    counter.mkdir()
    monkeypatch.setenv(campaign_tasks.COUNTER_DIR, str(counter))
    assert campaign_tasks.STRUCK_DEATHS == cluster.ALLOWED_FAILURES + 1
    out, report, said = _planted_campaign(tmp_path, 3, campaign_tasks.struck_then_fine)
    runs = {r["index"]: r for r in runs_of(out)}
    assert sorted(runs) == [0, 1, 2] and len(runs_of(out)) == 3
    direct = [json.loads(json.dumps(asdict(run_one(5, k, (2, 3), 1.0).outcome))) for k in range(3)]
    assert figures([runs[k] for k in range(3)]) == figures(direct)
    assert not report.errors
    assert len(list(counter.iterdir())) == campaign_tasks.STRUCK_DEATHS + 1
    assert (
        f"run {campaign_tasks.STRUCK_RUN} (campaign seed 5) was on a worker that died "
        f"{cluster.ALLOWED_FAILURES + 1} times: executing it alone" in said.getvalue()
    )


def test_a_bad_scheduler_address_is_exit_2(capsys, monkeypatch):
    for address in ("localhost:8786", "tcp://host", "tcp://host:99999", "http://host:8786"):
        assert cli_main(["campaign", "--runs", "2", "--scheduler", address]) == 2
        err = capsys.readouterr().err
        assert err == (
            f"ltl-coord campaign: error: --scheduler must be a Dask scheduler address tcp://HOST:PORT, "
            f"got {address!r}\n"
        )
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", "nowhere")
    assert cli_main(["campaign", "--runs", "2"]) == 2
    assert "DASK_SCHEDULER_ADDRESS must be a Dask scheduler address" in capsys.readouterr().err
    assert cli_main(["campaign", "--runs", "2", "--jobs", "2", "--scheduler", "tcp://h:1"]) == 2
    assert "--jobs sizes a local cluster" in capsys.readouterr().err


def test_an_unreachable_scheduler_is_one_line_after_a_bounded_wait(tmp_path):
    import socket

    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "camp"
    address = f"tcp://127.0.0.1:{port}"
    proc = subprocess.run(
        campaign_cmd("--runs", "2", "--scheduler", address, "--connect-timeout", "2", "--out", str(out)),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=WAIT,
    )
    assert proc.returncode == 3
    assert proc.stderr == (
        f"ltl-coord campaign: error: --scheduler {address}: no Dask scheduler answered within 2 s "
        "(OSError); is `dask scheduler` running there and reachable from here?\n"
    )
    assert len(journal_lines(out)) == 1  # the header: resumable once the scheduler is there


# --- a real cluster on virtual hosts -----------------------------------------------------------


@pytest.fixture
def virtual_cluster(tmp_path):
    from ltl_coord_cli.campaign.virtual_cluster import VirtualCluster

    with VirtualCluster(workers=2, log_dir=tmp_path / "cluster-logs") as vc:
        yield vc


@pytest.mark.parametrize("ros_runs", [1], ids=["with-a-ros-run"])
@pytest.mark.integration
@pytest.mark.skipif(NETNS is not None, reason=NETNS or "")
def test_a_cluster_on_virtual_hosts_gives_the_local_campaign(reference, virtual_cluster, tmp_path, ros_runs):
    out = tmp_path / "camp"
    cmd = campaign_cmd(*CAMPAIGN, "--ros-runs", str(ros_runs), "--scheduler", virtual_cluster.address)
    proc = subprocess.run(
        virtual_cluster.client_command([*cmd, "--out", str(out)]),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=WAIT,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert_every_run_once_and_equal(out, reference)
    data = json.loads((out / "campaign.json").read_text())
    assert data["engine"] == f"scheduler {virtual_cluster.address}" and data["jobs"] == 2
    # the ROS run executed on a worker's host; its directory was written here from what it returned
    (check,) = data["ros_detail"]
    assert check["exit_code"] == 0 and check["events_equal"] and check["trajectory_equal"]
    assert (Path(check["run_dir"]) / "ros" / "trajectory.npz").is_file()
    assert Path(check["run_dir"]).is_relative_to(out)


@pytest.mark.integration
@pytest.mark.skipif(NETNS is not None, reason=NETNS or "")
def test_a_worker_sigkilled_mid_campaign_loses_no_run(reference, virtual_cluster, tmp_path):
    out = tmp_path / "camp"
    cmd = campaign_cmd(*CAMPAIGN, "--scheduler", virtual_cluster.address, "--out", str(out))
    proc = start(virtual_cluster.client_command(cmd))
    held = wait_for_runs(proc, out, 4)
    virtual_cluster.kill("worker_0")
    _, err = proc.communicate(timeout=WAIT)
    assert proc.returncode == 0, err
    assert held < RUNS and "Traceback" not in err
    assert_every_run_once_and_equal(out, reference)
    assert json.loads((out / "campaign.json").read_text())["workers_lost"] == 1
    assert "left the cluster (1 lost so far)" in err


@pytest.mark.integration
@pytest.mark.skipif(NETNS is not None, reason=NETNS or "")
def test_the_scheduler_lost_mid_campaign_keeps_the_runs_and_says_how_to_resume(
    reference, virtual_cluster, tmp_path
):
    out = tmp_path / "camp"
    address = virtual_cluster.address
    proc = start(
        virtual_cluster.client_command(campaign_cmd(*CAMPAIGN, "--scheduler", address, "--out", str(out)))
    )
    wait_for_runs(proc, out, 4)
    virtual_cluster.kill("scheduler")
    _, err = proc.communicate(timeout=WAIT)
    assert proc.returncode == 3, err
    assert "Traceback" not in err
    kept = len(runs_of(out))
    assert kept < RUNS
    assert err.strip().splitlines()[-1] == (
        f"ltl-coord campaign: error: lost the connection to the scheduler {address}; {kept} of {RUNS} "
        f"runs kept in {out / 'runs.jsonl'}; resume with: ltl-coord campaign --resume {out} --scheduler {address}"
    )
    # resumed on another engine: the same campaign
    assert cli_main(["campaign", "--resume", str(out), "--jobs", "2"]) == 0
    assert_every_run_once_and_equal(out, reference)


def test_the_options_of_a_campaign_are_its_journal_header(tmp_path):
    out = tmp_path / "camp"
    log, contents = directory.new_campaign(out, directory.Requested(seed=9, runs=3))
    log.close()
    assert contents.header.options == CampaignOptions(
        9, 3, directory.DEFAULT_DURATION, directory.DEFAULT_AGENTS, 0
    )
    assert journal_lines(out) == [
        {
            "format": "ltl-coord-campaign-runs",
            "version": 1,
            "campaign": {"seed": 9, "runs": 3, "duration": 30.0, "agents": [2, 8], "ros_runs": 0},
            "regressions": None,  # the campaign directory's regressions/
        }
    ]
