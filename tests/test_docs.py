"""Every command in README.md and docs/*.md runs: the fenced blocks marked `sh runnable`.

Rules of the documentation (checked here):
- every ```sh block is either `sh runnable` or `sh not-runnable: REASON` (a reason is required);
- a block whose info string has `file=NAME` (e.g. ```yaml file=my_team.yaml) is written to NAME in
  the working directory before the commands run, so examples can use the files they show;
- every relative link to a file of the repository resolves.

Each runnable block runs as one bash script (`set -e`), in a fresh working directory holding
links to the repository's `scenarios/`, `src/` and `docs/` and the `file=` blocks; `scripts/...`
is called by its absolute path in the repository (the scripts find the repository from their own
location).
Rewriting, so that the commands run here in minutes instead of hours:
- `scripts/ltl-coord run` in the foreground: its `--duration` becomes `1` (appended when absent),
  `--no-plot` is appended (the figures, animation and report have their own tests, and
  `ltl-coord report` lines in the docs make them), its `--out` stays; a run started in the
  background (`&`) keeps its duration (the block inspects it while it runs);
- `ROS_DOMAIN_ID=42` becomes the domain this test session leased;
- the whole-suite and benchmark commands of `SUBSTITUTIONS` (minutes to hours long) are replaced
  by the reduced form the table gives.
"""

from __future__ import annotations

import os
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```(\S*)[ \t]*(.*?)\n(.*?)^```[ \t]*$", re.DOTALL | re.MULTILINE)
RUN_DURATION = "1"  # [s] sim, every foreground `ltl-coord run`
BLOCK_TIMEOUT = 300  # [s] wall, one block

# command prefix -> what runs instead (the commands' own tests cover them in full)
SUBSTITUTIONS = {
    "scripts/test --run-slow": "scripts/test tests/test_scene.py -q --run-slow",
    "scripts/test -k ltl": "scripts/test tests/test_ltl_parser.py -k ltl -q",
    'scripts/test -m "not integration"': 'scripts/test -m "not integration" tests/test_scene.py -q',
    "scripts/test": "scripts/test tests/test_scene.py -q",
    "scripts/lint": "scripts/lint src/ltl_coord_core/ltl_coord_core/scene.py",
    "scripts/ltl-coord bench ltl": "scripts/ltl-coord bench ltl --help",
    "scripts/ltl-coord bench all": "scripts/ltl-coord bench all --help",
    "scripts/ltl-coord bench foxglove": "scripts/ltl-coord bench foxglove --help",
    "scripts/ltl-coord bench endurance": "scripts/ltl-coord bench endurance --duration 20 --window 10",
    "scripts/ltl-coord campaign --runs 500 --seed 2026": "scripts/ltl-coord campaign --runs 2 --seed 2026 --duration 2",
    "scripts/ltl-coord campaign --runs 50 --ros-runs 3": "scripts/ltl-coord campaign --runs 1 --ros-runs 1 --duration 2",
}


@dataclass(frozen=True)
class Block:
    doc: Path
    line: int
    lang: str
    info: str
    body: str

    @property
    def name(self) -> str:
        return f"{self.doc.relative_to(ROOT)}:{self.line}"


def blocks() -> list[Block]:
    out = []
    for doc in DOCS:
        text = doc.read_text(encoding="utf-8")
        for m in FENCE.finditer(text):
            out.append(
                Block(doc, text[: m.start()].count("\n") + 1, m.group(1), m.group(2).strip(), m.group(3))
            )
    return out


def _strip_comment(line: str) -> str:
    """`line` without its shell comment (a `#` after whitespace, outside quotes)."""
    quote = ""
    for n, ch in enumerate(line):
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (n == 0 or line[n - 1].isspace()):
            return line[:n]
    return line


