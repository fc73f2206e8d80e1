"""Capture the RTPS participant announcements (SPDP) on a network interface and print, as JSON,
what each participant announces: its locators and the IPv4 source address its datagrams came from.

    python tests/rtps_sniffer.py IFACE SECONDS

Parsed from the wire by the RTPS 2.x specification (OMG DDSI-RTPS 2.5), independently of Fast DDS:
an Ethernet/IPv4/UDP datagram whose payload starts with b"RTPS"; its DATA submessages (id 0x15)
from the SPDP writer (entity id 0x000100c2) carry a parameter list (PL_CDR) with the locator
parameters 0x0031 (default unicast), 0x0032 (metatraffic unicast), 0x0033 (metatraffic multicast)
and 0x0048 (default multicast): kind (int32; 1 = UDPv4, 16 = Fast DDS shared memory), port
(uint32), address (16 bytes; IPv4 in the last 4). Needs CAP_NET_RAW (run as root).
"""

from __future__ import annotations

import json
import socket
import struct
import sys
import time

ETH_P_ALL = 0x0003
SPDP_WRITER = bytes.fromhex("000100c2")
DATA = 0x15
LOCATOR_PIDS = {
    0x0031: "default_unicast",
    0x0032: "metatraffic_unicast",
    0x0033: "metatraffic_multicast",
    0x0048: "default_multicast",
}
PID_SENTINEL = 0x0001


def _locator(value: bytes, little: bool) -> dict:
    e = "<" if little else ">"
    kind, port = struct.unpack(e + "iI", value[:8])
    address = value[8:24]
    return {
        "kind": kind,
        "port": port,
        "address": socket.inet_ntoa(address[12:]) if kind == 1 else address.hex(),
    }


def parse_spdp(payload: bytes) -> tuple[str, list[dict]] | None:
    """(GUID prefix hex, locators) of an SPDP DATA in an RTPS message, None for anything else."""
    if payload[:4] != b"RTPS" or len(payload) < 20:
        return None
    prefix = payload[8:20].hex()
    pos = 20
    while pos + 4 <= len(payload):
        sub_id, flags = payload[pos], payload[pos + 1]
        little = bool(flags & 1)
        (length,) = struct.unpack("<H" if little else ">H", payload[pos + 2 : pos + 4])
        body = payload[pos + 4 : pos + 4 + length] if length else payload[pos + 4 :]
        if sub_id == DATA and body[8:12] == SPDP_WRITER:
            (to_inline,) = struct.unpack("<H" if little else ">H", body[2:4])
            start = 4 + to_inline
            if flags & 0x02:  # inline QoS: a parameter list up to its sentinel
                while True:
                    pid, plen = struct.unpack("<HH" if little else ">HH", body[start : start + 4])
                    start += 4 + plen
                    if pid == PID_SENTINEL:
                        break
            if not flags & 0x04:  # no serialized payload
                return None
            encapsulation = body[start : start + 2]
            pl_little = encapsulation in (b"\x00\x03", b"\x00\x01")
            e = "<" if pl_little else ">"
            q = start + 4
            locators = []
            while q + 4 <= len(body):
                pid, plen = struct.unpack(e + "HH", body[q : q + 4])
                if pid == PID_SENTINEL:
                    break
                if pid in LOCATOR_PIDS:
                    loc = _locator(body[q + 4 : q + 4 + plen], pl_little)
                    locators.append({"pid": LOCATOR_PIDS[pid], **loc})
                q += 4 + plen
            return prefix, locators
        if length == 0:
            break
        pos += 4 + length
    return None


def capture(iface: str, seconds: float) -> dict[str, dict]:
    sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ALL))
    sock.bind((iface, 0))
    sock.settimeout(0.2)
    seen: dict[str, dict] = {}
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            frame = sock.recv(65535)
        except TimeoutError:
            continue
        if frame[12:14] != b"\x08\x00":  # not IPv4
            continue
        ip = frame[14:]
        ihl = (ip[0] & 0x0F) * 4
        if ip[9] != 17:  # not UDP
            continue
        source = socket.inet_ntoa(ip[12:16])
        parsed = parse_spdp(ip[ihl + 8 :])
        if parsed is None:
            continue
        prefix, locators = parsed
        entry = seen.setdefault(prefix, {"sources": [], "locators": []})
        if source not in entry["sources"]:
            entry["sources"].append(source)
        for loc in locators:
            if loc not in entry["locators"]:
                entry["locators"].append(loc)
    return seen


if __name__ == "__main__":
    print(json.dumps(capture(sys.argv[1], float(sys.argv[2]))))
