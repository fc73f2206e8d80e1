"""The orchestrator's side of `--fault kill-agent` / `kill-sim` / `partition`
(`ltl_coord_cli.launch.fault_spec`).

`ProcessFaultInjector.tick(sim_time, children)` is called from the supervision loop of
`launch.orchestrate.run_distributed`: when the run's sim time (from `/clock`) reaches a fault's T it sends
SIGKILL to that process group; a killed agent with `restart-after:S` is started again (the same
agent command, a new log file `agent_<id>.restart<n>.log`) S wall seconds later and replaces the
dead child in `children`. Until then its death is expected (`expected_dead`) and does not stop the
run; without a restart the simulator's step timeout (lockstep: an unanswered step; realtime: no
command) names the silent agent and stops the run.

`LinkFaultInjector.tick(sim_time)`, from the same loop: when the sim time reaches a partition's T
the agent's link drops every datagram (`VirtualHosts.set_loss`, 100%), and S wall seconds later it
has the run's loss again. The processes live on; whatever the reliable topics did not deliver
meanwhile is repaired once the link is back.

`StallInjector.tick(sim_time, children)`, from the same loop: when the sim time reaches a stall's T
the named process groups get SIGSTOP, and D wall seconds later SIGCONT; `release()` (the
orchestrator's cleanup) continues whatever is still stopped, so no process is left stopped.
"""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import IO, TYPE_CHECKING

from ltl_coord_cli.launch.fault_spec import KillAgent, KillSimulator, Partition, Stall

if TYPE_CHECKING:
    from ltl_coord_cli.launch.processes import Child


@dataclass
class _Pending:
    fault: KillAgent | KillSimulator
    target: str  # child name: "simulator" or "agent_<id>"
    killed_at: float | None = None  # time.monotonic() [s]
    restart_at: float | None = None  # time.monotonic() [s]
    restarted: bool = False


