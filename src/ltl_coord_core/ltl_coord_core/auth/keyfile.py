"""The team key file: a per-run secret key and run nonce, readable by its owner only.

Format (JSON, versioned; other programs may read it)::

    {"format": "ltl-coord-team-key", "version": 1, "key": "<64 hex digits>", "run_nonce": "<32 hex>"}

The orchestrator writes a fresh file for every run; `ltl-coord keys new FILE` writes one for nodes
started by hand (every process of the team gets the same file). The nonce binds every tag to the
run, so messages recorded in a run made with another file are refused; a file reused for several
runs lets messages of one be replayed in another, so make a new one per run.

A key file is refused unless it is a regular file owned by the reading user with no permission
bits for group or others (`chmod 600`): the key is what makes a message the team's.
"""

from __future__ import annotations

import json
import os
import secrets
import stat
from dataclasses import dataclass
from pathlib import Path

FORMAT = "ltl-coord-team-key"
VERSION = 1
KEY_BYTES = 32  # HMAC-SHA256 key [bytes]
NONCE_BYTES = 16  # run nonce [bytes]
MAX_FILE_BYTES = 4096
TEAM_KEY_FILE = "team.key"  # the key of an orchestrated run, in its run directory


class KeyFileError(ValueError):
    """The key file cannot be used: the message names the file and what is wrong."""


@dataclass(frozen=True)
class TeamKey:
    key: bytes
    run_nonce: bytes

    @classmethod
    def new(cls) -> TeamKey:
        return cls(secrets.token_bytes(KEY_BYTES), secrets.token_bytes(NONCE_BYTES))

    def __repr__(self) -> str:  # never print the secret
        return f"TeamKey(run_nonce={self.run_nonce.hex()})"


def write_key_file(path: str | Path, key: TeamKey) -> None:
    """Create `path` (mode 0600, refused when it exists: nothing is overwritten) holding `key`."""
    text = json.dumps(
        {"format": FORMAT, "version": VERSION, "key": key.key.hex(), "run_nonce": key.run_nonce.hex()}
    )
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
    except FileExistsError:
        raise KeyFileError(f"{path}: exists (a key file is never overwritten)") from None
    except OSError as exc:
        raise KeyFileError(f"{path}: cannot create: {exc.strerror}") from None
    with os.fdopen(fd, "w") as f:
        f.write(text + "\n")


def read_key_file(path: str | Path) -> TeamKey:
    """The key in `path`, after checking the file is the owner's alone (module doc)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except OSError as exc:
        raise KeyFileError(f"{path}: cannot open the team key file: {exc.strerror}") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise KeyFileError(f"{path}: the team key file is not a regular file")
    with os.fdopen(fd, "rb") as f:
        if st.st_uid != os.geteuid():
            raise KeyFileError(f"{path}: the team key file belongs to uid {st.st_uid}, not to this user")
        if st.st_mode & 0o077:
            raise KeyFileError(
                f"{path}: mode {stat.S_IMODE(st.st_mode):04o} lets others read the team key "
                f"(chmod 600 {path})"
            )
        raw = f.read(MAX_FILE_BYTES + 1)
    if len(raw) > MAX_FILE_BYTES:
        raise KeyFileError(f"{path}: larger than {MAX_FILE_BYTES} bytes: not a team key file")
    try:
        data = json.loads(raw)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise KeyFileError(f"{path}: not a team key file ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise KeyFileError(f'{path}: not a team key file (no "format": "{FORMAT}")')
    if data.get("version") != VERSION:
        raise KeyFileError(f"{path}: version {data.get('version')!r}, this program reads {VERSION}")
    return TeamKey(_hex(path, data, "key", KEY_BYTES), _hex(path, data, "run_nonce", NONCE_BYTES))


def _hex(path: str | Path, data: dict[str, object], name: str, size: int) -> bytes:
    value = data.get(name)
    try:
        raw = bytes.fromhex(value) if isinstance(value, str) else b""
    except ValueError:
        raw = b""
    if len(raw) != size:
        raise KeyFileError(f"{path}: key {name!r} must be {2 * size} hex digits")
    return raw
