"""The core package (`src/ltl_coord_core`) is pure Python: no ROS import anywhere in it; and the
command-line package keeps its layers (`ltl_coord_cli/__init__.py`): no import against them, no cycle.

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


# --- the layers of the command-line package (`ltl_coord_cli/__init__.py` names them) ---

CLI = ROOT / "src" / "ltl_coord_cli" / "ltl_coord_cli"
NODE_PACKAGES = ("ltl_coord_core", "ltl_coord_ros", "ltl_coord_agent", "ltl_coord_sim", "ltl_coord_viz")
ROS = ("rclpy",)
# layer (a folder of the CLI package, or a module of its top) -> the imports it must never make
LAYER_RULES: dict[str, tuple[str, ...]] = {
    "errors": ("ltl_coord_cli",),
    "outputs": (
        *ROS,
        "ltl_coord_cli.launch",
        "ltl_coord_cli.commands",
        "ltl_coord_cli.bench",
        "ltl_coord_cli.campaign",
    ),
    "launch": ("ltl_coord_cli.commands", "ltl_coord_cli.bench", "ltl_coord_cli.campaign"),
    "campaign": ("ltl_coord_cli.commands", "ltl_coord_cli.bench"),
    "bench": ("ltl_coord_cli.commands",),
}


def imported_modules(path: Path) -> list[tuple[int, str]]:
    """Every module `path` imports, anywhere in it (function bodies and TYPE_CHECKING blocks too),
    with its line; `from pkg import name` also as `pkg.name` (a submodule or a name in pkg)."""
    import ast

    found: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.lineno, node.module))
            found += [(node.lineno, f"{node.module}.{a.name}") for a in node.names]
    return found


def _within(module: str, prefixes: tuple[str, ...]) -> bool:
    return any(module == p or module.startswith(p + ".") for p in prefixes)


def layer_violations(cli: Path = CLI) -> list[str]:
    """`file:line imports module` for every import a layer of the CLI package must not make."""
    bad = []
    for layer, forbidden in LAYER_RULES.items():
        files = (
            [cli / f"{layer}.py"] if (cli / f"{layer}.py").is_file() else sorted((cli / layer).rglob("*.py"))
        )
        for path in files:
            for line, module in imported_modules(path):
                if _within(module, forbidden):
                    bad.append(f"{path.relative_to(cli.parent)}:{line} imports {module}")
    return bad


def module_name(path: Path, top: Path) -> str:
    parts = path.relative_to(top.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_cycles(top: Path = CLI) -> list[list[str]]:
    """The cycles of the module graph of package `top` (every import, lazy ones too)."""
    modules = {module_name(p, top): p for p in top.rglob("*.py")}
    graph = {
        m: sorted({d for _, d in imported_modules(p) if d in modules and d != m}) for m, p in modules.items()
    }
    cycles: list[list[str]] = []
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in graph[m]:
            if state.get(d) == 1:
                cycles.append(stack[stack.index(d) :] + [d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
    return cycles


def test_every_cli_layer_imports_only_the_layers_below_it() -> None:
    assert all((CLI / layer).exists() or (CLI / f"{layer}.py").exists() for layer in LAYER_RULES)
    assert layer_violations() == []


def test_the_cli_package_has_no_import_cycle() -> None:
    assert import_cycles() == []


def test_the_node_packages_and_the_core_never_import_the_cli() -> None:
    hits = [
        f"{p.relative_to(ROOT)}:{line} imports {module}"
        for package in NODE_PACKAGES
        for p in sorted((ROOT / "src" / package).rglob("*.py"))
        for line, module in imported_modules(p)
        if _within(module, ("ltl_coord_cli",))
    ]
    assert hits == []


def test_the_layer_rules_notice_a_wrong_import_and_a_cycle(tmp_path: Path) -> None:
    """A copy of the package with an outputs module importing the launch and rclpy, and two
    launch modules importing each other: each is reported by file and line."""
    import shutil

    copy = tmp_path / "ltl_coord_cli"
    shutil.copytree(CLI, copy, ignore=shutil.ignore_patterns("__pycache__"))
    report = copy / "outputs" / "report.py"
    report.write_text(report.read_text() + "\nimport rclpy\nfrom ltl_coord_cli.launch import hosts\n")
    lines = len(report.read_text().splitlines())
    assert layer_violations(copy) == [
        f"ltl_coord_cli/outputs/report.py:{lines - 1} imports rclpy",
        f"ltl_coord_cli/outputs/report.py:{lines} imports ltl_coord_cli.launch",
        f"ltl_coord_cli/outputs/report.py:{lines} imports ltl_coord_cli.launch.hosts",
    ]
    (copy / "launch" / "options.py").write_text("from ltl_coord_cli.launch import processes\n")
    (copy / "launch" / "processes.py").write_text("from ltl_coord_cli.launch.options import RunOptions\n")
    cycles = import_cycles(copy)
    assert [set(c) for c in cycles] == [{"ltl_coord_cli.launch.options", "ltl_coord_cli.launch.processes"}]


OUTPUTS_PROBE = r"""
import importlib, importlib.abc, json, pkgutil, sys

forbidden = tuple(json.loads(sys.argv[2]))
refused = []

class Refuse(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if any(name == f or name.startswith(f + ".") for f in forbidden):
            refused.append(name)
            raise ImportError(f"{name} is not importable from the outputs")
        return None

sys.meta_path.insert(0, Refuse())
for top in sys.argv[1].split(":"):
    sys.path.insert(0, top)
import ltl_coord_cli.outputs as outputs
modules = []
for info in pkgutil.walk_packages(outputs.__path__, "ltl_coord_cli.outputs."):
    importlib.import_module(info.name)
    modules.append(info.name)
print(json.dumps({"modules": modules, "refused": refused}))
"""


def test_every_outputs_module_imports_without_rclpy_or_the_launch() -> None:
    """In a fresh interpreter that sees only the CLI's and the core's sources and the venv's
    third-party packages: every outputs module imports with rclpy, the ROS helper package and the
    launch refused (so nothing they import pulls those in either)."""
    forbidden = ["rclpy", "ltl_coord_ros", "ltl_coord_cli.launch", "ltl_coord_cli.commands"]
    result = subprocess.run(
        [sys.executable, "-I", "-c", OUTPUTS_PROBE, f"{CLI.parent}:{CORE}", json.dumps(forbidden)],
        capture_output=True,
        text=True,
        cwd="/",
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    expected = {
        f"ltl_coord_cli.outputs.{p.stem}" for p in (CLI / "outputs").glob("*.py") if p.stem != "__init__"
    }
    assert set(report["modules"]) == expected and report["refused"] == []
