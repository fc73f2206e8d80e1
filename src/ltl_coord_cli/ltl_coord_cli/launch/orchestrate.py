"""Distributed run: the simulator node and one OS process per agent, supervised from here.

The caller has validated the scenario and planned every task, so bad input starts nothing.
`run_distributed` is a sequence of stages, each handed what it needs and owning its resources,
which the teardown releases in reverse order (the team's processes first):

1. domain: a leased ROS_DOMAIN_ID unless one is set (`launch.domain_lease`);
2. hosts: with `--hosts netns`, every node on a virtual host of its own (`launch.hosts`); the Fast
   DDS profile `ltl_coord_ros/fastdds/team.xml` (faster participant discovery; not when the user
   set FASTRTPS_/FASTDDS_DEFAULT_PROFILES_FILE, `launch.dds`) and the nodes' environment;
3. team key: a fresh one in the run directory unless the user named a key file;
4. discovery server: with `--discovery server`, `fast-discovery-server` on a leased port, ready
   before any node starts, supervised like them (`launch.discovery`); every participant of the
   run its client, the Foxglove bridge and the recorder super clients;
5. processes: Fast DDS shared memory left by killed processes swept (`launch.shm_cleanup`), then
   `simulator_node` (autostart off), one `agent_node` per agent (`launch.node_commands`; no
   use_sim_time in either mode: the agents key everything on the step and t_k their observations
   carry) and, with `RunOptions.foxglove`, the Foxglove bridge node, each in its own process group
   with its log file in the run directory (`launch.processes`);
6. discovery: the orchestrator's observer node (`launch.observer`) waits until every node is in
   the ROS graph;
7. recording: with `--record`, every topic to RUN_DIR/run.mcap (`launch.recording`);
8. start: the signed call of `/simulator/start`, repeated until the simulator reports every
   agent's topics matched, which starts time;
9. supervision: progress (`launch.progress`; realtime: the late and missing shares of the last
   seconds from `/monitor`, a warning line above 5%), the injected faults (`launch.fault_injection`),
   and the first process to end: the simulator's exit ends the run;
10. teardown: every child stopped (the simulator first: SIGINT makes it write the run directory;
   SIGINT, then SIGTERM, then SIGKILL after grace periods, whole process groups, so nothing is
   orphaned), then the recording, the observer, the discovery server, the shared memory, the
   hosts and the leases.

A child that dies first, a start that times out or Ctrl-C names the cause and returns non-zero.
The simulator writes the run directory (`ltl_coord_core.sim.rundir`).
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, ExitStack, contextmanager, nullcontext
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import IO, TYPE_CHECKING

from ltl_coord_cli.launch.dds import dds_environment, process_environment, team_profile
from ltl_coord_cli.launch.discovery import SUPER_CLIENT, ServerFailed, discovery_server
from ltl_coord_cli.launch.fault_injection import LinkFaultInjector, ProcessFaultInjector, StallInjector
from ltl_coord_cli.launch.fault_spec import Partition, Stall
from ltl_coord_cli.launch.hosts import OBSERVER_HOST, VirtualHosts
from ltl_coord_cli.launch.interrupt import DeferredInterrupt
from ltl_coord_cli.launch.node_commands import (
    agent_command,
    agent_state_timeout,
    bridge_command,
    simulator_command,
)
from ltl_coord_cli.launch.observer import SERVICE_UNAVAILABLE, RunObserver, another_simulator
from ltl_coord_cli.launch.options import RunOptions
from ltl_coord_cli.launch.processes import Child, TeamProcesses, describe_exit
from ltl_coord_cli.launch.progress import Progress
from ltl_coord_cli.launch.sros2 import enclave_of
from ltl_coord_core.auth.keyfile import TEAM_KEY_FILE, TeamKey, read_key_file, write_key_file
from ltl_coord_core.exit_codes import ExitCode
from ltl_coord_core.scenario import load_scenario
from ltl_coord_core.stuck_discovery import Patience, team_wait

if TYPE_CHECKING:
    from ltl_coord_cli.launch.recording import Recorder

SIM_NODE = ("simulator", "/")
BRIDGE_NODE = ("foxglove_bridge", "/")
# [s] wall between two looks at the graph / two start calls before the start: what the start
# waits beyond the last match at most (graph changes wake no callback, so this is polled)
STARTUP_POLL = 0.05
# [s] wall every node in the graph but the start service unmatched before the observer joins again
# with a new participant (`stuck_discovery`)
RENEW_AFTER = 5.0

__all__ = ["Child", "RunOptions", "RunOutcome", "run_distributed"]


@dataclass
class RunOutcome:
    exit_code: int
    cause: str  # '' when the run completed (whatever its invariants)
    out_dir: Path
    children: list[Child] = field(default_factory=list)
    sim_code: int | None = None
    faults: list[str] = field(default_factory=list)  # what the fault injector did, one line each


@dataclass
class ObserverRenewal:
    """What the observer does when its discovery looks stuck (`stuck_discovery`). Its graph stopped
    growing with nodes still missing (`graph`): with the start service matched, the start is asked
    for anyway (the simulator checks every agent's topics itself; measured: 2 agents of 50 missing
    from the graph of a new observer too, while they had matched the simulator), else the observer
    joins again with a new participant. Every node up but the start service not matched
    (`service`): it joins again. `renew(why)` and `note(why)` write one warning line each."""

    renew: Callable[[str], None]
    note: Callable[[str], None]
    graph: Patience
    service: Patience = field(default_factory=lambda: Patience(RENEW_AFTER))
    graph_given_up: bool = False  # the start is asked for without the whole graph

    @classmethod
    def for_team(
        cls, renew: Callable[[str], None], note: Callable[[str], None], agents: int
    ) -> ObserverRenewal:
        # nodes missing from the graph and none added for `team_wait` [s] (the agents, the
        # simulator, the observer)
        return cls(renew, note, Patience(team_wait(agents + 2)))


class StartFailed(Exception):
    """The team did not reach the start; the message is the run's cause."""


