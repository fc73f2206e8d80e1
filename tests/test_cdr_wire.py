"""`ltl_coord_ros.cdr_wire` against rclpy's own serialization (the oracle): for random messages
our bytes equal `serialize_message(msg)` in every byte but the alignment padding (which Fast CDR
leaves uninitialised; ours is zero), rclpy decodes our bytes to the same message, and our decoding
of `serialize_message(msg)` gives the message's fields back."""

from __future__ import annotations

import math
import re
import string
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ltl_coord_ros import cdr_wire

rclpy_serialization = pytest.importorskip("rclpy.serialization")
msgs = pytest.importorskip("ltl_coord_msgs.msg")
from geometry_msgs.msg import Point, Vector3  # noqa: E402

serialize_message = rclpy_serialization.serialize_message
deserialize_message = rclpy_serialization.deserialize_message

u32 = st.integers(0, 2**32 - 1)
u64 = st.integers(0, 2**64 - 1)
i64 = st.integers(-(2**63), 2**63 - 1)
f64 = st.floats(allow_nan=False, width=64)
frames = st.text(alphabet=string.ascii_letters + string.digits + "_/", max_size=12)
stamps = st.tuples(st.integers(-(2**31), 2**31 - 1), st.integers(0, 999_999_999))
vec = st.tuples(f64, f64, f64)


def _padding(fmt: str) -> set[int]:
    """Byte offsets (from the encapsulation header's end) of the pad bytes of a struct format."""
    out, pos = set(), 0
    for count, code in re.findall(r"(\d*)([a-zA-Z?])", fmt):
        n = int(count) if count else 1
        if code == "x":
            out.update(range(pos, pos + n))
        pos += n if code in "xsB" else struct.calcsize("<" + code) * n
    return out


def _equal_but_padding(ours: bytes, oracle: bytes, fields) -> None:
    """Fast CDR leaves alignment padding uninitialised: every other byte must be equal. rmw_fastrtps
    may append unused bytes (its size estimate pads for the elements of empty sequences)."""
    assert len(ours) <= len(oracle) <= len(ours) + 8 * sum(k.startswith("seq_") for _, k in fields)
    oracle = oracle[: len(ours)]
    lengths = cdr_wire._lengths(fields, oracle)
    pads = _padding(cdr_wire.LAYOUTS[fields].struct(lengths).format)
    diff = [i for i in range(len(ours)) if ours[i] != oracle[i] and i - 4 not in pads]
    assert not diff, (diff, ours.hex(), oracle.hex())
    assert all(ours[4 + i] == 0 for i in pads)


def test_field_lists_are_the_generated_classes():
    kinds = {
        "boolean": "bool",
        "uint8": "u8",
        "uint8[32]": "tag",
        "uint32": "u32",
        "uint64": "u64",
        "int64": "i64",
        "double": "f64",
        "std_msgs/Header": "header",
        "geometry_msgs/Point": "vec3",
        "geometry_msgs/Vector3": "vec3",
        "string": "string",
        "sequence<string>": "seq_string",
        "sequence<uint32>": "seq_u32",
        "sequence<double>": "seq_f64",
        "sequence<geometry_msgs/Point>": "seq_vec3",
        "sequence<geometry_msgs/Vector3>": "seq_vec3",
    }
    for cls, fields in (
        (msgs.AgentState, cdr_wire.AGENT_STATE_FIELDS),
        (msgs.Observation, cdr_wire.OBSERVATION_FIELDS),
        (msgs.ControlInput, cdr_wire.CONTROL_INPUT_FIELDS),
        (msgs.AgentStatus, cdr_wire.AGENT_STATUS_FIELDS),
    ):
        generated = [(name, kinds[t]) for name, t in cls.get_fields_and_field_types().items()]
        assert generated == list(fields), cls.__name__


@settings(max_examples=200, deadline=None)
@given(stamp=stamps, frame=frames, aid=u32, step=u64, x=vec, v=vec, r=f64, turns=u32)
def test_agent_state_bytes_and_fields(stamp, frame, aid, step, x, v, r, turns):
    m = msgs.AgentState(agent_id=aid, step=step, radius=r, turns_completed=turns)
    m.header.stamp.sec, m.header.stamp.nanosec = stamp
    m.header.frame_id = frame
    m.position.x, m.position.y, m.position.z = x
    m.velocity.x, m.velocity.y, m.velocity.z = v
    oracle = serialize_message(m)
    ours = cdr_wire.encode_agent_state(stamp[0], stamp[1], frame.encode(), aid, step, x, v, r, turns)
    _equal_but_padding(ours, oracle, cdr_wire.AGENT_STATE_FIELDS)
    assert deserialize_message(ours, msgs.AgentState) == m
    d = cdr_wire.decode_agent_state(oracle)
    assert d == ((stamp, frame), aid, step, x, v, r, turns)
    assert (d.header.stamp.sec, d.position.z, d.velocity.x) == (stamp[0], x[2], v[0])
    _equal_but_padding(cdr_wire.agent_state_bytes(m), oracle, cdr_wire.AGENT_STATE_FIELDS)


