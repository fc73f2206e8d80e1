"""The team key file and the message tags (`ltl_coord_core.auth`). Expected tags are computed
here from the documented formula with `hashlib` (not with the module under test)."""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import stat

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ltl_coord_core.auth.keyfile import KeyFileError, TeamKey, read_key_file, write_key_file
from ltl_coord_core.auth.rejections import Rejections
from ltl_coord_core.auth.tags import (
    BAD_TAG,
    KINDS,
    MALFORMED,
    UNSIGNED,
    MessageAuth,
    StepWindow,
)

KEY = TeamKey(bytes(range(32)), bytes(range(100, 116)))
messages = st.binary(min_size=36, max_size=400)


def _expected_tag(key: TeamKey, kind: str, buf: bytes) -> bytes:
    """HMAC-SHA256 by its definition (RFC 2104) over run_nonce | kind | 0x00 | bytes 0-1 | the bytes
    after the tag without their trailing zeros."""
    block = 64
    k = key.key.ljust(block, b"\x00")
    inner = hashlib.sha256(
        bytes(b ^ 0x36 for b in k)
        + key.run_nonce
        + kind.encode()
        + b"\x00"
        + buf[:2]
        + buf[36:].rstrip(b"\x00")
    )
    return hashlib.sha256(bytes(b ^ 0x5C for b in k) + inner.digest()).digest()


@settings(max_examples=100, deadline=None)
@given(buf=messages, kind=st.sampled_from(KINDS))
def test_sign_sets_the_documented_tag_and_check_accepts_it(buf, kind):
    auth = MessageAuth(KEY)
    signed = auth.sign(kind, buf)
    assert signed[:4] == buf[:4] and signed[36:] == buf[36:] and len(signed) == len(buf)
    assert signed[4:36] == _expected_tag(KEY, kind, buf)
    assert auth.check(kind, signed) is None


@settings(max_examples=200, deadline=None)
@given(buf=messages, data=st.data())
def test_any_changed_byte_is_a_bad_tag(buf, data):
    """Every byte but the encapsulation options (2-3) is covered."""
    auth = MessageAuth(KEY)
    signed = bytearray(auth.sign("control", buf))
    i = data.draw(st.integers(0, len(signed) - 1).filter(lambda j: j not in (2, 3)))
    signed[i] ^= data.draw(st.integers(1, 255))
    assert auth.check("control", bytes(signed)) in (BAD_TAG, UNSIGNED)


@given(buf=messages, pad=st.integers(0, 7), options=st.binary(min_size=2, max_size=2))
def test_transport_padding_and_the_encapsulation_options_keep_the_tag(buf, pad, options):
    """What Fast DDS may do to the bytes between two processes: pad the payload with zeros, set
    the options bytes."""
    auth = MessageAuth(KEY)
    signed = auth.sign("control", buf)
    received = signed[:2] + options + signed[4:] + bytes(pad)
    assert auth.check("control", received) is None


@given(buf=messages)
def test_another_run_another_kind_or_no_key_is_refused(buf):
    signed = MessageAuth(KEY).sign("event", buf)
    other_run = MessageAuth(TeamKey(KEY.key, bytes(16)))
    assert other_run.check("event", signed) == BAD_TAG
    assert MessageAuth(KEY).check("control", signed) == BAD_TAG
    unsigned = MessageAuth(None).sign("event", buf[:4] + bytes(32) + buf[36:])
    assert MessageAuth(KEY).check("event", unsigned) == UNSIGNED
    assert MessageAuth(KEY).check("event", buf[:35]) == MALFORMED
    assert MessageAuth(None).check("event", buf) is None  # off: everything passes


def test_step_window_refuses_older_steps_per_sender_and_forgets_a_restarted_one():
    w = StepWindow()
    assert not w.replayed("control", 1, 5)
    assert not w.replayed("control", 1, 5)  # the same step again: the receiver's duplicate
    assert w.replayed("control", 1, 4)
    assert not w.replayed("control", 2, 4)  # another sender
    assert not w.replayed("observation", 1, 0)  # another kind
    w.forget(1)
    assert not w.replayed("control", 1, 0)