@contextmanager
def leased_domain(env: dict[str, str]) -> Iterator[int]:
    """Stage 1: the run's ROS_DOMAIN_ID, set in `env`: the user's, else a leased one, released
    when the block is left."""
    from ltl_coord_cli.launch.domain_lease import acquire_domain_id

    if env.get("ROS_DOMAIN_ID", "").strip():
        yield int(env["ROS_DOMAIN_ID"])
        return
    lease = acquire_domain_id()
    env["ROS_DOMAIN_ID"] = str(lease.domain_id)
    try:
        yield lease.domain_id
    finally:
        lease.release()


def host_nodes(agent_ids: tuple[int, ...], bridge: bool) -> list[str]:
    """The nodes that get a virtual host of their own with `--hosts netns`, the observer (this
    process's node) last."""
    nodes = ["simulator", *(f"agent_{a}" for a in agent_ids)]
    if bridge:
        nodes.append("foxglove_bridge")
    return [*nodes, OBSERVER_HOST]


@dataclass
class TeamNetwork:
    """Stage 2: where the nodes run and the DDS variables of every participant of the run (the
    observer's too): the team profile and, on virtual hosts, their discovery variables."""

    dds: dict[str, str]
    hosts: VirtualHosts | None = None

    def observer_host(self) -> AbstractContextManager[None]:
        """The block in the observer's host (netns): its participants talk on that host's link."""
        return nullcontext() if self.hosts is None else self.hosts.inside(OBSERVER_HOST)

    def close(self) -> None:
        if self.hosts is not None:
            self.hosts.close()