@settings(max_examples=200, deadline=None)
@given(
    stamp=stamps,
    frame=frames,
    aid=u32,
    step=u64,
    x=vec,
    v=vec,
    r=f64,
    rad=f64,
    turns=u32,
    rows=st.lists(st.tuples(u32, vec, vec, f64, f64), max_size=9),
)
def test_observation_bytes_and_fields(stamp, frame, aid, step, x, v, r, rad, turns, rows):
    m = msgs.Observation(agent_id=aid, step=step, radius=r, sensing_radius=rad, turns_completed=turns)
    m.header.stamp.sec, m.header.stamp.nanosec = stamp
    m.header.frame_id = frame
    m.position.x, m.position.y, m.position.z = x
    m.velocity.x, m.velocity.y, m.velocity.z = v
    m.neighbor_ids = [row[0] for row in rows]
    m.neighbor_positions = [Point(x=row[1][0], y=row[1][1], z=row[1][2]) for row in rows]
    m.neighbor_velocities = [Vector3(x=row[2][0], y=row[2][1], z=row[2][2]) for row in rows]
    m.neighbor_radii = [row[3] for row in rows]
    m.neighbor_sensing_radii = [row[4] for row in rows]
    oracle = serialize_message(m)
    flat = [c for row in rows for c in row[1]]
    vflat = [c for row in rows for c in row[2]]
    ours = cdr_wire.encode_observation(
        stamp[0],
        stamp[1],
        frame.encode(),
        aid,
        step,
        x,
        v,
        r,
        rad,
        turns,
        [row[0] for row in rows],
        flat,
        vflat,
        [row[3] for row in rows],
        [row[4] for row in rows],
    )
    _equal_but_padding(ours, oracle, cdr_wire.OBSERVATION_FIELDS)
    assert deserialize_message(ours, msgs.Observation) == m
    d = cdr_wire.decode_observation(oracle)
    assert d == (
        bytes(32),
        (stamp, frame),
        aid,
        step,
        x,
        v,
        r,
        rad,
        turns,
        tuple(row[0] for row in rows),
        tuple(row[1] for row in rows),
        tuple(row[2] for row in rows),
        tuple(row[3] for row in rows),
        tuple(row[4] for row in rows),
        tuple(flat),
        tuple(vflat),
    )
    assert (d.header.stamp.nanosec, d.position.z, d.velocity.x) == (stamp[1], x[2], v[0])
    assert [(q.x, q.y, q.z) for q in d.neighbor_velocities] == [row[2] for row in rows]
    runs = cdr_wire.decode_observation_runs(oracle)
    assert runs is not None
    assert runs[:8] == (*stamp, aid, step, r, rad, turns, tuple(row[0] for row in rows))
    k = len(rows)
    for at, values in (
        (runs.state_at, (*x, *v)),
        (runs.positions_at, flat),
        (runs.velocities_at, vflat),
        (runs.radii_at, [row[3] for row in rows]),
        (runs.sensing_radii_at, [row[4] for row in rows]),
    ):
        assert struct.unpack_from(f"<{len(values)}d", oracle, at) == tuple(values), (at, k)
    _equal_but_padding(cdr_wire.observation_bytes(m), oracle, cdr_wire.OBSERVATION_FIELDS)


@settings(max_examples=200, deadline=None)
@given(
    frame=frames,
    ids=st.lists(u32, max_size=5),
    positions=st.lists(vec, max_size=5),
    velocities=st.lists(vec, max_size=5),
    radii=st.lists(f64, max_size=5),
    sensing=st.lists(f64, max_size=5),
)
def test_observation_sequences_of_any_lengths_decode(frame, ids, positions, velocities, radii, sensing):
    """Sequences of different lengths (not what the simulator sends; a foreign or broken
    publisher may) decode as rclpy serialized them, through the field-by-field layout."""
    m = msgs.Observation(agent_id=3, step=7, neighbor_ids=ids, neighbor_radii=radii)
    m.header.frame_id = frame
    m.neighbor_positions = [Point(x=q[0], y=q[1], z=q[2]) for q in positions]
    m.neighbor_velocities = [Vector3(x=q[0], y=q[1], z=q[2]) for q in velocities]
    m.neighbor_sensing_radii = sensing
    raw = serialize_message(m)
    d = cdr_wire.decode_observation(raw)
    assert (d.header.frame_id, d.agent_id, d.step) == (frame, 3, 7)
    assert d.neighbor_ids == tuple(ids)
    assert d.neighbor_positions == tuple(positions) and d.neighbor_velocities == tuple(velocities)
    assert d.positions_flat == tuple(c for q in positions for c in q)
    assert d.velocities_flat == tuple(c for q in velocities for c in q)
    assert (d.neighbor_radii, d.neighbor_sensing_radii) == (tuple(radii), tuple(sensing))
    usual = len({len(ids), len(positions), len(velocities), len(radii), len(sensing)}) == 1
    assert (cdr_wire.decode_observation_runs(raw) is not None) == usual


