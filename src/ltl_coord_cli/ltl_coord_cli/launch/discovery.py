"""How a distributed run's participants find each other: `--discovery`, and the discovery server.

Modes (`resolve_mode` picks one for `auto`):

- `localhost`: Fast DDS's simple discovery kept to this host (ROS_AUTOMATIC_DISCOVERY_RANGE=
  LOCALHOST): every participant announces itself to the fixed unicast ports of 127.0.0.1, which
  reach at most `team_size.LOCALHOST_PARTICIPANTS` participants of one domain;
- `server`: the Fast DDS discovery server of the pinned wheel (`fast-discovery-server` in the
  venv's bin/) as one more process of the run, on 127.0.0.1 (with `--hosts netns`: on the
  observer's host), its UDP port leased like the domain (`domain_lease.acquire_port`), its log
  RUN_DIR/discovery_server.log; every node gets ROS_DISCOVERY_SERVER; the Foxglove bridge and the
  CLI's graph tools (`topic`, `node`, `bag`, the run's recorder) join as super clients, which the
  server tells every endpoint of the graph (a plain client learns only what it matches);
- `subnet` (`--hosts netns`): multicast discovery on the virtual hosts' network;
- `static` (`--hosts netns`, also `--static-peers`): unicast to every host (ROS_STATIC_PEERS).

`auto`: on this host `localhost` while the team fits its participant limit, else `server`; on
virtual hosts `subnet` (`static` with `--static-peers`). Why not the server for every team (its
start-up costs no more, measured in docs/benchmarks.md): it is one more process whose death ends
the run, so a team that fits the simple discovery does without it.

While a run's server lives, `<lock dir>/domain-<id>.server` holds its address and the run's PID,
so that `ltl-coord topic|node|bag --domain ID` reach the team's graph without being told.
"""

from __future__ import annotations

import os
import socket
import sys
import sysconfig
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager, nullcontext
from pathlib import Path
from typing import TYPE_CHECKING

from ltl_coord_cli.errors import CliError
from ltl_coord_cli.launch.processes import Child, pid_alive

if TYPE_CHECKING:
    from ltl_coord_cli.launch.hosts import VirtualHosts

MODES = ("auto", "localhost", "server", "subnet", "static")
# below every ROS domain's ports (7400 + 250 d + ...): no DDS participant ever takes one
SERVER_PORTS = range(7300, 7400)
SERVER_NAME = "discovery_server"  # its log RUN_DIR/discovery_server.log, its name in faults
SERVER_READY = "### Server is running ###"  # what the server prints once it listens
SERVER_READY_TIMEOUT = 20.0  # [s] wall: from spawn to SERVER_READY in its log
LOCALHOST = "127.0.0.1"


def check_mode(requested: str, hosts: str, static_peers: bool) -> None:
    """CliError (exit 2) when `--discovery` cannot work with `--hosts` / `--static-peers`."""
    if requested not in MODES:
        raise CliError(f"--discovery must be one of {', '.join(MODES)}, got {requested!r}")
    if static_peers and requested not in ("auto", "static"):
        raise CliError(f"--static-peers is --discovery static, not --discovery {requested}")
    if hosts != "netns" and requested in ("subnet", "static"):
        raise CliError(
            f"--discovery {requested} needs --hosts netns (on this host every ROS packet stays on "
            "127.0.0.1: --discovery localhost or server)"
        )
    if hosts == "netns" and requested == "localhost":
        raise CliError(
            "--discovery localhost cannot reach the other virtual hosts of --hosts netns: use "
            "subnet, static or server"
        )


def resolve_mode(requested: str, hosts: str, static_peers: bool, participants: int) -> str:
    """The discovery a run uses: `requested`, or for `auto` the rule of the module doc."""
    from ltl_coord_cli.launch.team_size import LOCALHOST_PARTICIPANTS

    if requested != "auto":
        return requested
    if hosts == "netns":
        return "static" if static_peers else "subnet"
    return "localhost" if participants <= LOCALHOST_PARTICIPANTS else "server"


def port_free(port: int, address: str = LOCALHOST) -> bool:
    """True when a UDP socket can bind `address:port` now (nothing else listens there)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.bind((address, port))
        except OSError:
            return False
    return True


def check_port(port: int) -> None:
    """CliError (exit 2) naming `--discovery-port` when `port` is not a free UDP port here."""
    if not 1024 <= port <= 65535:
        raise CliError(f"--discovery-port must be a UDP port in 1024..65535, got {port}")
    if not port_free(port):
        raise CliError(f"--discovery-port {port}: UDP port {port} of {LOCALHOST} is in use")


def server_executable() -> Path:
    """`fast-discovery-server` of the pinned Fast DDS wheel, in this interpreter's venv."""
    return Path(sys.prefix) / "bin" / "fast-discovery-server"