@contextmanager
def team_network(
    env: dict[str, str], hosts: str, nodes: list[str], static_peers: bool, loss: float, out_dir: Path
) -> Iterator[TeamNetwork]:
    """Stage 2: the team's network (`hosts` is `local` or `netns`), torn down when left (also when
    the set-up fails half-way)."""
    dds = dds_environment(env)
    if hosts != "netns":
        yield TeamNetwork(dds)
        return
    from ltl_coord_cli.launch.hosts import NetworkPlan, host_environment, network_profile, remove_leftovers

    plan = NetworkPlan.for_nodes(nodes)
    if dds:  # the team profile, with the heartbeat period of lossy links
        profile = network_profile(team_profile(), out_dir / "fastdds_network.xml")
        dds = {k: str(profile) for k in dds}
    dds.update(host_environment(plan, static_peers))
    remove_leftovers()
    network = TeamNetwork(dds, VirtualHosts(plan, loss).__enter__())
    try:
        yield network
    finally:
        network.close()


def node_environment(env: dict[str, str], dds: dict[str, str], sros2_keystore: Path | None) -> dict[str, str]:
    """The environment of every node: the run's, its DDS variables, SROS2 when asked for."""
    env = {**env, **dds}
    if sros2_keystore is not None:
        env.update(
            ROS_SECURITY_KEYSTORE=str(sros2_keystore),
            ROS_SECURITY_ENABLE="true",
            ROS_SECURITY_STRATEGY="Enforce",
        )
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_COLORIZED_OUTPUT"] = "0"
    return env


def team_key_file(out_dir: Path, key_file: Path | None, authenticate: bool) -> Path | None:
    """Stage 3: the key file every node signs and checks with: the user's, a fresh key in the run
    directory (kept: `check` verifies the recorded tags with it), or None without authentication."""
    if key_file is None and authenticate:
        write_key_file(out_dir / TEAM_KEY_FILE, TeamKey.new())
        return out_dir / TEAM_KEY_FILE
    return key_file


@contextmanager
def swept_shared_memory() -> Iterator[None]:
    """Fast DDS shared-memory segments left by processes killed earlier (kill -9, crashes)
    removed before the team starts and after it stopped."""
    from ltl_coord_cli.launch.shm_cleanup import cleanup

    cleanup()
    try:
        yield
    finally:
        cleanup()


def node_placement(
    hosts: VirtualHosts | None, sros2_keystore: Path | None
) -> Callable[[str, list[str]], list[str]]:
    """`place(name, cmd)`: `cmd` run on node `name`'s virtual host (netns), else as it is; in its
    SROS2 enclave with a keystore."""

    def place(name: str, cmd: list[str]) -> list[str]:
        if sros2_keystore is not None:
            at = cmd.index("--ros-args") + 1
            cmd = cmd[:at] + ["--enclave", enclave_of(name)] + cmd[at:]
        return cmd if hosts is None else hosts.command(name, cmd)

    return place


def start_processes(team: TeamProcesses, options: RunOptions) -> Callable[[int], list[str]]:
    """Stage 5: the simulator first, every agent, the bridge (a super client of a discovery
    server: it shows the whole graph); returns the agents' command (for restarts)."""

    slow = dict(options.slow_steps)

    def agent(agent_id: int) -> list[str]:
        return agent_command(
            agent_id,
            options.scenario,
            options.mode,
            event_faults=options.event_faults,
            min_step_time=slow.get(agent_id, 0.0),
            held_age_max=options.held_age_max if options.mode == "realtime" else None,
            state_timeout=agent_state_timeout(options),
            budget=options.budget,
            team_key_file=options.team_key_file,
        )

    team.add("simulator", simulator_command(options))
    for aid in options.agent_ids:
        team.add(f"agent_{aid}", agent(aid))
    if options.foxglove is not None:
        super_client = SUPER_CLIENT if options.discovery == "server" else None
        team.add("foxglove_bridge", bridge_command(options), env=super_client)
    return agent


def expected_nodes(agent_ids: tuple[int, ...], bridge: bool) -> set[tuple[str, str]]:
    nodes = {SIM_NODE} | {("agent", f"/agent_{a}") for a in agent_ids}
    return nodes | {BRIDGE_NODE} if bridge else nodes


