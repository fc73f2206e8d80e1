"""The verdict of one `ltl-coord check` check."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class CheckResult:
    name: str
    ok: bool
    detail: str
    violations: tuple[str, ...] = field(default=())