def server_environment(env: Mapping[str, str]) -> dict[str, str]:
    """`env` plus the wheel's shared libraries (the venv's lib/, ros_fastrtps.libs) on
    LD_LIBRARY_PATH: the server binary does not find them itself."""
    libs = [str(Path(sys.prefix) / "lib"), str(Path(sysconfig.get_paths()["purelib"]) / "ros_fastrtps.libs")]
    if env.get("LD_LIBRARY_PATH"):
        libs.append(env["LD_LIBRARY_PATH"])
    return {**env, "LD_LIBRARY_PATH": ":".join(libs)}


def server_command(address: str, port: int) -> list[str]:
    return [str(server_executable()), "--server-id", "0", "--udp-address", address, "--udp-port", str(port)]


def client_environment(address: str, port: int) -> dict[str, str]:
    """The variables of every participant of a run under the server (server id 0 first)."""
    return {"ROS_DISCOVERY_SERVER": f"{address}:{port}"}


SUPER_CLIENT = {"ROS_SUPER_CLIENT": "TRUE"}


def _record_path(domain: int) -> Path:
    from ltl_coord_cli.launch.domain_lease import lock_dir

    return lock_dir() / f"domain-{domain}.server"


def known_server(domain: int) -> str | None:
    """ROS_DISCOVERY_SERVER of the run on `domain` that serves one on this host, else None (also
    when the run that wrote the record is gone)."""
    try:
        text = _record_path(domain).read_text()
        address, pid = text.split()
        alive = pid_alive(int(pid))
    except (OSError, ValueError, RuntimeError):
        return None
    return address if alive else None


def tool_environment(domain: int, env: Mapping[str, str]) -> dict[str, str]:
    """The variables that make a graph tool (topic, node, bag, recorder) see all of `domain`:
    under a discovery server (the user's ROS_DISCOVERY_SERVER, else the one a run on `domain`
    serves) a super client of it; nothing otherwise."""
    server = env.get("ROS_DISCOVERY_SERVER", "").strip() or known_server(domain)
    if not server:
        return {}
    return {"ROS_DISCOVERY_SERVER": server, **SUPER_CLIENT}


def wait_until_ready(child: Child, timeout: float = SERVER_READY_TIMEOUT) -> str:
    """'' once the server `child` printed SERVER_READY; else why not (it died, or timed out)."""
    from ltl_coord_cli.launch.processes import describe_exit

    deadline = time.monotonic() + timeout
    while True:
        try:
            if SERVER_READY in child.log_path.read_text(errors="replace"):
                return ""
        except OSError:
            pass
        if child.popen.poll() is not None:
            return f"the discovery server did not start: {describe_exit(child)}"
        if time.monotonic() >= deadline:
            return f"the discovery server did not report ready within {timeout:g} s (log {child.log_path})"
        time.sleep(0.02)


@contextmanager
def served_record(domain: int, address: str) -> Iterator[None]:
    """`<lock dir>/domain-<id>.server` for the block: the graph tools find the server by it."""
    path = _record_path(domain)
    tmp = path.with_suffix(".server.tmp")
    tmp.write_text(f"{address} {os.getpid()}\n")
    tmp.replace(path)
    try:
        yield
    finally:
        try:
            if path.read_text().split()[1:] == [str(os.getpid())]:
                path.unlink()
        except (OSError, IndexError):
            pass


class ServerFailed(RuntimeError):
    """The run's discovery server did not come up; the message says why."""


@contextmanager
def discovery_server(
    env: Mapping[str, str], out_dir: Path, domain: int, port: int | None, hosts: VirtualHosts | None = None
) -> Iterator[tuple[Child, dict[str, str]]]:
    """The run's discovery server, started and ready, stopped when the block is left: yields its
    child (a supervised process of the run) and the variables of every client. Here its port is
    `port` (checked free by the caller) or a leased free one; on virtual hosts (`hosts`) it runs
    on the observer's host, whose network is its own, at `port` or the first of SERVER_PORTS."""
    from ltl_coord_cli.launch.domain_lease import acquire_port
    from ltl_coord_cli.launch.hosts import OBSERVER_HOST
    from ltl_coord_cli.launch.processes import spawn, stop_children

    lease = None
    if hosts is None:
        address = LOCALHOST
        if port is None:
            lease = acquire_port(SERVER_PORTS, port_free)
            port = lease.port
    else:
        address = hosts.plan.host(OBSERVER_HOST).address
        port = port if port is not None else SERVER_PORTS.start
    try:
        cmd = server_command(address, port)
        if hosts is not None:
            cmd = hosts.command(OBSERVER_HOST, cmd)
        child = spawn(SERVER_NAME, cmd, server_environment(env), out_dir)
        try:
            why = wait_until_ready(child)
            if why:
                raise ServerFailed(why)
            with served_record(domain, f"{address}:{port}") if hosts is None else nullcontext():
                yield child, client_environment(address, port)
        finally:
            stop_children([child])
    finally:
        if lease is not None:
            lease.release()
