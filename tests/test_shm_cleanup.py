"""Stale Fast DDS shared memory: `ltl_coord_cli.launch.shm_cleanup` removes exactly the
families no live process holds. Unit part on a private directory (locks and mappings held by a
child process); integration part with real participants: kill -9 one, clean up, the live one keeps
its segments and still answers, a fresh participant exchanges messages."""

from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ltl_coord_cli.launch import shm_cleanup

HERE = Path(__file__).resolve().parent
PARTICIPANT = HERE / "shm_participant.py"

HOLDER = """
import fcntl, mmap, os, sys
mode, path = sys.argv[1], sys.argv[2]
fd = os.open(path, os.O_RDWR)
if mode == "lock":
    fcntl.flock(fd, fcntl.LOCK_EX)
elif mode == "shlock":
    fcntl.flock(fd, fcntl.LOCK_SH)
elif mode == "map":
    m = mmap.mmap(fd, 4096)
    os.close(fd)
print("held", flush=True)
sys.stdin.read()
"""


def _make(directory: Path, *names: str, age: float = 60.0) -> None:
    for name in names:
        p = directory / name
        p.write_bytes(b"\0" * 4096)
        past = time.time() - age
        os.utime(p, (past, past))


class _Holder:
    """A child process that holds `path` (flock exclusive/shared, or an mmap) until closed."""

    def __init__(self, mode: str, path: Path):
        self.proc = subprocess.Popen(
            [sys.executable, "-c", HOLDER, mode, str(path)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        assert self.proc.stdout.readline().strip() == "held"

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=10)


def test_only_unheld_old_fastrtps_families_are_removed(tmp_path):
    d = tmp_path
    dead = "fastrtps_00112233aabbccdd"
    locked = "fastrtps_0123456789abcdef"
    shared = "fastrtps_port7411"
    mapped = "fastrtps_port7413"
    young = "fastrtps_port7415"
    dead_port = "fastrtps_port7417"
    _make(
        d,
        dead,
        dead + "_el",
        locked,
        locked + "_el",
        shared,
        shared + "_sl",
        mapped,
        "sem.fastrtps_port7413_mutex",
        dead_port,
        dead_port + "_el",
        "sem.fastrtps_port7417_mutex",
    )
    _make(d, young, young + "_el", age=0.0)
    others = (
        "fastrtps_notours",
        "fastrtps_port12x",
        "fastrtps_0123",
        "sem.other_mutex",
        "cyclonedds_x",
        "fastrtps_0123456789abcdef_xx",
        "lttng-ust-wait-6",
    )
    _make(d, *others)
    holders = [
        _Holder("lock", d / (locked + "_el")),
        _Holder("shlock", d / (shared + "_sl")),
        _Holder("map", d / mapped),
    ]
    try:
        preview = shm_cleanup.cleanup(d, grace=5.0, dry_run=True)
        report = shm_cleanup.cleanup(d, grace=5.0)
        left = sorted(p.name for p in d.iterdir())
    finally:
        for h in holders:
            h.close()
    expected_removed = sorted(
        [dead, dead + "_el", dead_port, dead_port + "_el", "sem.fastrtps_port7417_mutex"]
    )
    assert sorted(preview.removed) == expected_removed
    assert sorted(report.removed) == expected_removed
    assert sorted(report.kept_live) == sorted([locked, shared, mapped])
    assert report.kept_young == (young,)
    assert left == sorted(
        set(others)
        | {
            locked,
            locked + "_el",
            shared,
            shared + "_sl",
            mapped,
            "sem.fastrtps_port7413_mutex",
            young,
            young + "_el",
        }
    )
    # once the holders are gone, the same families are dead and go too; strangers still stay
    again = shm_cleanup.cleanup(d, grace=5.0)
    assert sorted(again.removed) == sorted(
        [locked, locked + "_el", shared, shared + "_sl", mapped, "sem.fastrtps_port7413_mutex"]
    )
    assert sorted(p.name for p in d.iterdir()) == sorted(set(others) | {young, young + "_el"})


def test_flock_probe_sees_another_process_lock(tmp_path):
    f = tmp_path / "fastrtps_port1_el"
    f.write_bytes(b"")
    assert not shm_cleanup.is_flock_held(f)
    h = _Holder("lock", f)
    try:
        assert shm_cleanup.is_flock_held(f)
    finally:
        h.close()
    assert not shm_cleanup.is_flock_held(f)
    assert not shm_cleanup.is_flock_held(tmp_path / "missing_el")


def _ros_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(HERE), env.get("PYTHONPATH", "")])
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)  # default transports: UDP + shared memory
    env.pop("FASTDDS_DEFAULT_PROFILES_FILE", None)
    return env


