"""The ROS_DOMAIN_ID lease keeps its locks in a private directory and never writes through a
planted symlink or over a file it did not create."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from ltl_coord_cli.launch.domain_lease import PID_LINE, LeaseError, acquire_domain_id, lock_dir


@pytest.fixture
def locks(tmp_path, monkeypatch) -> Path:
    path = tmp_path / "locks"
    monkeypatch.setenv("LTL_COORD_LOCK_DIR", str(path))
    return path


def test_the_directory_is_created_private(locks):
    assert lock_dir() == locks
    info = os.lstat(locks)
    assert stat.S_IMODE(info.st_mode) == 0o700 and info.st_uid == os.getuid()


def test_default_directory_is_per_user(monkeypatch, tmp_path):
    monkeypatch.delenv("LTL_COORD_LOCK_DIR", raising=False)
    runtime = tmp_path / "runtime"
    runtime.mkdir(mode=0o700)
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(runtime))
    assert lock_dir() == runtime / "ltl-coord-domains"
    monkeypatch.delenv("XDG_RUNTIME_DIR")
    assert lock_dir().name == f"ltl-coord-domains-{os.getuid()}"


def test_a_planted_symlink_is_refused_and_its_target_untouched(locks, tmp_path):
    lock_dir()
    victim = tmp_path / "victim.txt"
    victim.write_text("precious data\n")
    (locks / "domain-150.lock").symlink_to(victim)
    with pytest.raises(LeaseError, match="is a symlink"):
        acquire_domain_id(range(150, 151))
    assert victim.read_text() == "precious data\n"


def test_a_symlinked_directory_is_refused(tmp_path, monkeypatch):
    real = tmp_path / "real"
    real.mkdir(mode=0o700)
    link = tmp_path / "link"
    link.symlink_to(real)
    monkeypatch.setenv("LTL_COORD_LOCK_DIR", str(link))
    with pytest.raises(LeaseError, match="not a directory"):
        lock_dir()


def test_a_directory_others_can_write_is_refused(locks):
    locks.mkdir(mode=0o700)
    os.chmod(locks, 0o777)
    with pytest.raises(LeaseError, match="mode 777"):
        lock_dir()


@pytest.mark.skipif(os.getuid() != 0, reason="needs root to give the directory to another user")
def test_a_directory_of_another_user_is_refused(locks):
    locks.mkdir(mode=0o700)
    os.chown(locks, 1, 1)
    with pytest.raises(LeaseError, match="belongs to uid 1"):
        lock_dir()


def test_a_longer_file_is_never_truncated(locks):
    lock_dir()
    path = locks / "domain-160.lock"
    path.write_text("not a lock file, but some other content of this user\n")
    before = path.read_bytes()
    lease = acquire_domain_id(range(160, 161))
    try:
        assert lease.domain_id == 160
        assert path.read_bytes() == before
    finally:
        lease.release()


def test_a_new_lock_holds_the_pid_and_excludes_a_second_lease(locks):
    first = acquire_domain_id(range(170, 172))
    try:
        path = lock_dir() / "domain-170.lock"
        assert first.domain_id == 170
        assert path.read_bytes() == f"{os.getpid():>10}\n".encode() and path.stat().st_size == PID_LINE
        assert stat.S_IMODE(path.stat().st_mode) == 0o600
        second = acquire_domain_id(range(170, 172))  # flock is per open file: 170 is taken
        try:
            assert second.domain_id == 171
        finally:
            second.release()
    finally:
        first.release()
