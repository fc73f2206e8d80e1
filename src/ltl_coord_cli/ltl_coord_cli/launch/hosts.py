"""Virtual hosts: every node of a run on its own network namespace with a private /dev/shm.

The network plan (one place for every name and address):
- the switch: network namespace `ltlc-<pid>-<tag>-switch` holding the bridge `br0` (multicast
  snooping off, so DDS multicast reaches every port without an IGMP querier);
- one host per node: network namespace `ltlc-<pid>-<tag>-<node>` with the interface `eth0`,
  address 198.18.0.<i+1>/24 (198.18.0.0/15 is reserved for benchmarking networks: nothing outside
  the test network answers it), the multicast route 224.0.0.0/4 on eth0 and no other route;
- the link of host i: a veth pair created inside the namespaces (`eth0` in the host, `p<i>` in the
  switch, a port of br0); nothing is created in, or changed on, the machine's own network;
- packet loss and partitions: the nftables table `inet ltl_coord` in a host namespace, chains on
  the output and input hooks, `meta l4proto udp numgen random mod 100 < P drop` in each (P % of
  the UDP datagrams lost on the host's link, in both directions);
- a node runs in its host through `ip netns exec <ns> unshare -m sh -c 'mount -t tmpfs tmpfs
  /dev/shm && exec ...'`: its own mount namespace with an empty /dev/shm, so no shared memory
  connects two hosts.

`<pid>` is the process that created the network and `<tag>` a random per-run id. Everything is
removed by `VirtualHosts.close` (a `with` block: also on Ctrl-C, on an exception and half-way
through set-up); the veths, bridge, nftables tables and shm mounts go with their namespaces. A run
killed with SIGKILL leaves its namespaces: `remove_leftovers` (called before each set-up) deletes
every `ltlc-*` namespace whose creating process is gone and in which no process lives.
"""

from __future__ import annotations

import ctypes
import os
import re
import secrets
import shutil
import subprocess
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from ltl_coord_cli.errors import CliError
from ltl_coord_cli.launch.processes import pid_alive

NAME_PREFIX = "ltlc-"
NETNS_DIR = Path("/run/netns")
SUBNET = "198.18.0"  # the hosts' /24 inside the benchmarking range 198.18.0.0/15
PREFIX_LENGTH = 24
MULTICAST_ROUTE = "224.0.0.0/4"
HOST_IFACE = "eth0"
BRIDGE = "br0"
NFT_TABLE = "ltl_coord"
# the orchestrator's own observer node (graph discovery, the start call, progress) lives here
OBSERVER_HOST = "observer"
CLONE_NEWNET = 0x40000000
# capability bits (linux/capability.h): network namespaces and links need CAP_NET_ADMIN, the
# namespaces themselves and the private /dev/shm mounts CAP_SYS_ADMIN
CAP_NET_ADMIN = 12
CAP_SYS_ADMIN = 21
_LEFTOVER = re.compile(rf"{NAME_PREFIX}(?P<pid>[0-9]+)-(?P<tag>[0-9a-f]+)-[A-Za-z0-9_]+")
SHM_MOUNT = 'mount -t tmpfs tmpfs /dev/shm && exec "$0" "$@"'


@dataclass(frozen=True)
class Host:
    """One virtual machine: a node's network namespace, its link and address."""

    node: str  # "simulator", "agent_<id>", "observer", ...
    netns: str
    address: str  # IPv4 of eth0
    port: str  # the link's end in the switch (a port of the bridge)


@dataclass(frozen=True)
class NetworkPlan:
    run_id: str  # "<pid>-<tag>"
    switch: str  # network namespace of the bridge
    hosts: tuple[Host, ...]

    @classmethod
    def for_nodes(cls, nodes: Sequence[str], run_id: str | None = None) -> NetworkPlan:
        """One host per node, addresses 198.18.0.1, .2, ... in the order of `nodes`."""
        if len(set(nodes)) != len(nodes):
            raise ValueError(f"node names must be distinct: {list(nodes)}")
        if len(nodes) > 250:
            raise ValueError(f"at most 250 hosts on the /24, got {len(nodes)}")
        rid = run_id or f"{os.getpid()}-{secrets.token_hex(3)}"
        hosts = tuple(
            Host(node=n, netns=f"{NAME_PREFIX}{rid}-{n}", address=f"{SUBNET}.{i + 1}", port=f"p{i}")
            for i, n in enumerate(nodes)
        )
        return cls(run_id=rid, switch=f"{NAME_PREFIX}{rid}-switch", hosts=hosts)

    def host(self, node: str) -> Host:
        return next(h for h in self.hosts if h.node == node)

    @property
    def namespaces(self) -> tuple[str, ...]:
        return (self.switch, *(h.netns for h in self.hosts))

    def static_peers(self) -> str:
        """ROS_STATIC_PEERS: every host's address, ';'-separated."""
        return ";".join(h.address for h in self.hosts)