def test_observation_arrays_must_be_parallel():
    with pytest.raises(ValueError, match="2 ids"):
        cdr_wire.encode_observation(
            0,
            0,
            b"world",
            1,
            0,
            (0.0,) * 3,
            (0.0,) * 3,
            1.0,
            4.0,
            0,
            [2, 3],
            [0.0] * 6,
            [0.0] * 3,
            [1.0] * 2,
            [4.0] * 2,
        )


@settings(max_examples=200, deadline=None)
@given(
    stamp=stamps,
    frame=frames,
    aid=u32,
    step=u64,
    f=vec,
    mode=st.integers(0, 255),
    turn=i64,
    a=f64,
    kappa=u32,
    s=u32,
    gd=f64,
    a_next=f64,
    hold=u64,
    saturated=st.booleans(),
    fs=st.tuples(vec, f64, f64, f64),
    brake=st.booleans(),
    sent=u64,
)
def test_control_input_bytes_and_fields(
    stamp, frame, aid, step, f, mode, turn, a, kappa, s, gd, a_next, hold, saturated, fs, brake, sent
):
    m = msgs.ControlInput(
        agent_id=aid,
        step=step,
        mode=mode,
        event_turn=turn,
        a_hat=a,
        kappa=kappa,
        plan_index=s,
        goal_distance=gd,
        a_hat_next=a_next,
        hold_ns=hold,
        hold_saturated=saturated,
        failsafe_kv=fs[1],
        failsafe_kp=fs[2],
        failsafe_stop_distance=fs[3],
        brake=brake,
        commands_sent=sent,
    )
    m.header.stamp.sec, m.header.stamp.nanosec = stamp
    m.header.frame_id = frame
    m.force.x, m.force.y, m.force.z = f
    m.failsafe_gravity.x, m.failsafe_gravity.y, m.failsafe_gravity.z = fs[0]
    oracle = serialize_message(m)
    ours = cdr_wire.encode_control_input(
        stamp[0],
        stamp[1],
        frame.encode(),
        aid,
        step,
        f,
        mode,
        turn,
        a,
        kappa,
        s,
        gd,
        a_next,
        hold,
        saturated,
        *fs,
        brake,
        sent,
    )
    _equal_but_padding(ours, oracle, cdr_wire.CONTROL_INPUT_FIELDS)
    assert deserialize_message(ours, msgs.ControlInput) == m
    assert cdr_wire.decode_control_input(oracle) == (
        bytes(32),
        (stamp, frame),
        aid,
        step,
        f,
        mode,
        turn,
        a,
        kappa,
        s,
        gd,
        a_next,
        hold,
        saturated,
        fs[0],
        *fs[1:],
        brake,
        sent,
    )
    assert cdr_wire.decode_control_input_flat(oracle) == (
        bytes(32),
        *stamp,
        len(frame.encode()) + 1,
        frame.encode() + b"\x00",
        aid,
        step,
        *f,
        mode,
        turn,
        a,
        kappa,
        s,
        gd,
        a_next,
        hold,
        saturated,
        *fs[0],
        *fs[1:],
        brake,
        sent,
    )
    _equal_but_padding(cdr_wire.control_input_bytes(m), oracle, cdr_wire.CONTROL_INPUT_FIELDS)


# what a ROS string can hold: UTF-8 (no lone surrogates), ending at its NUL
texts = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=12)