class ProcessFaultInjector:
    """Kills (and restarts) the children named by the faults; see the module doc."""

    def __init__(
        self, faults: Iterable[object], respawn: Callable[[int, int], Child], stream: IO[str] | None = None
    ) -> None:
        """`respawn(agent_id, n)` starts agent `agent_id` again (n-th restart) and returns its Child."""
        self.pending = [
            _Pending(f, f"agent_{f.agent_id}" if isinstance(f, KillAgent) else "simulator")
            for f in faults
            if isinstance(f, KillAgent | KillSimulator)
        ]
        self.respawn = respawn
        self.stream = stream
        self.log: list[str] = []  # one line per injected fault / restart
        self.killed: list[Child] = []  # the killed children (reaped)
        self.restarts = 0

    def _note(self, line: str) -> None:
        self.log.append(line)
        if self.stream is not None:
            self.stream.write(f"\nrun: {line}\n")
            self.stream.flush()

    def tick(self, sim_time: float, children: list[Child]) -> None:
        now = time.monotonic()
        for p in self.pending:
            if p.killed_at is None and sim_time >= p.fault.at:
                child = next((c for c in children if c.name == p.target), None)
                if child is None or child.popen.poll() is not None:
                    continue
                try:
                    os.killpg(child.popen.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                child.popen.wait()
                p.killed_at = now
                self.killed.append(child)
                self._note(
                    f"fault {p.fault.spec}: SIGKILL to {p.target} (pid {child.popen.pid}) at "
                    f"t = {sim_time:.2f} s sim"
                )
                restart = getattr(p.fault, "restart_after", None)
                if restart is not None:
                    p.restart_at = now + restart
            elif (
                isinstance(p.fault, KillAgent)
                and p.killed_at is not None
                and p.restart_at is not None
                and not p.restarted
                and now >= p.restart_at
            ):
                self.restarts += 1
                new = self.respawn(p.fault.agent_id, self.restarts)
                index = next(i for i, c in enumerate(children) if c.name == p.target)
                children[index] = new
                p.restarted = True
                self._note(
                    f"fault {p.fault.spec}: {p.target} started again (pid {new.popen.pid}) "
                    f"{now - p.killed_at:.2f} s after the kill"
                )

    def expected_dead(self, child: Child) -> bool:
        """True for a child this injector killed (its death is part of the fault, not a failure)."""
        return child.name != "simulator" and any(child is k for k in self.killed)

    def cause_prefix(self, child) -> str:
        """'fault kill-sim@T injected: ' for the simulator this injector killed, else ''."""
        for p in self.pending:
            if p.target == child.name and p.killed_at is not None and any(child is k for k in self.killed):
                return f"fault {p.fault.spec} injected: "
        return ""


@dataclass
class _Cut:
    fault: Partition
    cut_at: float | None = None  # time.monotonic() [s]
    healed: bool = False


class LinkFaultInjector:
    """Cuts and heals the agents' links named by the partitions; see the module doc."""

    def __init__(
        self,
        faults: Iterable[object],
        set_loss: Callable[[str, float], None],
        loss: float,
        stream: IO[str] | None = None,
    ) -> None:
        """`set_loss(node, percent)` sets a host's link loss; `loss` [%] is the run's own."""
        self.cuts = [_Cut(f) for f in faults if isinstance(f, Partition)]
        self.set_loss = set_loss
        self.loss = loss
        self.stream = stream
        self.log: list[str] = []  # one line per cut and per heal

    def _note(self, line: str) -> None:
        self.log.append(line)
        if self.stream is not None:
            self.stream.write(f"\nrun: {line}\n")
            self.stream.flush()

    def tick(self, sim_time: float) -> None:
        now = time.monotonic()
        for c in self.cuts:
            node = f"agent_{c.fault.agent_id}"
            if c.cut_at is None and sim_time >= c.fault.at:
                self.set_loss(node, 100.0)
                c.cut_at = now
                self._note(f"fault {c.fault.spec}: {node}'s link cut at t = {sim_time:.2f} s sim")
            elif c.cut_at is not None and not c.healed and now - c.cut_at >= c.fault.duration:
                self.set_loss(node, self.loss)
                c.healed = True
                self._note(
                    f"fault {c.fault.spec}: {node}'s link back ({self.loss:g}% loss) "
                    f"{now - c.cut_at:.2f} s after the cut, at t = {sim_time:.2f} s sim"
                )


@dataclass
class _Stop:
    fault: Stall
    stopped: list[Child] | None = None  # the children stopped (None: not yet)
    stopped_at: float | None = None  # time.monotonic() [s]
    continued: bool = False


class StallInjector:
    """Stops and continues the children named by the stalls; see the module doc."""

    def __init__(self, faults: Iterable[object], stream: IO[str] | None = None) -> None:
        self.stops = [_Stop(f) for f in faults if isinstance(f, Stall)]
        self.stream = stream
        self.log: list[str] = []  # one line per stop and per continue

    def _note(self, line: str) -> None:
        self.log.append(line)
        if self.stream is not None:
            self.stream.write(f"\nrun: {line}\n")
            self.stream.flush()

    @staticmethod
    def _targets(fault: Stall, children: list[Child]) -> list[Child]:
        names = {"simulator"} if fault.simulator else set()
        if fault.agent_ids is None:
            names |= {c.name for c in children if c.name.startswith("agent_")}
        else:
            names |= {f"agent_{a}" for a in fault.agent_ids}
        return [c for c in children if c.name in names and c.popen.poll() is None]

    @staticmethod
    def _signal(children: list[Child], sig: signal.Signals) -> None:
        for c in children:
            try:
                os.killpg(c.popen.pid, sig)
            except ProcessLookupError:
                pass

    def tick(self, sim_time: float, children: list[Child]) -> None:
        now = time.monotonic()
        for s in self.stops:
            if s.stopped is None and sim_time >= s.fault.at:
                s.stopped = self._targets(s.fault, children)
                self._signal(s.stopped, signal.SIGSTOP)
                s.stopped_at = now
                names = ", ".join(c.name for c in s.stopped) or "nothing (no such process alive)"
                self._note(f"fault {s.fault.spec}: SIGSTOP to {names} at t = {sim_time:.2f} s sim")
            elif s.stopped is not None and s.stopped_at is not None and not s.continued:
                if now - s.stopped_at >= s.fault.duration:
                    self._continue(s, now, f" at t = {sim_time:.2f} s sim")

    def _continue(self, s: _Stop, now: float, where: str = "") -> None:
        assert s.stopped is not None and s.stopped_at is not None
        self._signal(s.stopped, signal.SIGCONT)
        s.continued = True
        names = ", ".join(c.name for c in s.stopped)
        if names:
            self._note(
                f"fault {s.fault.spec}: SIGCONT to {names} {now - s.stopped_at:.2f} s after the stop{where}"
            )

    def release(self) -> None:
        """Continue every child still stopped (the run ended during a stall)."""
        now = time.monotonic()
        for s in self.stops:
            if s.stopped is not None and not s.continued:
                self._continue(s, now, " (the run ended)")