def host_environment(plan: NetworkPlan, static_peers: bool = False) -> dict[str, str]:
    """The ROS / Fast DDS variables of every node on the virtual hosts (and of the observer).

    - discovery range SUBNET: multicast discovery on the test network (LOCALHOST would keep each
      participant to its own host); with `static_peers` LOCALHOST plus ROS_STATIC_PEERS = every host's
      address (multicast kept to each host), as on a network without multicast;
    - Fast DDS builtin transports UDPv4 only: the namespaces share one kernel's machine id, from
      which Fast DDS derives its host id, so it would take the hosts for one machine and offer its
      shared-memory transport between them; on separate machines it never would."""
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}
    if static_peers:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        env["ROS_STATIC_PEERS"] = plan.static_peers()
    return env


# [s] reliable writers' heartbeat period on the virtual hosts (Fast DDS default 3 s): a lockstep
# step waits for every command, and a lost datagram is only resent after the writer's next
# heartbeat; measured on the paper run at 5 % loss, 5 s sim: 3 s stalled a step past the 10 s step
# timeout, 50 ms gave 19 steps/s, 10 ms 45 steps/s. Heartbeats go out only while data is unacknowledged.
HEARTBEAT_PERIOD = 0.010
_FASTDDS_NS = "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"


def network_profile(team_profile: Path, out: Path) -> Path:
    """`team_profile` (the team's Fast DDS profile) plus a default data writer profile with the
    heartbeat period HEARTBEAT_PERIOD, written to `out`."""
    import xml.etree.ElementTree as ET

    ET.register_namespace("", _FASTDDS_NS)
    tree = ET.parse(team_profile)
    profiles = tree.getroot().find(f"{{{_FASTDDS_NS}}}profiles")
    assert profiles is not None, f"no <profiles> in {team_profile}"
    writer = ET.SubElement(
        profiles,
        f"{{{_FASTDDS_NS}}}data_writer",
        profile_name="ltl_coord_network_writer",
        is_default_profile="true",
    )
    period = ET.SubElement(
        ET.SubElement(writer, f"{{{_FASTDDS_NS}}}times"), f"{{{_FASTDDS_NS}}}heartbeatPeriod"
    )
    ET.SubElement(period, f"{{{_FASTDDS_NS}}}sec").text = "0"
    ET.SubElement(period, f"{{{_FASTDDS_NS}}}nanosec").text = str(round(HEARTBEAT_PERIOD * 1e9))
    tree.write(out, encoding="UTF-8", xml_declaration=True)
    return out


