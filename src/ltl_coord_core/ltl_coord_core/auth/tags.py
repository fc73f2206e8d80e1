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

import hmac

from ltl_coord_core.auth.keyfile import TeamKey

TAG_OFFSET = 4  # [bytes] after the CDR encapsulation header
TAG_BYTES = 32  # [bytes] HMAC-SHA256
ZERO_TAG = bytes(TAG_BYTES)
_END = TAG_OFFSET + TAG_BYTES

# the reasons a message is refused (`rejected_messages` in summary.json counts them per topic)
UNSIGNED = "unsigned"  # zero tag: a publisher without the team key
BAD_TAG = "bad_tag"  # forged, altered, of another run or of another kind
MALFORMED = "malformed"  # too short to hold a tag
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
KINDS = (OBSERVATION, CONTROL, EVENT, RESTORE, RESUME, STATUS, START)


class MessageAuth:
    """Signs and checks serialized messages with the team key (none: authentication off)."""

    def __init__(self, key: TeamKey | None) -> None:
        self.enabled = key is not None
        # one HMAC per kind, keyed and fed its prefix once: a tag copies it (the key's pads are
        # not hashed again per message: 2.7 us instead of 3.7 us for a 444-byte observation)
        self._keyed = (
            {kind: hmac.new(key.key, key.run_nonce + kind.encode() + b"\x00", "sha256") for kind in KINDS}
            if key is not None
            else {}
        )

    def _tag(self, kind: str, buf: bytes) -> bytes:
        h = self._keyed[kind].copy()
        h.update(buf[:2])
        h.update(buf[_END:].rstrip(b"\x00"))
        return h.digest()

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
