"""The agent's event subscription with injected faults (parameter `event_faults`): every GoalReached
received passes through this agent's own `EventInjector` (seeded by the fault seed and the agent
id) and is handed on when due, from a steady-clock timer that runs only while something is queued.
When losses are injected the agent re-publishes each of its own events (`Republisher`: a bounded
number of copies), so every agent still receives every event."""

from __future__ import annotations

from collections.abc import Callable

from rclpy.clock import Clock
from rclpy.node import Node

from ltl_coord_core.event_faults import EventFaults, EventInjector, Republisher
from ltl_coord_msgs.msg import GoalReached

FAULT_TICK = 0.005  # [s] steady time between two looks at the injected-fault queues (only while busy)


class FaultyEventLink:
    def __init__(
        self,
        node: Node,
        faults: EventFaults,
        agent_id: int,
        clock: Clock,
        publish: Callable[[GoalReached], None],
        deliver: Callable[[GoalReached], None],
    ) -> None:
        self.node = node
        self.clock = clock
        self.publish = publish  # an event onto the event topic (signed)
        self.deliver = deliver
        self.link: EventInjector[GoalReached] = EventInjector(faults, stream=agent_id)
        self.republisher: Republisher[GoalReached] | None = Republisher() if faults.drop > 0 else None
        self.timer = node.create_timer(FAULT_TICK, self.tick, clock=clock)
        self.timer.cancel()
        node.get_logger().info(
            f"injecting event faults {faults.to_text()}"
            + ("; re-publishing own events" if self.republisher else "")
        )

    def now(self) -> float:
        return self.clock.now().nanoseconds * 1e-9  # [s] steady

    def tick(self) -> None:
        """Re-publish what is due, deliver what is due; run the timer while something is queued."""
        now = self.now()
        if self.republisher is not None:
            for msg in self.republisher.due(now):
                self.publish(msg)
        for msg in self.link.due(now):
            self.deliver(msg)
        if not (len(self.link) or (self.republisher is not None and len(self.republisher))):
            self.timer.cancel()
        elif self.timer.is_canceled():
            self.timer.reset()

    def received(self, m: GoalReached) -> None:
        """A GoalReached from the event topic: into the injector (logged when a fault hit it)."""
        stats = self.link.stats
        before = (stats.dropped, stats.duplicated, stats.held)
        self.link.push(self.now(), m, key=(m.turn, m.agent_id, m.step))
        what = [
            name
            for name, b, a in zip(
                ("dropped", "duplicated", "held back"), before, (stats.dropped, stats.duplicated, stats.held)
            )
            if a > b
        ]
        if what:
            self.node.get_logger().info(
                f"event fault: {' and '.join(what)} a delivery of turn {m.turn} (so far "
                f"{stats.dropped} dropped, {stats.duplicated} duplicated, {stats.held} held back "
                f"of {stats.received} received)"
            )
        self.tick()

    def published(self, msg: GoalReached) -> None:
        """One of this agent's own events was published: re-publish it later when losses are injected."""
        if self.republisher is not None:
            self.republisher.add(self.now(), msg)
            self.tick()
