"""The core package (`src/ltl_coord_core`) is pure Python: no ROS import anywhere in it.

Every core module is imported in a fresh interpreter (`python -I`: no PYTHONPATH, so neither the
colcon install nor the ROS packages of the environment are on the path) that sees only the core's
source folder and the venv's third-party packages, with an import hook that refuses and records
every ROS module (rclpy, rosidl, the message package, the ament index, the ROS helper package).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "src" / "ltl_coord_core"

FORBIDDEN = (
    "rclpy",
    "rosidl",
    "rcl_interfaces",
    "builtin_interfaces",
    "rosgraph_msgs",
    "std_msgs",
    "ltl_coord_msgs",
    "ltl_coord_ros",
    "ament_index_python",
)

PROBE = r"""
import importlib, importlib.abc, json, pkgutil, sys

forbidden = tuple(json.loads(sys.argv[2]))
refused = []

class RefuseRos(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0].startswith(forbidden):
            refused.append(name)
            raise ImportError(f"{name} is not importable in the pure core")
        return None

sys.meta_path.insert(0, RefuseRos())
sys.path.insert(0, sys.argv[1])
import ltl_coord_core
modules = ["ltl_coord_core"]
for info in pkgutil.walk_packages(ltl_coord_core.__path__, "ltl_coord_core."):
    importlib.import_module(info.name)
    modules.append(info.name)
loaded = sorted(m for m in sys.modules if m.split(".")[0].startswith(forbidden))
print(json.dumps({"file": ltl_coord_core.__file__, "modules": modules, "refused": refused,
                  "loaded": loaded}))
"""


def test_every_core_module_imports_without_ros() -> None:
    result = subprocess.run(
        [sys.executable, "-I", "-c", PROBE, str(CORE), json.dumps(FORBIDDEN)],
        capture_output=True,
        text=True,
        cwd="/",
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert Path(report["file"]).resolve().is_relative_to(CORE.resolve())
    expected = {
        "ltl_coord_core." + ".".join(p.relative_to(CORE / "ltl_coord_core").with_suffix("").parts)
        for p in (CORE / "ltl_coord_core").rglob("*.py")
        if p.name != "__init__.py"
    }
    assert expected <= set(report["modules"]), sorted(expected - set(report["modules"]))
    assert report["refused"] == [] and report["loaded"] == []


def test_the_probe_notices_a_ros_import() -> None:
    probe = PROBE.replace("import ltl_coord_core\n", "import ltl_coord_core\nimport rclpy\n", 1)
    result = subprocess.run(
        [sys.executable, "-I", "-c", probe, str(CORE), json.dumps(FORBIDDEN)],
        capture_output=True,
        text=True,
        cwd="/",
        timeout=120,
    )
    assert result.returncode != 0 and "rclpy is not importable in the pure core" in result.stderr


def test_no_core_source_mentions_rclpy() -> None:
    hits = [
        f"{p.relative_to(ROOT)}:{n}"
        for p in sorted(CORE.rglob("*"))
        if p.is_file() and "__pycache__" not in p.parts
        for n, line in enumerate(p.read_text(errors="replace").splitlines(), 1)
        if "rclpy" in line
    ]
    assert hits == []