def _capabilities() -> int:
    """The effective capability mask of this process (/proc/self/status CapEff)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("CapEff:"):
            return int(line.split()[1], 16)
    return 0


def check_support(need_nft: bool = False) -> None:
    """CliError (exit 2) in one line when virtual hosts cannot be made here; see `unsupported`."""
    reason = unsupported(need_nft)
    if reason is not None:
        raise CliError(f"--hosts netns: {reason}")


def unsupported(need_nft: bool = False) -> str | None:
    """Why this process cannot create the virtual hosts (None when it can)."""
    caps = _capabilities()
    missing = [
        n
        for n, bit in (("CAP_NET_ADMIN", CAP_NET_ADMIN), ("CAP_SYS_ADMIN", CAP_SYS_ADMIN))
        if not caps >> bit & 1
    ]
    if missing:
        return (
            f"network namespaces need root ({' and '.join(missing)} missing); "
            "run as root or use --hosts local"
        )
    for tool, package in (("ip", "iproute2"), ("unshare", "util-linux")) + (
        (("nft", "nftables"),) if need_nft else ()
    ):
        if shutil.which(tool) is None:
            return f"`{tool}` not found (install the Debian package {package})"
    return None


def _ip(*args: str) -> None:
    proc = subprocess.run(["ip", *args], capture_output=True, text=True)
    if proc.returncode != 0:
        raise CliError(f"--hosts netns: `ip {' '.join(args)}` failed: {proc.stderr.strip()}", code=3)


def _nft(netns: str, script: str) -> None:
    proc = subprocess.run(
        ["ip", "netns", "exec", netns, "nft", "-f", "-"], input=script, capture_output=True, text=True
    )
    if proc.returncode != 0:
        raise CliError(f"--hosts netns: nft in {netns} failed: {proc.stderr.strip()}", code=3)


def our_namespaces() -> list[str]:
    """Every network namespace named by this module (any run)."""
    try:
        names = [p.name for p in NETNS_DIR.iterdir()]
    except OSError:
        return []
    return sorted(n for n in names if _LEFTOVER.fullmatch(n))


def _namespace_in_use(name: str) -> bool:
    proc = subprocess.run(["ip", "netns", "pids", name], capture_output=True, text=True)
    return proc.returncode == 0 and bool(proc.stdout.strip())


def remove_leftovers() -> list[str]:
    """Delete the namespaces of runs that died without tearing down (creator gone, no process
    inside); the names removed."""
    removed = []
    for name in our_namespaces():
        match = _LEFTOVER.fullmatch(name)
        assert match is not None
        if pid_alive(int(match["pid"])) or _namespace_in_use(name):
            continue
        if subprocess.run(["ip", "netns", "del", name], capture_output=True).returncode == 0:
            removed.append(name)
    return removed


def loss_rules(percent: float) -> str:
    """The nft script that (re)writes a host's loss table: `percent` % of the UDP datagrams dropped
    on output and on input (0: the chains stay, empty)."""
    if not 0 <= percent <= 100:
        raise ValueError(f"loss must be in [0, 100] %, got {percent:g}")
    whole = round(percent)
    lines = [
        f"table inet {NFT_TABLE} {{}}",
        f"flush table inet {NFT_TABLE}",
        f"table inet {NFT_TABLE} {{",
    ]
    for chain, hook in (("out", "output"), ("in", "input")):
        lines.append(f"  chain {chain} {{ type filter hook {hook} priority 0; policy accept;")
        if whole >= 100:
            lines.append("    meta l4proto udp drop")
        elif whole > 0:
            lines.append(f"    meta l4proto udp numgen random mod 100 < {whole} drop")
        lines.append("  }")
    lines.append("}")
    return "\n".join(lines) + "\n"


class VirtualHosts:
    """The switch and one host per node of `plan`; use as a context manager (teardown on exit)."""

    def __init__(self, plan: NetworkPlan, loss: float = 0.0) -> None:
        self.plan = plan
        self.loss = loss
        self.created: list[str] = []  # namespaces made so far (torn down even half-way)

    def __enter__(self) -> VirtualHosts:
        try:
            self.setup()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _add_netns(self, name: str) -> None:
        _ip("netns", "add", name)
        self.created.append(name)

    def setup(self) -> None:
        plan = self.plan
        self._add_netns(plan.switch)
        _ip("-n", plan.switch, "link", "add", BRIDGE, "type", "bridge", "mcast_snooping", "0")
        _ip("-n", plan.switch, "link", "set", BRIDGE, "up")
        for h in plan.hosts:
            self._add_netns(h.netns)
            # created in the switch with its peer in the host: never in the machine's namespace
            _ip(
                "-n",
                plan.switch,
                "link",
                "add",
                h.port,
                "type",
                "veth",
                "peer",
                "name",
                HOST_IFACE,
                "netns",
                h.netns,
            )
            _ip("-n", plan.switch, "link", "set", h.port, "master", BRIDGE)
            _ip("-n", plan.switch, "link", "set", h.port, "up")
            _ip("-n", h.netns, "addr", "add", f"{h.address}/{PREFIX_LENGTH}", "dev", HOST_IFACE)
            _ip("-n", h.netns, "link", "set", "lo", "up")
            _ip("-n", h.netns, "link", "set", HOST_IFACE, "multicast", "on")
            _ip("-n", h.netns, "link", "set", HOST_IFACE, "up")
            _ip("-n", h.netns, "route", "add", MULTICAST_ROUTE, "dev", HOST_IFACE)
            if self.loss > 0:
                self.set_loss(h.node, self.loss)

    def set_loss(self, node: str, percent: float) -> None:
        """`percent` % of the UDP datagrams lost on `node`'s link, both directions (100: partition)."""
        _nft(self.plan.host(node).netns, loss_rules(percent))

    def close(self) -> None:
        """Delete every namespace made (the hosts first, then the switch); idempotent."""
        for name in reversed(self.created):
            subprocess.run(["ip", "netns", "del", name], capture_output=True)
        self.created.clear()

    def command(self, node: str, cmd: Sequence[str]) -> list[str]:
        """`cmd` run in `node`'s host: its network namespace and a private empty /dev/shm."""
        netns = self.plan.host(node).netns
        return ["ip", "netns", "exec", netns, "unshare", "-m", "sh", "-c", SHM_MOUNT, *cmd]

    @contextmanager
    def inside(self, node: str) -> Iterator[None]:
        """The calling thread in `node`'s network namespace for the block, then back in its own.

        Sockets keep the namespace they were made in, and threads started in the block inherit
        it: a DDS participant created here talks on that host's link for its whole life. Observed:
        in a process that had already created a participant outside (a local run), one created
        here discovered no node; `bench multihost` runs each row in a process of its own."""
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        own = os.open("/proc/thread-self/ns/net", os.O_RDONLY)
        target = os.open(NETNS_DIR / self.plan.host(node).netns, os.O_RDONLY)
        try:
            if libc.setns(target, CLONE_NEWNET) != 0:
                raise OSError(ctypes.get_errno(), "setns into " + self.plan.host(node).netns)
            try:
                yield
            finally:
                if libc.setns(own, CLONE_NEWNET) != 0:
                    raise OSError(ctypes.get_errno(), "setns back to this process's network namespace")
        finally:
            os.close(target)
            os.close(own)
