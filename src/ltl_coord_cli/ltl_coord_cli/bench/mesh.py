"""All-pairs discovery of P separate processes on this host (Fast DDS participant limits).

`mesh_discovery(P)` starts P processes (`echo_node mesh`), each with one publisher and one
subscriber of the events' QoS on a common topic, and reports for every process how many of the
other P - 1 it matched and how long that took. Fast DDS maps each participant of a domain to its
own UDP ports (RTPS 9.6.1.1, participant ids 0, 1, 2, ...); with ROS_AUTOMATIC_DISCOVERY_RANGE=
LOCALHOST the rmw adds 127.0.0.1 as the only initial peer, so this is the check that P processes
still find each other.
"""

from __future__ import annotations

import json
import subprocess
import time

from ltl_coord_cli.bench import processes as procs

MODULE = "ltl_coord_cli.bench.echo_node"


def mesh_discovery(peers: int, timeout: float = 60.0, extra_env: dict[str, str] | None = None) -> dict:
    """Every process's matched counts; `complete` when each matched all others."""
    with procs.leased_domain() as domain_id:
        env = procs.child_env(domain_id, extra_env)
        t0 = time.time()
        children = [
            procs.spawn(
                f"mesh_{i}",
                procs.python_module(
                    MODULE, "mesh", "--id", str(i), "--peers", str(peers), "--timeout", f"{timeout:g}"
                ),
                env,
                stdin=subprocess.PIPE,
            )
            for i in range(1, peers + 1)
        ]
        rows: list[dict] = []
        try:
            # each process prints its line once matched (or at its timeout): read them in turn
            for c in children:
                assert c.popen.stdout is not None and c.popen.stdin is not None  # both are pipes
                line = c.popen.stdout.readline()
                if line.strip().startswith("{"):
                    rows.append(json.loads(line))
            for c in children:  # release them all together (stdin EOF)
                try:
                    if c.popen.stdin is not None:
                        c.popen.stdin.close()
                except OSError:
                    pass
            settle = time.monotonic() + 10.0
            while time.monotonic() < settle and any(c.popen.poll() is None for c in children):
                time.sleep(0.05)
        finally:
            procs.stop(children)
    matched = [r for r in rows if r.get("matched_wall")]
    return {
        "peers": peers,
        "reported": len(rows),
        "complete": len(matched) == peers,
        "min_publishers_matched": min((r["publishers_matched"] for r in rows), default=0),
        "min_subscribers_matched": min((r["subscribers_matched"] for r in rows), default=0),
        "slowest_match_s": max((r["matched_wall"] - t0 for r in matched), default=None),
        "rows": rows,
    }
