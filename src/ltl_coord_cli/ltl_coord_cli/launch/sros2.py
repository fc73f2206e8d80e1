"""SROS2 pass-through: whether the Fast DDS of this environment has the DDS Security plugins an
enclave needs (a stock Jazzy install does; the pinned PyPI build does not)."""

from __future__ import annotations

import sys
from pathlib import Path

# the builtin plugin names Fast DDS registers when built with security
PLUGINS = (b"builtin.PKI-DH", b"builtin.Access-Permissions", b"builtin.AES-GCM-GMAC")
ENCLAVE_ROOT = "/ltl_coord"  # each node's enclave is ENCLAVE_ROOT/<node name>


def fastdds_library() -> Path | None:
    """The Fast DDS shared library the nodes load (the venv's), None when none is found."""
    for name in ("libfastdds.so", "libfastrtps.so"):
        for lib in (Path(sys.prefix) / "lib").glob(name + "*"):
            return lib.resolve()
    return None


def missing_plugins(lib: Path | None) -> list[str]:
    """The security plugins `lib` lacks (all of them when there is no library)."""
    if lib is None:
        return [p.decode() for p in PLUGINS]
    data = lib.read_bytes()
    return [p.decode() for p in PLUGINS if p not in data]


def enclave_of(node: str) -> str:
    return f"{ENCLAVE_ROOT}/{node}"
