"""Every QoS profile of the ltl-coord topics, in one place (agent node, simulator node, orchestrator).

- the per-step topics (`observation`, `control`) depend on the mode (`per_step`). Lockstep:
  reliable, volatile, depth 100 (`OBSERVATION`, `COMMAND`): the simulator waits for every command,
  so a lost sample would stall the run. Realtime: sensor data, best-effort KEEP_LAST 1
  (`OBSERVATION_REALTIME`, `COMMAND_REALTIME`): a sample that arrives late is worth nothing to a
  controller on the wall clock, so a lost datagram is not resent (a reliable writer resends it only
  after its next heartbeat, and the command then arrives after its step); the agent answers the
  next observation, the simulator holds the newest command within `held_age_max` and then applies
  its failsafe law, and both count what was lost from the step numbers.
- `status`, `resume` (a restarted agent's ResumeRequest) and `restore` (the simulator's Restore
  answer): reliable, volatile in both modes (`STATUS`, `RESUME`); depth 100 leaves room for a
  slow subscriber without blocking the publisher (KEEP_LAST never blocks).
- goal events (`/events`): reliable + transient-local with KEEP_ALL history, so an agent (or an
  observer) that joins late still receives every event of the run, in order; KEEP_ALL on both
  sides also means no event is ever replaced by a newer one. Resource limits are the DDS defaults
  (unlimited samples) — a run has at most a few hundred events.
- plans (`plan`): reliable + transient-local, depth 1 (one plan per agent, published once).
- observers and visualisation (`/agent_<id>/state`, `/team/poses`, `/team/markers`, `/monitor`),
  published at the observer rate: best-effort, depth 1 — RViz and progress displays want the newest
  sample and must never slow the run down (a reliable subscriber does not match them).
- `/clock` (observer rate): best-effort depth 1, the profile rclpy's TimeSource subscribes with
  (rclpy 7, `time_source.py`); a reliable publisher would match it too, but costs acknowledgements.
"""

from __future__ import annotations

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

COMMAND = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
OBSERVATION = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
# realtime per-step topics: the newest sample, never a resent stale one
COMMAND_REALTIME = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
OBSERVATION_REALTIME = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
# a restarted agent's resume request and the simulator's answer: every one must arrive
RESUME = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
STATUS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
EVENTS = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
PLAN = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
OBSERVER = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
CLOCK = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)


def per_step(mode: str) -> tuple[QoSProfile, QoSProfile]:
    """(observation, command) profiles of `mode` ("lockstep" or "realtime")."""
    if mode == "realtime":
        return OBSERVATION_REALTIME, COMMAND_REALTIME
    if mode == "lockstep":
        return OBSERVATION, COMMAND
    raise ValueError(f"mode {mode!r} is not lockstep or realtime")


# No QoS event handlers on the per-step topics: rclpy adds every handler to the wait set of every
# executor wake-up, which was the largest CPU cost of a lockstep step (profiled: ~40 % of the
# simulator's and agents' CPU). All endpoints of the project use the profiles above, so the
# "incompatible QoS" warnings these handlers would give cannot occur between our nodes.
NO_PUB_EVENTS = PublisherEventCallbacks(use_default_callbacks=False)
NO_SUB_EVENTS = SubscriptionEventCallbacks(use_default_callbacks=False)

# Topic names. Agent topics are relative: they resolve in the node's namespace `/agent_<id>`.
OBSERVATION_TOPIC = "observation"  # simulator -> agent, per step: Observation (`per_step` QoS)
STATE_TOPIC = "state"  # simulator -> people and tools, observer rate: AgentState (OBSERVER QoS)
CONTROL_TOPIC = "control"  # agent -> simulator, per step: ControlInput (`per_step` QoS)
STATUS_TOPIC = "status"
PLAN_TOPIC = "plan"
RESTORE_TOPIC = "restore"  # simulator -> restarted agent: Restore, its last accepted command (RESUME QoS)
RESUME_TOPIC = "resume"  # agent -> simulator: ResumeRequest (RESUME QoS)
EVENTS_TOPIC = "/events"
CLOCK_TOPIC = "/clock"
MONITOR_TOPIC = "/monitor"
POSES_TOPIC = "/team/poses"
MARKERS_TOPIC = "/team/markers"
START_SERVICE = "/simulator/start"


def agent_namespace(agent_id: int) -> str:
    """The namespace of agent `agent_id`'s node and topics."""
    return f"/agent_{int(agent_id)}"


def agent_topic(agent_id: int, name: str) -> str:
    """Absolute name of agent topic `name` (e.g. `/agent_3/control`), for the simulator."""
    return f"{agent_namespace(agent_id)}/{name}"
