"""scripts/setup: prerequisites and failure messages, and the idempotent fast path."""

from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SETUP = ROOT / "scripts" / "setup"


def _load_setup_module():
    loader = importlib.machinery.SourceFileLoader("ltl_coord_setup", str(SETUP))
    spec = importlib.util.spec_from_loader("ltl_coord_setup", loader)
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module


def _path_with_only(tmp_path: Path, *tools: str) -> str:
    """A PATH holding only `tools` (symlinks to the real ones)."""
    bindir = tmp_path / "bin"
    bindir.mkdir()
    for tool in tools:
        real = subprocess.run(
            ["bash", "-c", f"command -v {tool}"], capture_output=True, text=True
        ).stdout.strip()
        if real:
            (bindir / tool).symlink_to(real)
    return str(bindir)


def test_missing_cmake_and_compilers_are_named(tmp_path):
    env = dict(os.environ, PATH=_path_with_only(tmp_path, "env"))
    proc = subprocess.run([sys.executable, str(SETUP)], capture_output=True, text=True, env=env)
    assert proc.returncode == 1
    assert "step 'prerequisites'" in proc.stderr
    assert "cmake" in proc.stderr and "C compiler" in proc.stderr and "C++ compiler" in proc.stderr


def test_only_cmake_missing_names_only_cmake(tmp_path):
    env = dict(os.environ, PATH=_path_with_only(tmp_path, "env", "cc", "c++", "gcc", "g++"))
    proc = subprocess.run([sys.executable, str(SETUP)], capture_output=True, text=True, env=env)
    assert proc.returncode == 1
    assert "missing cmake" in proc.stderr
    assert "compiler" not in proc.stderr


def test_network_failure_is_reported_as_unreachable_index():
    setup = _load_setup_module()
    pip_output = (
        "WARNING: Retrying (Retry(total=4...)) after connection broken by "
        "'NewConnectionError(...: Failed to establish a new connection: [Errno -3] "
        "Temporary failure in name resolution')'\nERROR: No matching distribution found for numpy==2.4.6\n"
    )
    message = setup.pip_hint(pip_output)
    assert message.startswith("cannot reach the Python package index")


def test_unavailable_pin_is_named():
    setup = _load_setup_module()
    message = setup.pip_hint("ERROR: No matching distribution found for foo==1.0\n")
    assert "foo==1.0" in message


def test_second_run_rebuilds_nothing():
    # scripts/test already ran setup once before this session started.
    start = time.monotonic()
    proc = subprocess.run([str(SETUP)], capture_output=True, text=True)
    elapsed = time.monotonic() - start
    assert proc.returncode == 0, proc.stderr
    assert "already built (nothing changed)" in proc.stdout
    assert "installing" not in proc.stdout and "building" not in proc.stdout
    assert elapsed < 15, f"idle set-up took {elapsed:.1f} s"
