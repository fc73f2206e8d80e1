"""`ltl-coord run --fault SPEC`: the fault specifications the orchestrator injects.

`parse_fault(text)` is the entry point: it reads the kind (the name before the first `:` or `@`)
and hands the rest to that kind's parser (one function per kind, in `_PARSERS`), which returns a
frozen dataclass. Kinds of this module (process faults):

- `kill-agent:ID@T[,restart-after:S]`: at sim time T [s] the orchestrator sends SIGKILL to agent
  ID's process group; with `restart-after:S` it starts the same agent command again S wall
  seconds later (the node resumes from the event history and the simulator's copy of its last
  command), without it the simulator names the silent agent and the run stops (exit 3).
- `kill-sim@T`: at sim time T [s] the orchestrator sends SIGKILL to the simulator's process group.
- `partition:ID@T,for:S` (`--hosts netns`): at sim time T [s] every UDP datagram on agent ID's
  link is dropped, both directions, for S wall seconds; then the link's loss is what it was.
- `slow-agent:ID,step:S`: agent ID's control step takes at least S wall seconds for the whole run
  (a slower on-board computer: its node waits out the rest of S after each observation it
  answers; passed as its `min_step_time` parameter). In realtime its commands come late and the
  overload rules respond; in lockstep it only slows the run.
- `stall-agent:ID@T+D`, `stall-agents:ID,ID,...@T+D`, `stall-all@T+D` (every agent) and
  `stall-sim@T+D`: at sim time T [s] the orchestrator sends SIGSTOP to those process groups and
  SIGCONT D wall seconds later (a process that does not run for a while: a loaded host, a
  debugger, a swapped-out robot computer). In lockstep a stall only delays the run; in realtime
  the stalled agents' held commands expire and their robots brake on their failsafe law
  (`ltl_coord_core.control.failsafe`) until they answer again; a stall longer than
  `--step-timeout` stops the run naming them (exit 3).
- `events:delay=S,drop=P,dup=P,reorder=P,seed=N` (any subset): every agent node injects these faults
  on the goal events it receives (`ltl_coord_core.event_faults`: bounds, re-publication); passed
  to the agents as their `event_faults` parameter. At most one per run.

`check_faults(faults, agent_ids, step_timeout)` checks what needs the scenario and the run options
(agent ids, the restart delay against the lockstep timeout). Every error is a `CliError` naming the
spec and what is wrong.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from ltl_coord_cli.errors import CliError
from ltl_coord_core.event_faults import EventFaults, EventFaultsError, parse_event_faults

KIND_RE = re.compile(r"[a-z][a-z-]*")


@dataclass(frozen=True)
class KillAgent:
    """SIGKILL agent `agent_id` at sim time `at`; restart it `restart_after` wall seconds later."""

    spec: str
    agent_id: int
    at: float  # [s] sim time
    restart_after: float | None = None  # [s] wall; None = no restart


@dataclass(frozen=True)
class KillSimulator:
    """SIGKILL the simulator at sim time `at`."""

    spec: str
    at: float  # [s] sim time


@dataclass(frozen=True)
class Partition:
    """Cut agent `agent_id`'s link at sim time `at` for `duration` wall seconds."""

    spec: str
    agent_id: int
    at: float  # [s] sim time
    duration: float  # [s] wall


@dataclass(frozen=True)
class Stall:
    """SIGSTOP agents `agent_ids` (None: every agent) and/or the simulator at sim time `at`,
    SIGCONT `duration` wall seconds later."""

    spec: str
    agent_ids: tuple[int, ...] | None  # None: every agent of the scenario
    simulator: bool
    at: float  # [s] sim time
    duration: float  # [s] wall


@dataclass(frozen=True)
class EventFaultSpec:
    """Faults injected on the goal events every agent receives."""

    spec: str
    faults: EventFaults

    @property
    def parameter(self) -> str:
        """The agent nodes' `event_faults` parameter value."""
        return self.faults.to_text()


@dataclass(frozen=True)
class SlowAgent:
    """Agent `agent_id`'s control step takes at least `step` wall seconds."""

    spec: str
    agent_id: int
    step: float  # [s] wall


ProcessFault = KillAgent | KillSimulator


def _error(spec: str, problem: str) -> CliError:
    return CliError(f"--fault {spec!r}: {problem}")


