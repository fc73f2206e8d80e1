"""Distributed run: the simulator node and one OS process per agent, supervised from here.

Sequence: (the caller has validated the scenario and planned every task, so bad input starts
nothing) lease a ROS_DOMAIN_ID unless one is set; start `simulator_node` (autostart off) and one
`agent_node` per agent (`--ros-args -r __ns:=/agent_<id> -p agent_id:=<id> -p scenario:=PATH
-p mode:=MODE`; no use_sim_time in either mode: the agents key everything on the step and t_k
their observations carry, and a /clock subscription would be one more callback) and, with
`RunOptions.foxglove`, the Foxglove bridge node (`ltl_coord_viz.foxglove_bridge`, the live view),
each in its own process group with its log file in the run directory, with the Fast DDS profile
`ltl_coord_ros/fastdds/team.xml` (faster participant discovery; not when the user set
FASTRTPS_/FASTDDS_DEFAULT_PROFILES_FILE);
wait until every node is in the ROS graph and the simulator reports every agent's topics matched
(service `/simulator/start`), which starts time; show progress (realtime: the late and missing
shares of the last seconds from `/monitor`, a warning line above 5%); when the simulator exits, stop
the agents. When a child dies first or on Ctrl-C, stop every child (SIGINT, then SIGTERM, then
SIGKILL after grace periods; whole process groups, so nothing is orphaned), name the cause and
return non-zero. The simulator writes the run directory (`ltl_coord_core.sim.rundir`).
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from ltl_coord_cli.hosts import OBSERVER_HOST
from ltl_coord_cli.sros2 import enclave_of
from ltl_coord_core.auth import tags
from ltl_coord_core.auth.keyfile import TEAM_KEY_FILE, TeamKey, read_key_file, write_key_file
from ltl_coord_core.auth.tags import MessageAuth
from ltl_coord_core.exit_codes import ExitCode
from ltl_coord_core.ltl.budget import Budget
from ltl_coord_core.scenario import load_scenario
from ltl_coord_core.sim.overload import DEFAULT_RESPONSE, HELD_AGE_MAX, SHARE_THRESHOLD

if TYPE_CHECKING:  # the ROS messages are imported when a run starts
    from ltl_coord_msgs.msg import GoalReached, MonitorStatus

# Fast DDS profile of every node this orchestrator starts (and of its own observer node): faster
# participant discovery, nothing else (see the file). A user's own profile file wins.
DDS_PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
SIM_NODE = ("simulator", "/")
BRIDGE_NODE = ("foxglove_bridge", "/")
STOP_GRACE = (5.0, 3.0)  # [s] after SIGINT, after SIGTERM
# [s] wall between two looks at the graph / two start calls before the start: what the start
# waits beyond the last match at most (graph changes wake no callback, so this is polled)
STARTUP_POLL = 0.05


def another_simulator(domain_id: int) -> str:
    """Why a start reply without the team's tag is refused: not this team's simulator sent it."""
    return f"another simulator answers /simulator/start on ROS_DOMAIN_ID={domain_id}"


@dataclass(frozen=True)
class RunOptions:
    scenario: Path
    agent_ids: tuple[int, ...]
    out_dir: Path
    duration: float | None = None  # [s] sim; None = the scenario's
    mode: str = "lockstep"
    rate: float = 1.0  # realtime: sim seconds per wall second
    on_overload: str = DEFAULT_RESPONSE  # realtime: `slow` or `stop` (`ltl_coord_core.sim.overload`)
    held_age_max: float = HELD_AGE_MAX  # [s] sim, realtime: a held command expires after it
    failsafe: str = "law"  # what an expired command becomes (`team_session.FAILSAFE_RULES`)
    step_timeout: float = 10.0  # [s] wall, lockstep
    startup_timeout: float = 60.0  # [s] wall: nodes discovered and matched
    progress: bool = True
    record: bool = False  # write every topic of the run to RUN_DIR/run.mcap
    event_faults: str = ""  # faults injected on every agent's received events ('' = none)
    # process and link faults (`ltl_coord_cli.fault_spec.KillAgent` / `KillSimulator` / `Partition`)
    # this orchestrator injects
    faults: tuple = ()
    # (host, port) of the Foxglove bridge node serving the live team; None = no bridge
    foxglove: tuple[str, int] | None = None
    budget: Budget = field(default_factory=Budget)  # of every agent's LTL translation and plan
    # `local`: every node on this machine; `netns`: each node on its own virtual host
    # (`ltl_coord_cli.hosts`: network namespace, private /dev/shm, UDP over a bridge)
    hosts: str = "local"
    static_peers: bool = False  # netns: discovery by ROS_STATIC_PEERS (unicast) instead of multicast
    loss: float = 0.0  # [%] netns: UDP datagrams dropped on every host's link, each direction
    # the team key file every node signs and checks its messages with (`ltl_coord_core.auth`);
    # None: a fresh key for this run, RUN_DIR/team.key (mode 0600; kept: `check` verifies the
    # recorded commands' tags with it, and no later run uses it)
    team_key_file: Path | None = None
    authenticate: bool = True  # False: no key at all (nodes neither sign nor check; benchmarks)
    strict: bool = False  # the simulator stops the run (exit 1) at the first refused message
    sros2_keystore: Path | None = None  # every node in its enclave `sros2.enclave_of(name)`


@dataclass
class Child:
    name: str  # "simulator" or "agent_<id>"
    popen: subprocess.Popen
    log_path: Path

    def last_lines(self, count: int = 8) -> list[str]:
        try:
            lines = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            return []
        return [ln for ln in lines if "RTPS_TRANSPORT_SHM" not in ln][-count:]


@dataclass
class RunOutcome:
    exit_code: int
    cause: str  # '' when the run completed (whatever its invariants)
    out_dir: Path
    children: list[Child] = field(default_factory=list)
    sim_code: int | None = None
    faults: list[str] = field(default_factory=list)  # what the fault injector did, one line each


def _executable(module: str) -> list[str]:
    """`python -P -m module` with this interpreter: the node's own `main`, without the installed
    console script's entry-point lookup (importlib.metadata scans every path entry's
    distributions: about 0.07 s of CPU per process at start). `-P`: the orchestrator's working
    directory is not put on sys.path, so nothing there shadows a module of the team."""
    return [sys.executable, "-P", "-m", module]


def agent_command(
    agent_id: int,
    scenario: Path,
    mode: str = "lockstep",
    event_faults: str = "",
    state_timeout: float | None = None,
    budget: Budget | None = None,
    team_key_file: Path | None = None,
) -> list[str]:
    """Command line of one agent process (also what a user types to run an agent by hand).

    `event_faults`: the agent node's `event_faults` parameter ('' = none, not passed), a checked
    `key=value,...` text (`ltl_coord_core.event_faults`), passed YAML-quoted."""
    cmd = _executable("ltl_coord_agent.agent_node") + [
        "--ros-args",
        "-r",
        f"__ns:=/agent_{agent_id}",
        "-p",
        f"agent_id:={agent_id}",
        "-p",
        f"scenario:={scenario}",
        "-p",
        f"mode:={mode}",
    ]
    if event_faults:
        cmd += ["-p", f"event_faults:='{event_faults}'"]
    if state_timeout is not None:  # the agent's simulator watchdog [s] (agent_node default: 15 s)
        cmd += ["-p", f"state_timeout:={float(state_timeout)}"]
    if budget is not None and budget != Budget():  # the LTL budget of the agent's own planning
        cmd += ["-p", f"max_states:={budget.max_states}", "-p", f"max_edges:={budget.max_edges}"]
        cmd += ["-p", f"plan_seconds:={float(budget.seconds)}"]
    if team_key_file is not None:  # a path, never the key: the command line is public
        cmd += ["-p", f"team_key_file:={team_key_file}"]
    return cmd


def agent_state_timeout(options: RunOptions) -> float:
    """The agents' watchdog bound [s]: longer than the longest the simulator holds a lockstep step
    (twice the step timeout: a restarted agent's resume restarts the step's timeout once) plus its
    end-of-run time (FINAL_WAIT 3 s and the run directory), so only a simulator that is really gone
    triggers it."""
    return 2.0 * float(options.step_timeout) + 5.0


def simulator_command(options: RunOptions) -> list[str]:
    cmd = _executable("ltl_coord_sim.simulator_node") + [
        "--ros-args",
        "-r",
        "__node:=simulator",
        "-p",
        f"scenario:={options.scenario}",
        "-p",
        f"mode:={options.mode}",
        "-p",
        f"out_dir:={options.out_dir}",
        "-p",
        "autostart:=false",
        "-p",
        f"step_timeout:={float(options.step_timeout)}",
        "-p",
        f"rate:={float(options.rate)}",
        "-p",
        f"on_overload:={options.on_overload}",
        "-p",
        f"held_age_max:={float(options.held_age_max)}",
        "-p",
        f"failsafe:={options.failsafe}",
    ]
    if options.duration is not None:
        cmd += ["-p", f"duration:={float(options.duration)}"]
    if options.team_key_file is not None:
        cmd += ["-p", f"team_key_file:={options.team_key_file}"]
    if options.strict:
        cmd += ["-p", "strict:=true"]
    return cmd


def bridge_command(options: RunOptions) -> list[str]:
    """Command line of the Foxglove bridge node (`ltl_coord_viz.foxglove_bridge`)."""
    assert options.foxglove is not None
    host, port = options.foxglove
    return _executable("ltl_coord_viz.foxglove_bridge") + [
        "--ros-args",
        "-r",
        "__node:=foxglove_bridge",
        "-p",
        f"scenario:={options.scenario}",
        "-p",
        f"host:={host}",
        "-p",
        f"port:={int(port)}",
    ]


def team_profile() -> Path:
    """The packaged Fast DDS profile of an orchestrated team (`ltl_coord_ros/fastdds/team.xml`)."""
    from importlib import resources

    return Path(str(resources.files("ltl_coord_ros") / "fastdds" / "team.xml"))


def dds_environment(env: Mapping[str, str]) -> dict[str, str]:
    """The Fast DDS variables to add to `env` for a team's nodes: the team profile as both profile
    variables (Fast DDS 2.x reads FASTRTPS_..., 3.x FASTDDS_...), none when the user set either
    (their profile is kept whole)."""
    if any(env.get(k, "").strip() for k in DDS_PROFILE_VARIABLES):
        return {}
    path = str(team_profile())
    return {k: path for k in DDS_PROFILE_VARIABLES}


@contextmanager
def _process_environment(updates: Mapping[str, str]):
    """`updates` in os.environ for the block (Fast DDS reads its profile variables when this
    process creates its first participant), then the previous values."""
    previous = {k: os.environ.get(k) for k in updates}
    os.environ.update(updates)
    try:
        yield
    finally:
        for k, v in previous.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def host_nodes(options: RunOptions) -> list[str]:
    """The nodes that get a virtual host of their own with `--hosts netns`, the observer (this
    process's node) last."""
    nodes = ["simulator", *(f"agent_{a}" for a in options.agent_ids)]
    if options.foxglove is not None:
        nodes.append("foxglove_bridge")
    return [*nodes, OBSERVER_HOST]


def start_hosts(plan, loss: float):
    """The virtual hosts of `plan` set up (leftovers of killed runs removed first); torn down by
    the caller (`close`), also when set-up fails half-way (then before this raises)."""
    from ltl_coord_cli.hosts import VirtualHosts, remove_leftovers

    remove_leftovers()
    hosts = VirtualHosts(plan, loss)
    return hosts.__enter__()


def die_with_parent() -> None:
    """In the child before exec: SIGTERM when its parent dies (Linux prctl PR_SET_PDEATHSIG)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)
    except OSError:
        pass


def _spawn(
    name: str, cmd: list[str], env: dict[str, str], log_dir: Path, log_name: str | None = None
) -> Child:
    log_path = log_dir / f"{log_name or name}.log"
    with open(log_path, "wb") as log:
        popen = subprocess.Popen(
            cmd,
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            env=env,
            start_new_session=True,
            preexec_fn=die_with_parent,
        )
    return Child(name, popen, log_path)


def stop_children(children: list, grace_periods: tuple[float, float] = STOP_GRACE) -> None:
    """SIGINT every live child's process group, then SIGTERM, then SIGKILL, each after the
    previous one's grace period [s]; reap all. `children`: anything with a `popen`."""
    for sig, grace in (
        (signal.SIGINT, grace_periods[0]),
        (signal.SIGTERM, grace_periods[1]),
        (signal.SIGKILL, 2.0),
    ):
        live = [c for c in children if c.popen.poll() is None]
        if not live:
            break
        for c in live:
            try:
                os.killpg(c.popen.pid, sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + grace
        while time.monotonic() < deadline and any(c.popen.poll() is None for c in live):
            time.sleep(0.05)
    for c in children:
        try:
            os.killpg(c.popen.pid, signal.SIGKILL)  # stragglers of a group whose leader exited
        except (ProcessLookupError, PermissionError):
            pass
        c.popen.wait()


class RunObserver:
    """A small rclpy node in its own context: graph discovery, the start call, progress."""

    def __init__(self, domain_id: int, key: TeamKey | None) -> None:
        import rclpy
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock

        from ltl_coord_msgs.msg import GoalReached, MonitorStatus
        from ltl_coord_msgs.srv import Start
        from ltl_coord_ros import qos
        from ltl_coord_ros.team_auth import signed_message

        self.rclpy = rclpy
        self.domain_id = domain_id
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("ltl_coord_run", context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.sim_time = 0.0
        self.events: dict[int, GoalReached] = {}
        self.node.create_subscription(Clock, qos.CLOCK_TOPIC, self._on_clock, qos.CLOCK)
        self.node.create_subscription(GoalReached, qos.EVENTS_TOPIC, self._on_event, qos.EVENTS)
        self.monitor: MonitorStatus | None = None  # the latest: realtime late/missing shares, rate
        self.node.create_subscription(MonitorStatus, qos.MONITOR_TOPIC, self._on_monitor, qos.OBSERVER)
        self.start_client = self.node.create_client(Start, qos.START_SERVICE)
        self.auth = MessageAuth(key)
        # the request is the same at every call: signed once (the simulator refuses an unsigned one)
        self.start_request = signed_message(self.auth, tags.START, Start.Request())
        self.refused_replies = 0  # start replies without the team's tag (another simulator's)

    def _on_event(self, m: GoalReached) -> None:
        self.events.setdefault(m.turn, m)  # the first copy of each turn

    def _on_monitor(self, m: MonitorStatus) -> None:
        self.monitor = m

    def _on_clock(self, m) -> None:
        self.sim_time = m.clock.sec + m.clock.nanosec * 1e-9

    def spin(self, seconds: float) -> None:
        self.executor.spin_once(timeout_sec=seconds)

    def missing_nodes(self, expected: set[tuple[str, str]]) -> set[tuple[str, str]]:
        return expected - set(self.node.get_node_names_and_namespaces())

    def request_start(self, timeout: float):
        """(started, message) of one call of the simulator's start service."""
        if not self.start_client.service_is_ready():
            return False, "start service not available yet"
        future = self.start_client.call_async(self.start_request)
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            self.spin(0.05)
        if not future.done():
            return False, "no answer from the start service"
        from ltl_coord_ros.team_auth import refusal

        result = future.result()
        # the first reply wins: when it is another simulator's, the call is repeated
        reason = refusal(self.auth, tags.STARTED, result)
        if reason is not None:
            self.refused_replies += 1
            why = another_simulator(self.domain_id)
            return False, f"{self.refused_replies} replies refused ({reason}): {why}"
        return bool(result.success), result.message

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


class _Progress:
    """One rewritten line on a TTY, a plain line every few seconds otherwise; in realtime the
    shares of late and missing commands over the last seconds (from `/monitor`) and a warning line
    (also with `--quiet`) whenever the missing share crosses the overload threshold."""

    def __init__(self, stream: IO[str], duration: float, enabled: bool, rate: float | None = None) -> None:
        self.stream = stream
        self.duration = duration
        self.enabled = enabled
        self.rate = rate  # realtime: the requested rate; None in lockstep
        self.threshold = SHARE_THRESHOLD
        self.above = False
        self.tty = stream.isatty()
        self.last = 0.0
        self.width = 0

    def _shares(self, monitor: MonitorStatus | None) -> str:
        if self.rate is None or monitor is None:
            return ""
        slowed = (
            f"  rate {monitor.rate:.3g} (asked {self.rate:g})"
            if monitor.rate < self.rate * (1 - 1e-9)
            else ""
        )
        return (
            f"  last {monitor.share_window:.0f} s: missing {monitor.missing_share:5.1%} "
            f"late {monitor.late_share:5.1%}{slowed}"
        )

    def warn(self, monitor: MonitorStatus | None) -> None:
        """A warning line when the missing share goes above the threshold (once per crossing)."""
        if self.rate is None or monitor is None:
            return
        above = monitor.missing_share > self.threshold
        if above and not self.above:
            who = ", ".join(f"agent_{a}" for a in monitor.slow_agents) or "no single agent"
            line = (
                f"run: warning: {monitor.missing_share:.1%} of the commands missing and "
                f"{monitor.late_share:.1%} late over the last {monitor.share_window:.1f} s "
                f"(above {self.threshold:.0%}; behind: {who}; rate {monitor.rate:.3g}, "
                f"{monitor.expired_commands} held commands expired so far)"
            )
            if self.tty and self.width:
                line = "\n" + line
                self.width = 0
            self.stream.write(line + "\n")
            self.stream.flush()
        self.above = above

    def show(
        self,
        sim_time: float,
        wall: float,
        events: dict,
        force: bool = False,
        monitor: MonitorStatus | None = None,
    ) -> None:
        self.warn(monitor)
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self.last < (0.5 if self.tty else 5.0):
            return
        self.last = now
        rtf = f"x{sim_time / wall:5.2f}" if wall >= 1.0 else "x  ---"
        last = "none"
        if events:
            e = events[max(events)]
            t = e.header.stamp.sec + e.header.stamp.nanosec * 1e-9
            last = f"turn {e.turn}: agent {e.agent_id} at {e.point} {{{','.join(e.services)}}} t={t:.2f}s"
        line = (
            f"run: t = {sim_time:8.2f} / {self.duration:g} s sim  {rtf} real time"
            f"{self._shares(monitor)}  goals {len(events)}  last: {last}"
        )
        if self.tty:
            pad = max(0, self.width - len(line))
            self.stream.write("\r" + line + " " * pad)
            self.width = len(line)
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def end(self) -> None:
        if self.enabled and self.tty and self.width:
            self.stream.write("\n")
            self.stream.flush()


def _describe_exit(child: Child) -> str:
    code = child.popen.returncode
    how = f"was killed by signal {-code}" if code is not None and code < 0 else f"exited with code {code}"
    tail = "\n    ".join(child.last_lines())
    return f"{child.name} (pid {child.popen.pid}) {how}" + (f"; last log lines:\n    {tail}" if tail else "")


def _fault_injector(
    options: RunOptions,
    env: dict[str, str],
    out_dir: Path,
    stream: IO[str],
    outcome: RunOutcome,
    on_host: Callable[[str, list[str]], list[str]],
):
    """The kill/restart injector of `options.faults` (None without faults); its log is the outcome's."""
    if not options.faults:
        return None
    from ltl_coord_cli.fault_injection import ProcessFaultInjector

    def respawn(agent_id: int, n: int) -> Child:
        cmd = agent_command(
            agent_id,
            options.scenario,
            options.mode,
            event_faults=options.event_faults,
            state_timeout=agent_state_timeout(options),
            budget=options.budget,
            team_key_file=options.team_key_file,
        )
        name = f"agent_{agent_id}"
        return _spawn(name, on_host(name, cmd), env, out_dir, log_name=f"{name}.restart{n}")

    injector = ProcessFaultInjector(options.faults, respawn, stream if options.progress else None)
    injector.log = outcome.faults
    return injector


def _link_injector(options: RunOptions, hosts, stream: IO[str], outcome: RunOutcome):
    """The partition injector of `options.faults` (None without partitions or virtual hosts); its
    log is the outcome's."""
    from ltl_coord_cli.fault_injection import LinkFaultInjector
    from ltl_coord_cli.fault_spec import Partition

    if hosts is None or not any(isinstance(f, Partition) for f in options.faults):
        return None
    injector = LinkFaultInjector(
        options.faults, hosts.set_loss, options.loss, stream if options.progress else None
    )
    injector.log = outcome.faults
    return injector


def _stall_injector(options: RunOptions, stream: IO[str], outcome: RunOutcome):
    """The SIGSTOP/SIGCONT injector of `options.faults` (None without stalls); its log is the
    outcome's."""
    from ltl_coord_cli.fault_injection import StallInjector
    from ltl_coord_cli.fault_spec import Stall

    if not any(isinstance(f, Stall) for f in options.faults):
        return None
    injector = StallInjector(options.faults, stream if options.progress else None)
    injector.log = outcome.faults
    return injector


class _DeferredInterrupt:
    """Ctrl-C (SIGINT) while a run is supervised: the handler only notes it, and `check` raises
    KeyboardInterrupt at the supervision loop's own points. Python's default handler raises it
    wherever the main thread is, also inside rclpy's executor, which it can leave in a state in
    which the observer's shutdown waits for ever. Installed in the main thread only; the previous
    handler is back after `restore` (a second Ctrl-C during the clean-up is noted, not raised)."""

    def __init__(self) -> None:
        self.requested = False
        self._previous: Any = None
        self._installed = threading.current_thread() is threading.main_thread()
        if self._installed:
            self._previous = signal.signal(signal.SIGINT, self._note)

    def _note(self, signum: int, frame: object) -> None:
        self.requested = True

    def check(self) -> None:
        if self.requested:
            raise KeyboardInterrupt

    def restore(self) -> None:
        if self._installed:
            signal.signal(signal.SIGINT, self._previous)
            self._installed = False


def run_distributed(
    options: RunOptions, stream: IO[str] = sys.stderr, on_started: Callable[[list[Child]], None] | None = None
) -> RunOutcome:
    """Start, supervise and stop the distributed run; see the module doc."""
    from ltl_coord_cli.domain_lease import acquire_domain_id
    from ltl_coord_cli.shm_cleanup import cleanup as shm_cleanup

    out_dir = options.out_dir
    out_dir.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    lease = None
    if env.get("ROS_DOMAIN_ID", "").strip():
        domain_id = int(env["ROS_DOMAIN_ID"])
    else:
        lease = acquire_domain_id()
        domain_id = lease.domain_id
        env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    dds = dds_environment(env)
    plan = None
    if options.hosts == "netns":
        from ltl_coord_cli.hosts import NetworkPlan, host_environment, network_profile

        plan = NetworkPlan.for_nodes(host_nodes(options))
        if dds:  # the team profile, with the heartbeat period of lossy links
            profile = network_profile(team_profile(), out_dir / "fastdds_network.xml")
            dds = {k: str(profile) for k in dds}
        dds.update(host_environment(plan, options.static_peers))
    env.update(dds)
    if options.sros2_keystore is not None:
        env.update(
            ROS_SECURITY_KEYSTORE=str(options.sros2_keystore),
            ROS_SECURITY_ENABLE="true",
            ROS_SECURITY_STRATEGY="Enforce",
        )
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_COLORIZED_OUTPUT"] = "0"
    children: list[Child] = []
    observer = None
    outcome = RunOutcome(ExitCode.FAULT, "", out_dir, children)
    duration = options.duration
    if duration is None:  # the scenario's, for the progress line
        duration = load_scenario(options.scenario).simulation.duration
    progress = _Progress(
        stream,
        duration,
        options.progress,
        rate=options.rate if options.mode == "realtime" else None,
    )
    recorder = None
    hosts = None
    stalls = None

    def on_host(name: str, cmd: list[str]) -> list[str]:
        """`cmd` run on node `name`'s virtual host (netns), else as it is; in its SROS2 enclave
        with `sros2_keystore`."""
        if options.sros2_keystore is not None:
            at = cmd.index("--ros-args") + 1
            cmd = cmd[:at] + ["--enclave", enclave_of(name)] + cmd[at:]
        return cmd if hosts is None else hosts.command(name, cmd)

    def on_observer_host():
        """The block in the observer's host (netns): its participants talk on that host's link."""
        return nullcontext() if hosts is None else hosts.inside(OBSERVER_HOST)

    interrupt = _DeferredInterrupt()

    def spin(seconds: float) -> None:
        """The observer's callbacks for `seconds`, then a Ctrl-C noted meanwhile is raised here."""
        assert observer is not None
        observer.spin(seconds)
        interrupt.check()

    try:
        if options.team_key_file is None and options.authenticate:
            write_key_file(out_dir / TEAM_KEY_FILE, TeamKey.new())
            options = replace(options, team_key_file=out_dir / TEAM_KEY_FILE)
        # Fast DDS shared-memory segments left by processes killed earlier (kill -9, crashes).
        shm_cleanup()
        if plan is not None:
            hosts = start_hosts(plan, options.loss)
        children.append(_spawn("simulator", on_host("simulator", simulator_command(options)), env, out_dir))
        for aid in options.agent_ids:
            children.append(
                _spawn(
                    f"agent_{aid}",
                    on_host(
                        f"agent_{aid}",
                        agent_command(
                            aid,
                            options.scenario,
                            options.mode,
                            event_faults=options.event_faults,
                            state_timeout=agent_state_timeout(options),
                            budget=options.budget,
                            team_key_file=options.team_key_file,
                        ),
                    ),
                    env,
                    out_dir,
                )
            )
        if options.foxglove is not None:
            children.append(
                _spawn("foxglove_bridge", on_host("foxglove_bridge", bridge_command(options)), env, out_dir)
            )
        if options.progress:
            stream.write(
                f"run: ROS_DOMAIN_ID={domain_id}, {len(children)} processes "
                f"(simulator + {len(options.agent_ids)} agents"
                + (", Foxglove bridge" if options.foxglove is not None else "")
                + f"), logs in {out_dir}\n"
            )
            if options.foxglove is not None:
                host, port = options.foxglove
                stream.write(f"run: live view: open Foxglove, connection ws://{host}:{port}\n")
            stream.flush()
        with _process_environment(dds), on_observer_host():
            observer = RunObserver(
                domain_id, read_key_file(options.team_key_file) if options.team_key_file is not None else None
            )
        sim = children[0]
        expected = {SIM_NODE} | {("agent", f"/agent_{a}") for a in options.agent_ids}
        if options.foxglove is not None:
            expected.add(BRIDGE_NODE)
        deadline = time.monotonic() + options.startup_timeout
        message = "nodes not discovered"
        started = False
        while time.monotonic() < deadline:
            dead = next((c for c in children if c.popen.poll() is not None), None)
            if dead is not None:
                outcome.cause = "before the start: " + _describe_exit(dead)
                return outcome
            missing = observer.missing_nodes(expected)
            if missing:
                message = "nodes not discovered: " + ", ".join(
                    f"{ns.rstrip('/')}/{name}" for name, ns in sorted(missing, key=lambda m: m[1])
                )
                spin(STARTUP_POLL)
                continue
            if options.record and recorder is None:
                from ltl_coord_cli.recording import start_run_recording

                try:
                    with _process_environment(dds), on_observer_host():
                        recorder = start_run_recording(
                            out_dir / "run.mcap",
                            domain_id,
                            options.agent_ids,
                            timeout=options.startup_timeout,
                        )
                except RuntimeError as exc:
                    outcome.cause = str(exc)
                    return outcome
            started, message = observer.request_start(timeout=5.0)
            if started:
                break
            spin(STARTUP_POLL)
        if not started:
            outcome.cause = f"the run did not start within {options.startup_timeout:g} s ({message})"
            return outcome
        wall0 = time.monotonic()
        if observer.refused_replies:
            stream.write(
                f"run: warning: refused {observer.refused_replies} start replies without the team's "
                f"tag: {another_simulator(domain_id)}\n"
            )
        if on_started is not None:
            on_started(children)
        injector = _fault_injector(options, env, out_dir, stream, outcome, on_host)
        links = _link_injector(options, hosts, stream, outcome)
        stalls = _stall_injector(options, stream, outcome)
        while True:
            spin(0.1)
            progress.show(
                observer.sim_time, time.monotonic() - wall0, observer.events, monitor=observer.monitor
            )
            if injector is not None:
                injector.tick(observer.sim_time, children)
            if links is not None:
                links.tick(observer.sim_time)
            if stalls is not None:
                stalls.tick(observer.sim_time, children)
            dead = next(
                (
                    c
                    for c in children
                    if c.popen.poll() is not None and not (injector is not None and injector.expected_dead(c))
                ),
                None,
            )
            if dead is None:
                continue
            if dead is sim:
                outcome.sim_code = sim.popen.returncode
                progress.show(
                    observer.sim_time,
                    time.monotonic() - wall0,
                    observer.events,
                    force=True,
                    monitor=observer.monitor,
                )
                if sim.popen.returncode in (ExitCode.OK, ExitCode.VIOLATION):
                    outcome.exit_code = sim.popen.returncode
                else:
                    outcome.cause = (
                        injector.cause_prefix(sim) if injector is not None else ""
                    ) + _describe_exit(sim)
                return outcome
            outcome.cause = _describe_exit(dead)
            return outcome
    except KeyboardInterrupt:
        outcome.exit_code = ExitCode.INTERRUPTED
        outcome.cause = "interrupted (Ctrl-C)"
        return outcome
    finally:
        try:
            progress.end()
            if stalls is not None:
                stalls.release()  # a stopped process would not stop on SIGINT
            # the simulator first (SIGINT makes it write the run directory), then the agents
            stop_children(children)
            if recorder is not None:
                recorder.stop()
            if outcome.sim_code is None and children:
                outcome.sim_code = children[0].popen.returncode
            if observer is not None:
                observer.close()
            shm_cleanup()
            if hosts is not None:
                hosts.close()
            if lease is not None:
                lease.release()
        finally:
            interrupt.restore()