def wait_for_nodes(
    observer: RunObserver,
    team: TeamProcesses,
    expected: set[tuple[str, str]],
    deadline: float,
    spin: Callable[[float], None],
    renewal: ObserverRenewal | None = None,
) -> str:
    """Stages 6 and 8 wait here: '' once every node of `expected` is in the graph; raises
    StartFailed when a process dies first; the missing nodes when `deadline` passed. With
    `renewal`, a graph that stopped growing before it was whole renews the observer."""
    last: set[tuple[str, str]] = set()
    while True:
        dead = team.first_dead()
        if dead is not None:
            raise StartFailed("before the start: " + describe_exit(dead))
        missing = observer.missing_nodes(expected)
        if not missing or (renewal is not None and renewal.graph_given_up and observer.start_service_ready()):
            return ""
        if time.monotonic() >= deadline:
            return "nodes not discovered: " + ", ".join(
                f"{ns.rstrip('/')}/{name}" for name, ns in sorted(missing, key=lambda m: m[1])
            )
        if renewal is not None:
            waited = renewal.graph.wait
            if renewal.graph.due(time.monotonic(), missing == last):
                names = ", ".join(
                    f"{ns.rstrip('/')}/{name}" for name, ns in sorted(missing, key=lambda m: m[1])
                )
                if observer.start_service_ready():
                    renewal.graph_given_up = True
                    renewal.note(
                        f"{names} not in the observer's graph and no node more for {waited:g} s: "
                        "asking the simulator to start, which checks every agent's topics itself"
                    )
                    return ""
                renewal.renew(f"{names} not in its graph and no node more for {waited:g} s")
                missing = set()  # a new graph: counted from now
        last = missing
        spin(STARTUP_POLL)


def call_start(
    observer: RunObserver,
    team: TeamProcesses,
    expected: set[tuple[str, str]],
    deadline: float,
    spin: Callable[[float], None],
    renewal: ObserverRenewal,
) -> str:
    """Stage 8: the start call until the simulator accepts it (''), at least once, or until
    `deadline` has passed (then its last answer); a node that left the graph meanwhile is waited
    for again. Every node in the graph but the start service not matched for RENEW_AFTER [s]
    (twice as long after each time) renews the observer (`renewal`)."""
    while True:
        missing = wait_for_nodes(observer, team, expected, deadline, spin, renewal)
        if missing:
            return missing
        started, message = observer.request_start(timeout=5.0)
        if started:
            return ""
        if time.monotonic() >= deadline:
            return message
        if renewal.service.due(time.monotonic(), message == SERVICE_UNAVAILABLE):
            renewal.renew("every node is up but the start service is still not matched")
        spin(STARTUP_POLL)


# stage 8's fault injectors: process kills and restarts, link partitions, stalls
Injectors = tuple[ProcessFaultInjector | None, LinkFaultInjector | None, StallInjector | None]


def fault_injectors(
    faults: tuple,
    loss: float,
    team: TeamProcesses,
    agent: Callable[[int], list[str]],
    hosts: VirtualHosts | None,
    stream: IO[str] | None,
    log: list[str],
) -> Injectors:
    """Stage 9's injectors of `faults`: kills and restarts (None without faults), partitions
    (None without partitions or virtual hosts; `loss` [%] is the link's loss outside them),
    stalls (SIGSTOP/SIGCONT; None without stalls); all write to `log`."""
    if not faults:
        return None, None, None

    def respawn(agent_id: int, n: int) -> Child:
        name = f"agent_{agent_id}"
        return team.spawn(name, agent(agent_id), log_name=f"{name}.restart{n}")

    process = ProcessFaultInjector(faults, respawn, stream)
    process.log = log
    link = None
    if hosts is not None and any(isinstance(f, Partition) for f in faults):
        link = LinkFaultInjector(faults, hosts.set_loss, loss, stream)
        link.log = log
    stalls = None
    if any(isinstance(f, Stall) for f in faults):
        stalls = StallInjector(faults, stream)
        stalls.log = log
    return process, link, stalls