def _time(spec: str, text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise _error(spec, f"{what} {text!r} is not a number") from None
    if not math.isfinite(value):
        raise _error(spec, f"{what} must be finite, got {text!r}")
    if value < 0:
        raise _error(spec, f"{what} must not be negative, got {text}")
    return value


def _agent_at(spec: str, rest: str, form: str) -> tuple[int, str, str]:
    """`:ID@T[,OPTION]` of an agent's fault: (the agent id, T's text, OPTION's text or '')."""
    if not rest.startswith(":"):
        raise _error(spec, form)
    head, _, option = rest[1:].partition(",")
    agent, at_sign, at = head.partition("@")
    if not at_sign:
        raise _error(spec, f"no time: {form}")
    if not re.fullmatch(r"[0-9]+", agent.strip()):
        raise _error(spec, f"agent id {agent.strip()!r} is not a non-negative integer")
    return int(agent), at.strip(), option


def _parse_kill_agent(spec: str, rest: str) -> KillAgent:
    form = "expected kill-agent:ID@T[,restart-after:S]"
    agent, at, option = _agent_at(spec, rest, form)
    restart = None
    if option:
        name, colon, value = option.partition(":")
        if name.strip() != "restart-after" or not colon:
            raise _error(spec, f"unknown option {option!r}: {form}")
        restart = _time(spec, value.strip(), "restart-after")
    return KillAgent(spec, agent, _time(spec, at, "time T"), restart)


def _parse_partition(spec: str, rest: str) -> Partition:
    form = "expected partition:ID@T,for:S"
    agent, at, option = _agent_at(spec, rest, form)
    name, colon, value = option.partition(":")
    if name.strip() != "for" or not colon:
        raise _error(spec, f"no duration: {form}")
    duration = _time(spec, value.strip(), "duration S")
    if duration <= 0:
        raise _error(spec, f"duration S must be positive, got {value.strip()}")
    return Partition(spec, agent, _time(spec, at, "time T"), duration)


def _parse_slow_agent(spec: str, rest: str) -> SlowAgent:
    form = "expected slow-agent:ID,step:S"
    agent, comma, option = rest[1:].partition(",") if rest.startswith(":") else ("", "", "")
    name, colon, value = option.partition(":")
    if not comma or name.strip() != "step" or not colon:
        raise _error(spec, form)
    if not re.fullmatch(r"[0-9]+", agent.strip()):
        raise _error(spec, f"agent id {agent.strip()!r} is not a non-negative integer")
    step = _time(spec, value.strip(), "step")
    if not 0 < step <= 60:
        raise _error(spec, f"step {step:g} s is not in (0, 60] s")
    return SlowAgent(spec, int(agent), step)


def _at_plus(spec: str, text: str, form: str) -> tuple[float, float]:
    """`T+D` of a stall: (T [s] sim, D [s] wall, positive)."""
    at, plus, duration = text.partition("+")
    if not plus:
        raise _error(spec, f"no duration: {form}")
    d = _time(spec, duration.strip(), "duration D")
    if d <= 0:
        raise _error(spec, f"duration D must be positive, got {duration.strip()}")
    return _time(spec, at.strip(), "time T"), d


def _parse_stall_agents(spec: str, rest: str, form: str) -> Stall:
    if not rest.startswith(":"):
        raise _error(spec, form)
    ids, at_sign, when = rest[1:].partition("@")
    if not at_sign:
        raise _error(spec, f"no time: {form}")
    agents = []
    for part in ids.split(","):
        if not re.fullmatch(r"[0-9]+", part.strip()):
            raise _error(spec, f"agent id {part.strip()!r} is not a non-negative integer")
        agents.append(int(part))
    if len(set(agents)) != len(agents):
        raise _error(spec, "an agent id is named twice")
    at, duration = _at_plus(spec, when, form)
    return Stall(spec, tuple(agents), False, at, duration)


def _parse_stall_agent(spec: str, rest: str) -> Stall:
    form = "expected stall-agent:ID@T+D"
    stall = _parse_stall_agents(spec, rest, form)
    if stall.agent_ids is not None and len(stall.agent_ids) != 1:
        raise _error(spec, f"one agent id: {form} (several: stall-agents:ID,ID@T+D)")
    return stall


def _parse_stall_many(spec: str, rest: str) -> Stall:
    return _parse_stall_agents(spec, rest, "expected stall-agents:ID,ID,...@T+D")


def _parse_stall_all(spec: str, rest: str) -> Stall:
    if not rest.startswith("@"):
        raise _error(spec, "expected stall-all@T+D")
    at, duration = _at_plus(spec, rest[1:], "expected stall-all@T+D")
    return Stall(spec, None, False, at, duration)


def _parse_stall_sim(spec: str, rest: str) -> Stall:
    if not rest.startswith("@"):
        raise _error(spec, "expected stall-sim@T+D")
    at, duration = _at_plus(spec, rest[1:], "expected stall-sim@T+D")
    return Stall(spec, (), True, at, duration)


def _parse_kill_sim(spec: str, rest: str) -> KillSimulator:
    if not rest.startswith("@"):
        raise _error(spec, "expected kill-sim@T")
    return KillSimulator(spec, _time(spec, rest[1:].strip(), "time T"))


def _parse_events(spec: str, rest: str) -> EventFaultSpec:
    if not rest.startswith(":") or not rest[1:].strip():
        raise _error(spec, "expected events:delay=S,drop=P,dup=P,reorder=P,seed=N (any subset)")
    try:
        return EventFaultSpec(spec, parse_event_faults(rest[1:]))
    except EventFaultsError as exc:
        raise _error(spec, str(exc)) from None


_PARSERS: dict[str, Callable[[str, str], object]] = {
    "kill-agent": _parse_kill_agent,
    "kill-sim": _parse_kill_sim,
    "partition": _parse_partition,
    "stall-agent": _parse_stall_agent,
    "stall-agents": _parse_stall_many,
    "stall-all": _parse_stall_all,
    "stall-sim": _parse_stall_sim,
    "events": _parse_events,
    "slow-agent": _parse_slow_agent,
}


def parse_fault(text: str):
    """The frozen dataclass of one `--fault` spec; `CliError` naming the spec and the problem."""
    spec = text.strip()
    match = KIND_RE.match(spec)
    kind = match.group(0) if match else ""
    parser = _PARSERS.get(kind)
    if parser is None:
        raise _error(text, f"unknown fault kind {kind or spec!r} (kinds: {', '.join(_PARSERS)})")
    return parser(spec, spec[len(kind) :])


def check_faults(faults: Iterable[object], agent_ids: Iterable[int], step_timeout: float) -> None:
    """What a spec alone cannot tell: the agent exists, a restart comes before the lockstep timeout,
    no kill of a process that an earlier kill (in sim time) left dead (no restart; the simulator)."""
    ids = sorted(agent_ids)
    gone: dict[str, str] = {}  # target -> the spec that killed it for good
    for f in sorted(faults, key=lambda f: getattr(f, "at", 0.0)):
        if isinstance(f, Stall):
            unknown = [a for a in f.agent_ids or () if a not in ids]
            if unknown:
                raise _error(
                    f.spec, f"unknown agent id {unknown[0]} (scenario ids: {', '.join(map(str, ids))})"
                )
            continue
        if isinstance(f, Partition | SlowAgent):
            if f.agent_id not in ids:
                raise _error(
                    f.spec, f"unknown agent id {f.agent_id} (scenario ids: {', '.join(map(str, ids))})"
                )
            continue
        if isinstance(f, KillAgent):
            if f.agent_id not in ids:
                raise _error(
                    f.spec, f"unknown agent id {f.agent_id} (scenario ids: {', '.join(map(str, ids))})"
                )
            if f.restart_after is not None and f.restart_after >= step_timeout:
                raise _error(
                    f.spec,
                    f"restart-after {f.restart_after:g} s is not shorter than the "
                    f"step timeout {step_timeout:g} s: the simulator would stop the "
                    f"run before the agent is back (raise --step-timeout)",
                )
            target = f"agent_{f.agent_id}"
        elif isinstance(f, KillSimulator):
            target = "simulator"
        else:
            continue
        if target in gone:
            raise _error(f.spec, f"{target} is already killed (no restart) by {gone[target]!r}")
        if getattr(f, "restart_after", None) is None:
            gone[target] = f.spec
