"""The count of refused messages per topic and reason (`rejected_messages` in summary.json and in
the agents' status)."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Rejections:
    by_topic: dict[str, dict[str, int]] = field(default_factory=dict)

    def add(self, topic: str, reason: str) -> bool:
        """Count one; True when it is the first refused on `topic` (the caller names its publishers)."""
        reasons = self.by_topic.setdefault(topic, {})
        first = not reasons
        reasons[reason] = reasons.get(reason, 0) + 1
        return first

    @property
    def total(self) -> int:
        return sum(sum(r.values()) for r in self.by_topic.values())

    def summary(self) -> dict[str, dict[str, int]]:
        return {t: dict(sorted(r.items())) for t, r in sorted(self.by_topic.items())}