def rewrite(line: str, domain: str) -> str:
    """One command line as the test runs it (see the module doc)."""
    code = _strip_comment(line).rstrip()
    code = code.replace("ROS_DOMAIN_ID=42", f"ROS_DOMAIN_ID={domain}")
    for prefix, replacement in SUBSTITUTIONS.items():
        if code == prefix or code.startswith(prefix + " "):
            return replacement + code[len(prefix) :]
    if code.startswith("scripts/ltl-coord run") and not code.endswith("&"):
        if re.search(r"--duration\s+\S+", code):
            code = re.sub(r"--duration\s+\S+", f"--duration {RUN_DURATION}", code)
        else:
            code += f" --duration {RUN_DURATION}"
        if "--no-plot" not in code:
            code += " --no-plot"
    return code


def runnable() -> list[Block]:
    return [b for b in blocks() if b.lang == "sh" and b.info == "runnable"]


def test_every_sh_block_is_classified_and_not_runnable_ones_say_why():
    for b in blocks():
        if b.lang in ("sh", "bash", "console", "shell"):
            assert b.lang == "sh", f"{b.name}: write command blocks as ```sh runnable"
            assert b.info == "runnable" or re.fullmatch(r"not-runnable: \S.*", b.info), (
                f"{b.name}: a command block is `sh runnable` or `sh not-runnable: REASON`, got {b.info!r}"
            )
    assert len(runnable()) >= 8


def test_relative_links_resolve():
    for doc in DOCS:
        for target in re.findall(r"\]\(([^)#:]+)\)", doc.read_text(encoding="utf-8")):
            assert (doc.parent / target).exists(), f"{doc.relative_to(ROOT)}: broken link {target}"


def test_readme_is_a_quick_start():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 200
    assert "scripts/ltl-coord run " in text and "scripts/test " in text


def test_rewriting():
    assert rewrite("scripts/ltl-coord run  # the paper", "7") == (
        f"scripts/ltl-coord run --duration {RUN_DURATION} --no-plot"
    )
    assert rewrite("scripts/ltl-coord run x.yaml --duration 60 --out r", "7") == (
        f"scripts/ltl-coord run x.yaml --duration {RUN_DURATION} --out r --no-plot"
    )
    assert rewrite("scripts/ltl-coord run --duration 20 --quiet &   # bg", "7") == (
        "scripts/ltl-coord run --duration 20 --quiet &"
    )
    assert rewrite("export ROS_DOMAIN_ID=42", "7") == "export ROS_DOMAIN_ID=7"
    assert rewrite("scripts/test                 # all", "7") == "scripts/test tests/test_scene.py -q"
    assert rewrite("scripts/ltl-coord buchi 'G F (a)' --format hoa   # x", "7") == (
        "scripts/ltl-coord buchi 'G F (a)' --format hoa"
    )


def _workdir(tmp_path: Path) -> Path:
    for name in ("scenarios", "src", "docs"):
        (tmp_path / name).symlink_to(ROOT / name)
    for b in blocks():
        m = re.search(r"\bfile=(\S+)", b.info)
        if m:
            (tmp_path / m.group(1)).write_text(b.body, encoding="utf-8")
    return tmp_path


@pytest.mark.integration
@pytest.mark.parametrize("block", runnable(), ids=lambda b: b.name)
def test_runnable_block(block: Block, tmp_path: Path):
    cwd = _workdir(tmp_path)
    domain = os.environ.get("ROS_DOMAIN_ID", "0")
    lines = [
        re.sub(r"(^|[\s;&|(])scripts/", rf"\g<1>{ROOT}/scripts/", rewrite(line, domain))
        for line in block.body.splitlines()
    ]
    script = "set -e\n" + "\n".join(line for line in lines if line.strip()) + "\n"
    proc = subprocess.run(
        ["bash", "-c", script],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=BLOCK_TIMEOUT,
        env=dict(os.environ),
        check=False,
    )
    assert proc.returncode == 0, (
        f"{block.name}:\n{script}\n--- stdout\n{proc.stdout[-3000:]}\n--- stderr\n{proc.stderr[-3000:]}"
    )