@settings(max_examples=200, deadline=None)
@given(
    stamp=stamps,
    frame=frames,
    ints=st.lists(u32, min_size=11, max_size=11),
    step=u64,
    mode=st.integers(0, 255),
    goal=texts,
    position=vec,
    floats=st.lists(f64, min_size=5, max_size=5),
    reason=texts,
    rejected=st.lists(st.tuples(texts, texts, u32), max_size=4),
    extra_counts=st.lists(u32, max_size=2),
)
def test_agent_status_fields(
    stamp, frame, ints, step, mode, goal, position, floats, reason, rejected, extra_counts
):
    """Decoded from rclpy's serialization (the simulator's reading of every status), strings and
    string sequences included; the count sequence may be longer than the string ones."""
    m = msgs.AgentStatus(
        agent_id=ints[0],
        step=step,
        priority=ints[1],
        kappa=ints[2],
        plan_index=ints[3],
        turns_applied=ints[4],
        mode=mode,
        goal_point=goal,
        goal_distance=floats[0],
        a_hat=floats[1],
        min_beta_col=floats[2],
        min_beta_con=floats[3],
        dropped_messages=ints[5],
        event_conflicts=ints[6],
        conflict_turn=ints[7],
        conflict_agent=ints[8],
        conflict_time=floats[4],
        conflict_reason=reason,
        rejected_topics=[t for t, _, _ in rejected],
        rejected_reasons=[r for _, r, _ in rejected],
        rejected_counts=[n for _, _, n in rejected] + extra_counts,
    )
    m.tag = list(range(ints[9] % 200, ints[9] % 200 + 32))
    m.header.stamp.sec, m.header.stamp.nanosec = stamp
    m.header.frame_id = frame
    m.goal_position.x, m.goal_position.y, m.goal_position.z = position
    d = cdr_wire.decode_agent_status(serialize_message(m))
    assert d == (
        bytes(m.tag),
        (stamp, frame),
        ints[0],
        step,
        *ints[1:5],
        mode,
        goal,
        position,
        *floats[:4],
        *ints[5:9],
        floats[4],
        reason,
        tuple(t for t, _, _ in rejected),
        tuple(r for _, r, _ in rejected),
        tuple(n for _, _, n in rejected) + tuple(extra_counts),
    )
    assert d._fields == tuple(name for name, _ in cdr_wire.AGENT_STATUS_FIELDS)


@pytest.mark.parametrize("cut", [0, 10, 40, 80, 120, 150])
def test_a_truncated_status_or_one_with_too_many_strings_is_a_wire_error(cut):
    m = msgs.AgentStatus(goal_point="c1", rejected_topics=["/events"], rejected_reasons=["bad_tag"])
    b = serialize_message(m)
    with pytest.raises(cdr_wire.WireError):
        cdr_wire.decode_agent_status(b[: min(cut, len(b) - 8)])
    count_at = b.index(struct.pack("<I", 1) + struct.pack("<I", len("/events") + 1))
    forged = b[:count_at] + struct.pack("<I", 2**31) + b[count_at + 4 :]
    with pytest.raises(cdr_wire.WireError):
        cdr_wire.decode_agent_status(forged)


def test_non_finite_values_survive():
    nan, inf = float("nan"), float("inf")
    b = cdr_wire.encode_agent_state(0, 0, b"world", 1, 2, (nan, inf, -inf), (0.0, 0.0, 0.0), 1.0, 0)
    m = msgs.AgentState()
    m.header.frame_id = "world"
    m.agent_id, m.step, m.radius = 1, 2, 1.0
    m.position.x, m.position.y, m.position.z = nan, inf, -inf
    _equal_but_padding(b, serialize_message(m), cdr_wire.AGENT_STATE_FIELDS)
    d = cdr_wire.decode_agent_state(b)
    assert math.isnan(d.position[0]) and d.position[1:] == (inf, -inf)


@pytest.mark.parametrize("cut", [0, 3, 10, 20, 40, 100, 150])
def test_truncated_or_foreign_bytes_are_a_wire_error(cut):
    m = msgs.Observation(
        agent_id=1,
        step=5,
        neighbor_ids=[2, 3],
        neighbor_positions=[Point(), Point()],
        neighbor_velocities=[Vector3(), Vector3()],
        neighbor_radii=[1.0, 1.0],
        neighbor_sensing_radii=[4.0, 4.0],
    )
    b = serialize_message(m)
    assert len(b) > 150
    with pytest.raises(cdr_wire.WireError):
        cdr_wire.decode_observation(b[:cut])
    assert cdr_wire.decode_observation_runs(b[:cut]) is None
    with pytest.raises(cdr_wire.WireError):
        cdr_wire.decode_control_input(b"\x01\x00\x00\x00" + bytes(60))  # big-endian header
    with pytest.raises(cdr_wire.WireError):
        cdr_wire.decode_control_input_flat(b"\x01\x00\x00\x00" + bytes(60))


@settings(max_examples=50, deadline=None)
@given(
    tag=st.binary(min_size=32, max_size=32), frame=frames, services=st.lists(st.text(max_size=5), max_size=3)
)
def test_the_tag_is_bytes_4_to_36_of_every_protected_message(tag, frame, services):
    """What `ltl_coord_core.auth.tags` relies on, checked against rclpy's own serialization."""
    for cls in (
        msgs.Observation,
        msgs.ControlInput,
        msgs.GoalReached,
        msgs.Restore,
        msgs.ResumeRequest,
        msgs.AgentStatus,
    ):
        m = cls()
        m.tag = list(tag)
        m.header.frame_id = frame
        if cls is msgs.GoalReached:
            m.services = services
        assert serialize_message(m)[4:36] == tag, cls.__name__