def _start(mode: str, *extra: str) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, str(PARTICIPANT), mode, *extra],
        env=_ros_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    line = proc.stdout.readline().strip()
    assert line == f"ready {proc.pid}", proc.stderr.read() if proc.poll() is not None else line
    return proc


def _owned_families(pid: int) -> set[str]:
    """Families whose lock file the process holds (by inode, from /proc/locks)."""
    held = set()
    with open("/proc/locks", encoding="utf-8") as f:
        for line in f:
            parts = line.split()
            if len(parts) >= 6 and parts[1] == "FLOCK" and parts[4] == str(pid):
                held.add(int(parts[5].rsplit(":", 1)[1]))
    owned = set()
    for base, fam in shm_cleanup.families().items():
        for p in fam.lock_files:
            try:
                if p.stat().st_ino in held:
                    owned.add(base)
            except FileNotFoundError:
                pass
    return owned


def _wait_owned(pid: int, timeout: float = 20.0) -> set[str]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        owned = _owned_families(pid)
        if any(not b.startswith("fastrtps_port") for b in owned):
            return owned
        time.sleep(0.2)
    pytest.fail(f"process {pid} created no Fast DDS shared-memory segment in {timeout:g} s")


@pytest.mark.integration
@pytest.mark.skipif(not Path("/dev/shm").is_dir(), reason="no /dev/shm")
@pytest.mark.skipif(importlib.util.find_spec("rclpy") is None, reason="needs the ROS 2 environment")
def test_kill9_leaves_segments_cleanup_removes_exactly_them():
    live = _start("echo")
    victim = _start("idle")
    try:
        live_owned = _wait_owned(live.pid)
        victim_owned = _wait_owned(victim.pid)
        assert live_owned.isdisjoint(victim_owned)
        os.kill(victim.pid, signal.SIGKILL)
        victim.wait(timeout=10)
        fams = shm_cleanup.families()
        left_behind = {b for b in victim_owned if b in fams}
        assert left_behind, "kill -9 left no segment behind (nothing to test)"
        live_files = {p.name for b in live_owned for p in fams[b].files}
        # grace 0 on just these families: liveness alone must decide
        report = shm_cleanup.cleanup(grace=0.0, only=left_behind | live_owned)
        after = shm_cleanup.families()
        data_segments = {b for b in left_behind if not b.startswith("fastrtps_port")}
        assert data_segments, "the victim's data segment must have been left behind"
        assert not (data_segments & set(after)), f"still present: {data_segments & set(after)}"
        # the victim's ports go too, unless the live peer still maps one (it writes to it)
        used = shm_cleanup.paths_in_use()
        for base in left_behind & set(after):
            assert base.startswith("fastrtps_port") and base in report.kept_live
            assert any(str(p.resolve()) in used for p in after[base].files)
        assert set(report.removed) >= {p.name for b in data_segments for p in fams[b].files}
        assert set(report.kept_live) >= live_owned
        assert live_files <= {p.name for b in live_owned if b in after for p in after[b].files}
        assert not live_files & set(report.removed)
        assert live.poll() is None
        # the live participant still works, and a fresh participant exchanges messages with it
        ping = subprocess.run(
            [sys.executable, str(PARTICIPANT), "ping", "30"],
            env=_ros_env(),
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert ping.returncode == 0 and "pong" in ping.stdout, ping.stdout + ping.stderr
    finally:
        for proc in (victim, live):
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait(timeout=10)