def supervise(
    observer: RunObserver,
    team: TeamProcesses,
    progress: Progress,
    injectors: Injectors,
    outcome: RunOutcome,
    spin: Callable[[float], None],
) -> None:
    """Stage 9: progress and faults until a process ends; the simulator's exit is the run's."""
    injector, links, stalls = injectors
    sim = team.children[0]
    wall0 = time.monotonic()

    def show(force: bool = False) -> None:
        progress.show(
            observer.sim_time,
            time.monotonic() - wall0,
            observer.events,
            force=force,
            monitor=observer.monitor,
        )

    while True:
        spin(0.1)
        show()
        if injector is not None:
            injector.tick(observer.sim_time, team.children)
        if links is not None:
            links.tick(observer.sim_time)
        if stalls is not None:
            stalls.tick(observer.sim_time, team.children)
        dead = team.first_dead(expected=injector.expected_dead if injector is not None else lambda c: False)
        if dead is None:
            continue
        if dead is not sim:
            outcome.cause = describe_exit(dead)
            return
        outcome.sim_code = sim.popen.returncode
        show(force=True)
        if sim.popen.returncode in (ExitCode.OK, ExitCode.VIOLATION):
            outcome.exit_code = sim.popen.returncode
        else:
            outcome.cause = (injector.cause_prefix(sim) if injector is not None else "") + describe_exit(sim)
        return


def run_distributed(
    options: RunOptions, stream: IO[str] = sys.stderr, on_started: Callable[[list[Child]], None] | None = None
) -> RunOutcome:
    """Start, supervise and stop the distributed run; see the module doc."""
    out_dir = options.out_dir
    out_dir.mkdir(parents=True, exist_ok=True)
    outcome = RunOutcome(ExitCode.FAULT, "", out_dir)
    duration = options.duration
    if duration is None:  # the scenario's, for the progress line
        duration = load_scenario(options.scenario).simulation.duration
    progress = Progress(
        stream, duration, options.progress, rate=options.rate if options.mode == "realtime" else None
    )
    interrupt = DeferredInterrupt()
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    bridge = options.foxglove is not None
    try:
        with ExitStack() as resources:
            domain_id = resources.enter_context(leased_domain(env))
            network = resources.enter_context(
                team_network(
                    env,
                    options.hosts,
                    host_nodes(options.agent_ids, bridge),
                    options.static_peers,
                    options.loss,
                    out_dir,
                )
            )
            key_file = team_key_file(out_dir, options.team_key_file, options.authenticate)
            options = _with_key(options, key_file)
            resources.enter_context(swept_shared_memory())
            dds = dict(network.dds)
            server = None
            if options.discovery == "server":
                server, clients = resources.enter_context(
                    discovery_server(env, out_dir, domain_id, options.discovery_port, network.hosts)
                )
                dds.update(clients)
            team = resources.enter_context(
                TeamProcesses(
                    node_environment(env, dds, options.sros2_keystore),
                    out_dir,
                    node_placement(network.hosts, options.sros2_keystore),
                )
            )
            outcome.children = team.children
            if server is not None:
                team.services.append(server)
            injectors: Injectors = (None, None, None)
            try:
                agent = start_processes(team, options)
                if options.progress:
                    _announce(stream, domain_id, options, len(team.children), dds.get("ROS_DISCOVERY_SERVER"))
                # under a discovery server the observer is a super client: told every endpoint
                # (a plain client did not get the simulator's start service matched within 60 s
                # in one 50-agent start of two on a loaded host)
                observer_env = {**dds, **SUPER_CLIENT} if server is not None else dds
                with process_environment(observer_env), network.observer_host():
                    observer = RunObserver(
                        domain_id, read_key_file(key_file) if key_file is not None else None
                    )
                resources.callback(observer.close)

                def spin(seconds: float) -> None:
                    """The observer's callbacks for `seconds`, then a Ctrl-C noted meanwhile is
                    raised here."""
                    observer.spin(seconds)
                    interrupt.check()

                def renew_observer(why: str) -> None:
                    with process_environment(observer_env), network.observer_host():
                        observer.renew()
                    note_startup(f"{why}: the observer joined again with a new participant")

                def note_startup(text: str) -> None:
                    stream.write(f"run: warning: {text}\n")
                    stream.flush()

                renewal = ObserverRenewal.for_team(renew_observer, note_startup, len(options.agent_ids))
                expected = expected_nodes(options.agent_ids, bridge)
                deadline = time.monotonic() + options.startup_timeout
                why = wait_for_nodes(observer, team, expected, deadline, spin, renewal)
                if not why and options.record:
                    with process_environment(dds), network.observer_host():
                        recorder = _start_recording(out_dir, domain_id, options)
                    resources.callback(_stop_recording, recorder, stream, outcome)
                why = why or call_start(observer, team, expected, deadline, spin, renewal)
                if why:
                    raise StartFailed(f"the run did not start within {options.startup_timeout:g} s ({why})")
                if observer.refused_replies:
                    stream.write(
                        f"run: warning: refused {observer.refused_replies} start replies without the "
                        f"team's tag: {another_simulator(domain_id)}\n"
                    )
                if on_started is not None:
                    on_started(team.children)
                injectors = fault_injectors(
                    options.faults,
                    options.loss,
                    team,
                    agent,
                    network.hosts,
                    stream if options.progress else None,
                    outcome.faults,
                )
                supervise(observer, team, progress, injectors, outcome, spin)
            finally:
                progress.end()
                if injectors[2] is not None:
                    injectors[2].release()  # a stopped process would not stop on SIGINT
                team.stop()
                if outcome.sim_code is None and team.children:
                    outcome.sim_code = team.children[0].popen.returncode
    except (StartFailed, ServerFailed) as exc:
        outcome.cause = str(exc)
    except KeyboardInterrupt:
        outcome.exit_code = ExitCode.INTERRUPTED
        outcome.cause = "interrupted (Ctrl-C)"
    finally:
        interrupt.restore()
    return outcome