def test_gaps_in_the_step_sequence_are_not_replays_and_the_next_message_is_accepted():
    """Realtime over a lossy link: steps 3, 4, 7 and 8 never arrive. Every message that does
    keeps its tag and is fresh; a captured older one sent again after them is still a replay."""
    auth, w = MessageAuth(KEY), StepWindow()
    signed = {
        k: auth.sign("control", bytes(4) + bytes(32) + k.to_bytes(8, "little") + b"u") for k in range(11)
    }
    for k in (0, 1, 2, 5, 6, 9, 10):
        assert auth.check("control", signed[k]) is None
        assert not w.replayed("control", 2, k), k
    assert auth.check("control", signed[6]) is None and w.replayed("control", 2, 6)
    assert w.replayed("control", 2, 7)  # a lost step arriving after a later one: too old to act on


def test_rejections_count_per_topic_and_reason():
    r = Rejections()
    assert r.add("/agent_3/control", BAD_TAG)
    assert not r.add("/agent_3/control", BAD_TAG)
    r.add("/events", UNSIGNED)
    assert r.total == 3
    assert r.summary() == {"/agent_3/control": {"bad_tag": 2}, "/events": {"unsigned": 1}}


def test_key_file_round_trip_is_owner_only_and_never_overwritten(tmp_path):
    path = tmp_path / "team.key"
    write_key_file(path, KEY)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert read_key_file(path) == KEY
    data = json.loads(path.read_text())
    assert (data["format"], data["version"]) == ("ltl-coord-team-key", 1)
    with pytest.raises(KeyFileError, match="exists"):
        write_key_file(path, TeamKey.new())
    assert read_key_file(path) == KEY
    assert "key=" not in repr(KEY) and KEY.key.hex() not in repr(KEY)


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o660])
def test_a_key_file_others_can_read_is_refused_naming_it(tmp_path, mode):
    path = tmp_path / "team.key"
    write_key_file(path, KEY)
    os.chmod(path, mode)
    with pytest.raises(KeyFileError) as exc:
        read_key_file(path)
    assert str(exc.value) == f"{path}: mode {mode:04o} lets others read the team key (chmod 600 {path})"


@pytest.mark.parametrize(
    "content, message",
    [
        ("not json", "not a team key file"),
        ('{"format": "other"}', "not a team key file"),
        ('{"format": "ltl-coord-team-key", "version": 2}', "version 2"),
        ('{"format": "ltl-coord-team-key", "version": 1, "key": "ab", "run_nonce": ""}', "'key' must be 64"),
    ],
)
def test_a_malformed_key_file_is_one_clear_error(tmp_path, content, message):
    path = tmp_path / "team.key"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT, 0o600)
    os.write(fd, content.encode())
    os.close(fd)
    with pytest.raises(KeyFileError, match=message):
        read_key_file(path)


def test_a_symlink_or_a_directory_is_not_a_key_file(tmp_path):
    target = tmp_path / "team.key"
    write_key_file(target, KEY)
    link = tmp_path / "link.key"
    link.symlink_to(target)
    with pytest.raises(KeyFileError, match="cannot open"):
        read_key_file(link)
    with pytest.raises(KeyFileError, match="not a regular file"):
        read_key_file(tmp_path)


@settings(max_examples=100, deadline=None)
@given(
    key=st.binary(min_size=1, max_size=130),
    nonce=st.binary(min_size=16, max_size=16),
    buf=messages,
    kind=st.sampled_from(KINDS),
)
def test_the_tag_is_pythons_hmac_sha256_for_any_key_length(key, nonce, buf, kind):
    """A second derivation: the standard library's HMAC over the same bytes, keys shorter and
    longer than SHA-256's 64-byte block included."""
    data = nonce + kind.encode() + b"\x00" + buf[:2] + buf[36:].rstrip(b"\x00")
    signed = MessageAuth(TeamKey(key, nonce)).sign(kind, buf)
    assert signed[4:36] == hmac.new(key, data, "sha256").digest()
