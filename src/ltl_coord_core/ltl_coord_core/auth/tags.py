"""HMAC-SHA256 tags of serialized messages, bound to the run and to the message's kind.

Every protected message (.msg) has `uint8[32] tag` as its first field, so in its CDR bytes the tag
is at `TAG_OFFSET` whatever the rest holds: the 4-byte encapsulation header comes first and a
uint8 array needs no alignment. The tag is

    HMAC-SHA256(key, run_nonce | kind | 0x00 | bytes 0-1 | bytes after the tag, trailing zeros cut)

over the bytes on the wire, so a receiver checks what it received, never a re-serialization. Not
covered: the encapsulation options (bytes 2-3, padding information for the reader) and trailing
zero bytes: Fast DDS pads a serialized payload to a multiple of 4 between processes (a 149-byte
command arrives as 152 bytes), and the ROS client library's serialization may end with unused
bytes. Neither changes a message: a reader ignores both, and a message cut short by its zeros
does not decode. `kind` names the message's role ("control", "observation", ...): bytes valid as
one kind are not valid as another. The message's own fields bind it to its step or turn and its
agent; `StepWindow` refuses an older step of the same sender again (a replay from this run), the
run nonce refuses one from another run.

A node without a key publishes the zero tag and accepts everything (authentication off); a node
with a key refuses a zero tag as `UNSIGNED` and any other wrong one as `BAD_TAG`.
"""

from __future__ import annotations

import hashlib
import hmac

from ltl_coord_core.auth.keyfile import TeamKey

TAG_OFFSET = 4  # [bytes] after the CDR encapsulation header
TAG_BYTES = 32  # [bytes] HMAC-SHA256
ZERO_TAG = bytes(TAG_BYTES)
_END = TAG_OFFSET + TAG_BYTES
_BLOCK = 64  # [bytes] SHA-256's block, HMAC's key length (RFC 2104)

# the reasons a message is refused (`rejected_messages` in summary.json counts them per topic)
UNSIGNED = "unsigned"  # zero tag: a publisher without the team key
BAD_TAG = "bad_tag"  # forged, altered, of another run or of another kind
MALFORMED = "malformed"  # too short to hold a tag, or (a status) not decodable
REPLAY = "replay"  # a valid tag on a step older than one already accepted from that sender
REASONS = (UNSIGNED, BAD_TAG, MALFORMED, REPLAY)

# the message kinds (part of every tag)
OBSERVATION = "observation"
CONTROL = "control"
EVENT = "event"
RESTORE = "restore"
RESUME = "resume"
STATUS = "status"
START = "start"  # the simulator's start service request
STARTED = "started"  # its reply
KINDS = (OBSERVATION, CONTROL, EVENT, RESTORE, RESUME, STATUS, START, STARTED)


class MessageAuth:
    """Signs and checks serialized messages with the team key (none: authentication off)."""

    def __init__(self, key: TeamKey | None) -> None:
        self.enabled = key is not None
        # RFC 2104 with the two padded keys hashed once: per kind, the inner SHA-256 fed
        # (key ^ ipad) | prefix, and the outer fed key ^ opad; a tag copies both. Two hashlib
        # contexts copy faster than OpenSSL's HMAC context (`hmac.new(...).copy()`): 12.5 us
        # against 20.9 us per 444-byte observation with the caches evicted, 1.3 against 2.0 us hot
        self._inner: dict[str, hashlib._Hash] = {}
        self._outer = hashlib.sha256()
        if key is not None:
            k = key.key if len(key.key) <= _BLOCK else hashlib.sha256(key.key).digest()
            k = k.ljust(_BLOCK, b"\x00")
            self._outer.update(bytes(b ^ 0x5C for b in k))
            ipad = bytes(b ^ 0x36 for b in k)
            self._inner = {
                kind: hashlib.sha256(ipad + key.run_nonce + kind.encode() + b"\x00") for kind in KINDS
            }

    def _tag(self, kind: str, buf: bytes) -> bytes:
        # HMAC(K, m) = H((K ^ opad) | H((K ^ ipad) | m))
        inner = self._inner[kind].copy()
        inner.update(buf[:2] + buf[_END:].rstrip(b"\x00"))
        outer = self._outer.copy()
        outer.update(inner.digest())
        return outer.digest()

    def sign(self, kind: str, buf: bytes) -> bytes:
        """`buf` (a protected message's CDR bytes) with its tag set (unchanged when off)."""
        if not self.enabled:
            return buf
        return buf[:TAG_OFFSET] + self._tag(kind, buf) + buf[_END:]

    def check(self, kind: str, buf: bytes) -> str | None:
        """None when `buf` carries the team's tag for `kind` (always when off), else the reason."""
        if not self.enabled:
            return None
        if len(buf) < _END:
            return MALFORMED
        tag = buf[TAG_OFFSET:_END]
        if tag == ZERO_TAG:
            return UNSIGNED
        return None if hmac.compare_digest(tag, self._tag(kind, buf)) else BAD_TAG


class StepWindow:
    """The newest step accepted per (kind, sender): an older one again is a replay."""

    def __init__(self) -> None:
        self._newest: dict[tuple[str, int], int] = {}

    def replayed(self, kind: str, sender: int, step: int) -> bool:
        """True when `step` is older than the newest accepted of `sender`'s `kind`; else it is
        recorded (the same step again passes: a resend is the receiver's duplicate to handle)."""
        key = (kind, sender)
        newest = self._newest.get(key)
        if newest is not None and step < newest:
            return True
        self._newest[key] = step
        return False

    def forget(self, sender: int) -> None:
        """A restarted sender starts its steps again from its restore."""
        for key in [k for k in self._newest if k[1] == sender]:
            del self._newest[key]