def _with_key(options: RunOptions, key_file: Path | None) -> RunOptions:
    return options if key_file == options.team_key_file else replace(options, team_key_file=key_file)


def _announce(
    stream: IO[str], domain_id: int, options: RunOptions, processes: int, server: str | None = None
) -> None:
    stream.write(
        f"run: ROS_DOMAIN_ID={domain_id}"
        + (f", ROS_DISCOVERY_SERVER={server}" if server else "")
        + f", {processes + (1 if server else 0)} processes "
        f"(simulator + {len(options.agent_ids)} agents"
        + (", Foxglove bridge" if options.foxglove is not None else "")
        + (", discovery server" if server else "")
        + f"), logs in {options.out_dir}\n"
    )
    if options.foxglove is not None:
        host, port = options.foxglove
        stream.write(f"run: live view: open Foxglove, connection ws://{host}:{port}\n")
    stream.flush()


def _stop_recording(recorder: Recorder, stream: IO[str], outcome: RunOutcome) -> None:
    """The recorder's teardown: the file closed, and a warning when it lost messages; a file
    left unfinished is the run's fault (exit 3)."""
    from ltl_coord_cli.launch.recording import RecorderStuck

    try:
        recorder.stop()
    except RecorderStuck as exc:
        stream.write(f"run: error: {exc}\n")
        stream.flush()
        outcome.exit_code = ExitCode.FAULT
        outcome.cause = outcome.cause or str(exc)
        return
    report = recorder.lost_report()
    if report:
        stream.write(f"run: warning: {report}\n")
        stream.flush()


def _start_recording(out_dir: Path, domain_id: int, options: RunOptions):
    """Stage 7: the recorder of every topic of the team; StartFailed when it cannot start."""
    from ltl_coord_cli.launch.recording import start_run_recording

    try:
        return start_run_recording(
            out_dir / "run.mcap", domain_id, options.agent_ids, timeout=options.startup_timeout
        )
    except RuntimeError as exc:
        raise StartFailed(str(exc)) from None
