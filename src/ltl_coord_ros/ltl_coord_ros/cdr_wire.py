"""Serialized (CDR) form of the per-step messages Observation and ControlInput, and of AgentState
(observer rate).

The simulator publishes N messages and takes N per control step, every agent takes 1 and
publishes 1; rclpy's conversion between message objects and their serialized form (building a
Python object for every nested Header, Time, Point, Vector3) is about half of a lockstep step's CPU
(`ltl-coord bench messaging --raw` measures both). These functions encode/decode the same bytes
with one `struct` call per message, so the nodes publish `bytes` (rclpy's `publish` accepts a
serialized message) and subscribe with `raw=True`. Decoded messages are NamedTuples with the
message's field names and nesting (`m.header.stamp.sec`, `m.position.x`), so node code reads them
as it reads message objects; `*_bytes(m)` serialize a filled message object. On the per-step path
the nodes read less: `decode_control_input_flat` (the values in wire order, one unpack) and
`decode_observation_runs` (an observation's scalars and ids, and where its float64 runs are, for
arrays built on the received bytes). The wire format is
unchanged — any ROS tool
(`ltl-coord topic echo`, bag recording, a C++ node) sees ordinary messages.

Format: the ROS 2 / Fast DDS default, plain CDR (XCDR1) little endian: a 4-byte encapsulation
header ``00 01 00 00`` then the fields in .msg order, each primitive aligned to its size (at most
8) relative to the first byte after the header; a string is a uint32 length (NUL included), the
bytes and a NUL; a sequence is a uint32 count and its elements. (rmw_fastrtps sizes a serialized
message by an estimate that also pads for the elements of an empty sequence, so its buffers may
end with a few unused bytes; readers ignore them, and these encoders write the exact length.)
`tests/test_cdr_wire.py` checks
every function byte for byte against `rclpy.serialization` for random messages, and that the field
lists below are the generated classes' (a .msg change fails that test until this module follows).

No rclpy import: the layouts are data, the codecs are `struct`.
"""

from __future__ import annotations

import os
import struct
from typing import NamedTuple

from ltl_coord_core.auth.tags import TAG_BYTES, ZERO_TAG

ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR_LE, options 0
# The nodes use these codecs unless LTL_COORD_MESSAGES=objects (rclpy message objects, for
# comparing the two in `ltl-coord bench distributed`); both put the same bytes on the wire.
SERIALIZED_IO = os.environ.get("LTL_COORD_MESSAGES", "serialized") != "objects"
_BASE = len(ENCAPSULATION)

# (field name, kind) in .msg order; `tag` = uint8[32] (the HMAC tag, `ltl_coord_core.auth.tags`:
# first, so at byte 4 whatever follows), `header` = std_msgs/Header (int32 sec, uint32 nanosec, string),
# `vec3` = geometry_msgs/Point or Vector3 (3 float64), `seq_*` = unbounded sequences
AGENT_STATE_FIELDS = (
    ("header", "header"),
    ("agent_id", "u32"),
    ("step", "u64"),
    ("position", "vec3"),
    ("velocity", "vec3"),
    ("radius", "f64"),
    ("turns_completed", "u32"),
)
OBSERVATION_FIELDS = (
    ("tag", "tag"),
    ("header", "header"),
    ("agent_id", "u32"),
    ("step", "u64"),
    ("position", "vec3"),
    ("velocity", "vec3"),
    ("radius", "f64"),
    ("sensing_radius", "f64"),
    ("turns_completed", "u32"),
    ("neighbor_ids", "seq_u32"),
    ("neighbor_positions", "seq_vec3"),
    ("neighbor_velocities", "seq_vec3"),
    ("neighbor_radii", "seq_f64"),
    ("neighbor_sensing_radii", "seq_f64"),
)
AGENT_STATUS_FIELDS = (
    ("tag", "tag"),
    ("header", "header"),
    ("agent_id", "u32"),
    ("step", "u64"),
    ("priority", "u32"),
    ("kappa", "u32"),
    ("plan_index", "u32"),
    ("turns_applied", "u32"),
    ("mode", "u8"),
    ("goal_point", "string"),
    ("goal_position", "vec3"),
    ("goal_distance", "f64"),
    ("a_hat", "f64"),
    ("min_beta_col", "f64"),
    ("min_beta_con", "f64"),
    ("dropped_messages", "u32"),
    ("event_conflicts", "u32"),
    ("conflict_turn", "u32"),
    ("conflict_agent", "u32"),
    ("conflict_time", "f64"),
    ("conflict_reason", "string"),
    ("rejected_topics", "seq_string"),
    ("rejected_reasons", "seq_string"),
    ("rejected_counts", "seq_u32"),
)
CONTROL_INPUT_FIELDS = (
    ("tag", "tag"),
    ("header", "header"),
    ("agent_id", "u32"),
    ("step", "u64"),
    ("force", "vec3"),
    ("mode", "u8"),
    ("event_turn", "i64"),
    ("a_hat", "f64"),
    ("kappa", "u32"),
    ("plan_index", "u32"),
    ("goal_distance", "f64"),
    ("a_hat_next", "f64"),
    ("hold_ns", "u64"),
    ("hold_saturated", "bool"),
    ("failsafe_gravity", "vec3"),
    ("failsafe_kv", "f64"),
    ("failsafe_kp", "f64"),
    ("failsafe_stop_distance", "f64"),
    ("brake", "bool"),
    ("commands_sent", "u64"),
)

_PRIMITIVE = {
    "bool": ("?", 1),
    "u8": ("B", 1),
    "u32": ("I", 4),
    "i32": ("i", 4),
    "u64": ("Q", 8),
    "i64": ("q", 8),
    "f64": ("d", 8),
}


class WireError(ValueError):
    """A serialized message that does not have the expected layout (truncated, wrong header)."""


class Layout(NamedTuple):
    """One message layout: its struct and where things are [bytes from the buffer's start,
    encapsulation header included]."""

    struct: struct.Struct  # unpacks from byte `_BASE` on
    counts: tuple[int, ...]  # where each entry of the layout's lengths is written, in order
    starts: tuple[int, ...]  # each field's data (a sequence's first element), in field order


def _layout(fields: tuple[tuple[str, str], ...], lengths: tuple[int, ...]) -> Layout:
    """The layout of a message whose strings/sequences have `lengths` (in field order; string
    lengths count the NUL; a string sequence has its count, then each string's length): its
    struct format with explicit pad bytes for CDR alignment, where each of those lengths is
    written (`counts`, one per entry of `lengths`) and where each field's data starts."""
    fmt = ["<"]
    counts: list[int] = []
    starts: list[int] = []
    pos = 0  # offset from the first byte after the encapsulation header
    it = iter(lengths)

    def align(size: int) -> None:
        nonlocal pos
        pad = -pos % size
        if pad:
            fmt.append(f"{pad}x")
            pos += pad

    def put(code: str, size: int, count: int = 1) -> None:
        nonlocal pos
        align(size)
        fmt.append(f"{count}{code}" if count != 1 else code)
        pos += size * count

    for _, kind in fields:
        if kind == "tag":
            starts.append(pos)
            fmt.append(f"{TAG_BYTES}s")
            pos += TAG_BYTES
        elif kind == "header":
            align(4)
            starts.append(pos)
            put("i", 4)
            put("I", 4)
            counts.append(pos)
            put("I", 4)
            n = next(it)
            fmt.append(f"{n}s")  # frame_id bytes + NUL (alignment 1)
            pos += n
        elif kind == "vec3":
            align(8)
            starts.append(pos)
            put("d", 8, 3)
        elif kind == "string":
            align(4)
            counts.append(pos)
            put("I", 4)
            starts.append(pos)
            n = next(it)
            fmt.append(f"{n}s")  # bytes + NUL (alignment 1)
            pos += n
        elif kind == "seq_string":
            align(4)
            counts.append(pos)
            put("I", 4)
            starts.append(pos)
            for _ in range(next(it)):  # each element: its length (in `lengths` too), bytes + NUL
                align(4)
                counts.append(pos)
                put("I", 4)
                n = next(it)
                fmt.append(f"{n}s")
                pos += n
        elif kind.startswith("seq_"):
            n = next(it)
            align(4)
            counts.append(pos)
            put("I", 4)
            elem = kind[4:]
            code, size = ("d", 8) if elem == "vec3" else _PRIMITIVE[elem]
            if n:
                align(size)
                starts.append(pos)
                put(code, size, 3 * n if elem == "vec3" else n)
            else:
                starts.append(pos)
        else:
            code, size = _PRIMITIVE[kind]
            align(size)
            starts.append(pos)
            put(code, size)
    return Layout(
        struct.Struct("".join(fmt)), tuple(_BASE + at for at in counts), tuple(_BASE + at for at in starts)
    )


class _Layouts:
    """The layouts of one message type by their string/sequence lengths, built once each (a run
    sees a few per type; keyed by the lengths alone, so a lookup hashes a few ints)."""

    def __init__(self, fields: tuple[tuple[str, str], ...]) -> None:
        self.fields = fields
        self._by_lengths: dict[tuple[int, ...], Layout] = {}

    def get(self, lengths: tuple[int, ...]) -> Layout:
        hit = self._by_lengths.get(lengths)
        if hit is None:
            if len(self._by_lengths) >= 512:  # lengths from a stream of odd messages: stay bounded
                self._by_lengths.clear()
            hit = self._by_lengths[lengths] = _layout(self.fields, lengths)
        return hit

    def struct(self, lengths: tuple[int, ...]) -> struct.Struct:
        return self.get(lengths).struct


def _lengths(fields: tuple[tuple[str, str], ...], buf: bytes) -> tuple[int, ...]:
    """The string/sequence lengths of a serialized message (read at their aligned offsets; a string
    sequence gives its count, then each string's length)."""
    if len(buf) < _BASE + 12 or buf[:2] != ENCAPSULATION[:2]:
        raise WireError(f"not a little-endian CDR message ({len(buf)} bytes, header {buf[:4].hex()})")
    out = []
    pos = 0
    try:
        for _, kind in fields:
            if kind == "tag":
                pos += TAG_BYTES
            elif kind == "header":
                n = struct.unpack_from("<I", buf, _BASE + pos + 8)[0]
                out.append(n)
                pos += 12 + n
            elif kind == "vec3":
                pos += -pos % 8 + 24
            elif kind in ("string", "seq_string"):
                pos += -pos % 4
                n = struct.unpack_from("<I", buf, _BASE + pos)[0]
                out.append(n)
                pos += 4
                if kind == "string":
                    pos += n
                    continue
                if n > len(buf):  # more strings than bytes: not a message
                    raise WireError(f"truncated message ({len(buf)} bytes, {n} strings)")
                for _ in range(n):
                    pos += -pos % 4
                    length = struct.unpack_from("<I", buf, _BASE + pos)[0]
                    out.append(length)
                    pos += 4 + length
            elif kind.startswith("seq_"):
                pos += -pos % 4
                n = struct.unpack_from("<I", buf, _BASE + pos)[0]
                out.append(n)
                pos += 4
                elem = kind[4:]
                size = 8 if elem == "vec3" else _PRIMITIVE[elem][1]
                if n:
                    pos += -pos % size + n * (24 if elem == "vec3" else size)
            else:
                size = _PRIMITIVE[kind][1]
                pos += -pos % size + size
    except struct.error as exc:
        raise WireError(f"truncated message ({len(buf)} bytes)") from exc
    if pos + _BASE > len(buf):
        raise WireError(f"truncated message ({len(buf)} bytes, layout needs {pos + _BASE})")
    return tuple(out)


def _unpack(layouts: _Layouts, buf: bytes) -> tuple:
    """Fields of a message whose only variable-length part is its header's frame_id."""
    if len(buf) < _BASE + 12 or buf[:2] != ENCAPSULATION[:2]:
        raise WireError(f"not a little-endian CDR message ({len(buf)} bytes, header {buf[:4].hex()})")
    tag = TAG_BYTES if layouts.fields[0][1] == "tag" else 0
    if len(buf) < _BASE + tag + 12:
        raise WireError(f"truncated message ({len(buf)} bytes)")
    s = layouts.struct((_FRAME_LEN.unpack_from(buf, _BASE + tag + 8)[0],))
    if s.size + _BASE > len(buf):
        raise WireError(f"truncated message ({len(buf)} bytes, layout needs {s.size + _BASE})")
    return s.unpack_from(buf, _BASE)


_FRAME_LEN = struct.Struct("<I")
_AGENT_STATE = _Layouts(AGENT_STATE_FIELDS)
_OBSERVATION = _Layouts(OBSERVATION_FIELDS)
_CONTROL_INPUT = _Layouts(CONTROL_INPUT_FIELDS)
_AGENT_STATUS = _Layouts(AGENT_STATUS_FIELDS)
LAYOUTS = {x.fields: x for x in (_AGENT_STATE, _OBSERVATION, _CONTROL_INPUT, _AGENT_STATUS)}  # by field list


def _frame(raw: bytes) -> str:
    return raw[:-1].decode("utf-8", errors="replace") if raw else ""


# -- decoded values: the message's field names, nested as in the message --------------------


class Stamp(NamedTuple):
    sec: int  # [s]
    nanosec: int  # [ns]


class HeaderWire(NamedTuple):
    stamp: Stamp
    frame_id: str


class Vec3(NamedTuple):
    """geometry_msgs/Point or Vector3."""

    x: float
    y: float
    z: float


class AgentStateWire(NamedTuple):
    header: HeaderWire
    agent_id: int
    step: int
    position: Vec3  # [m]
    velocity: Vec3  # [m/s]
    radius: float  # [m]
    turns_completed: int


class ObservationWire(NamedTuple):
    tag: bytes
    header: HeaderWire
    agent_id: int
    step: int
    position: Vec3  # [m]
    velocity: Vec3  # [m/s]
    radius: float  # [m]
    sensing_radius: float  # [m]
    turns_completed: int
    neighbor_ids: tuple[int, ...]
    neighbor_positions: tuple[Vec3, ...]  # [m]
    neighbor_velocities: tuple[Vec3, ...]  # [m/s]
    neighbor_radii: tuple[float, ...]  # [m]
    neighbor_sensing_radii: tuple[float, ...]  # [m]
    positions_flat: tuple[float, ...]  # x0, y0, z0, x1, ... [m] (not a message field)
    velocities_flat: tuple[float, ...]  # vx0, vy0, vz0, vx1, ... [m/s] (not a message field)


class ControlInputFlat(NamedTuple):
    """A ControlInput's values in wire order (one `struct` unpack, no nested tuples): what the
    simulator reads from each command."""

    tag: bytes
    sec: int  # [s]
    nanosec: int  # [ns]
    frame_length: int  # [bytes] NUL included
    frame_id: bytes  # with its NUL
    agent_id: int
    step: int
    force_x: float  # [N]
    force_y: float  # [N]
    force_z: float  # [N]
    mode: int
    event_turn: int
    a_hat: float
    kappa: int
    plan_index: int
    goal_distance: float  # [m]
    a_hat_next: float
    hold_ns: int  # [ns]
    hold_saturated: bool
    failsafe_gravity_x: float  # [N]
    failsafe_gravity_y: float  # [N]
    failsafe_gravity_z: float  # [N]
    failsafe_kv: float  # [N*s/m]
    failsafe_kp: float  # [N/m]
    failsafe_stop_distance: float  # [m]
    brake: bool
    commands_sent: int


class ControlInputWire(NamedTuple):
    tag: bytes
    header: HeaderWire
    agent_id: int
    step: int
    force: Vec3  # [N]
    mode: int
    event_turn: int
    a_hat: float
    kappa: int
    plan_index: int
    goal_distance: float  # [m]
    a_hat_next: float
    hold_ns: int  # [ns]
    hold_saturated: bool
    failsafe_gravity: Vec3  # [N]
    failsafe_kv: float  # [N*s/m]
    failsafe_kp: float  # [N/m]
    failsafe_stop_distance: float  # [m]
    brake: bool
    commands_sent: int


def _header(v: tuple) -> HeaderWire:
    return HeaderWire(Stamp(v[0], v[1]), _frame(v[3]))


# -- AgentState ------------------------------------------------------------------------------


def encode_agent_state(
    sec: int,
    nanosec: int,
    frame_id: bytes,
    agent_id: int,
    step: int,
    position,
    velocity,
    radius: float,
    turns_completed: int,
) -> bytes:
    """Serialized AgentState; `frame_id` as bytes without the NUL; position/velocity 3 floats."""
    frame = frame_id + b"\x00"
    s = _AGENT_STATE.struct((len(frame),))
    return ENCAPSULATION + s.pack(
        sec, nanosec, len(frame), frame, agent_id, step, *position, *velocity, radius, turns_completed
    )


def agent_state_bytes(m) -> bytes:
    """A filled AgentState message object, serialized."""
    st, p, v = m.header.stamp, m.position, m.velocity
    return encode_agent_state(
        st.sec,
        st.nanosec,
        m.header.frame_id.encode(),
        m.agent_id,
        m.step,
        (p.x, p.y, p.z),
        (v.x, v.y, v.z),
        m.radius,
        m.turns_completed,
    )


def decode_agent_state(buf: bytes) -> AgentStateWire:
    v = _unpack(_AGENT_STATE, buf)
    return AgentStateWire(_header(v), v[4], v[5], Vec3(*v[6:9]), Vec3(*v[9:12]), v[12], v[13])


# -- Observation -----------------------------------------------------------------------------


def encode_observation(
    sec: int,
    nanosec: int,
    frame_id: bytes,
    agent_id: int,
    step: int,
    position,
    velocity,
    radius: float,
    sensing_radius: float,
    turns_completed: int,
    neighbor_ids,
    positions_flat,
    velocities_flat,
    radii,
    sensing_radii,
) -> bytes:
    """Serialized Observation; `frame_id` as bytes without the NUL; position/velocity 3 floats;
    `positions_flat`/`velocities_flat` = the neighbours' x, y, z one after another."""
    frame = frame_id + b"\x00"
    k = len(neighbor_ids)
    if (
        len(positions_flat) != 3 * k
        or len(velocities_flat) != 3 * k
        or len(radii) != k
        or len(sensing_radii) != k
    ):
        raise ValueError(
            f"Observation: {k} ids but {len(positions_flat)} position and {len(velocities_flat)} "
            f"velocity coordinates, {len(radii)} radii, {len(sensing_radii)} sensing radii"
        )
    s = _OBSERVATION.struct((len(frame), k, k, k, k, k))
    return ENCAPSULATION + s.pack(
        ZERO_TAG,
        sec,
        nanosec,
        len(frame),
        frame,
        agent_id,
        step,
        *position,
        *velocity,
        radius,
        sensing_radius,
        turns_completed,
        k,
        *neighbor_ids,
        k,
        *positions_flat,
        k,
        *velocities_flat,
        k,
        *radii,
        k,
        *sensing_radii,
    )


def observation_bytes(m) -> bytes:
    """A filled Observation message object, serialized."""
    st, p, v = m.header.stamp, m.position, m.velocity
    return encode_observation(
        st.sec,
        st.nanosec,
        m.header.frame_id.encode(),
        m.agent_id,
        m.step,
        (p.x, p.y, p.z),
        (v.x, v.y, v.z),
        m.radius,
        m.sensing_radius,
        m.turns_completed,
        m.neighbor_ids,
        [c for q in m.neighbor_positions for c in (q.x, q.y, q.z)],
        [c for q in m.neighbor_velocities for c in (q.x, q.y, q.z)],
        m.neighbor_radii,
        m.neighbor_sensing_radii,
    )


def _usual_observation(buf: bytes) -> tuple[Layout, int, int] | None:
    """The layout, frame length and id count of a serialized Observation whose five neighbour
    sequences are as long as its ids (the simulator's), recognised from the cached layout of its
    frame and id count; None for any other, and for any length the buffer cannot hold (no layout
    is built for it)."""
    size = len(buf)
    if size < _BASE + TAG_BYTES + 12 or buf[:2] != ENCAPSULATION[:2]:
        return None
    frame = _FRAME_LEN.unpack_from(buf, _BASE + TAG_BYTES + 8)[0]
    first = _OBSERVATION.get((frame, 0, 0, 0, 0, 0)).counts[1] if frame < size else size
    k = _FRAME_LEN.unpack_from(buf, first)[0] if first + 4 <= size else size
    if k >= size:
        return None
    layout = _OBSERVATION.get((frame, k, k, k, k, k))
    if layout.struct.size + _BASE > size or any(
        _FRAME_LEN.unpack_from(buf, at)[0] != k for at in layout.counts[2:]
    ):
        return None
    return layout, frame, k


def decode_observation(buf: bytes) -> ObservationWire:
    usual = _usual_observation(buf)
    if usual is None:
        lengths = _lengths(OBSERVATION_FIELDS, buf)
        s = _OBSERVATION.struct(lengths)
        n_ids, n_pos, n_vel, n_r, n_d = lengths[1:]
    else:
        s = usual[0].struct
        n_ids = n_pos = n_vel = n_r = n_d = usual[2]
    v = s.unpack_from(buf, _BASE)
    # tag, sec, nanosec, frame length, frame, agent_id, step, position (3), velocity (3), radius,
    # sensing_radius, turns_completed, then each sequence's count and elements
    i = 16
    ids = v[i + 1 : i + 1 + n_ids]
    i += 1 + n_ids
    flat = v[i + 1 : i + 1 + 3 * n_pos]
    i += 1 + 3 * n_pos
    vflat = v[i + 1 : i + 1 + 3 * n_vel]
    i += 1 + 3 * n_vel
    radii = v[i + 1 : i + 1 + n_r]
    i += 1 + n_r
    d_con = v[i + 1 : i + 1 + n_d]
    return ObservationWire(
        v[0],
        _header(v[1:]),
        v[5],
        v[6],
        Vec3(*v[7:10]),
        Vec3(*v[10:13]),
        v[13],
        v[14],
        v[15],
        ids,
        tuple(Vec3(*flat[j : j + 3]) for j in range(0, len(flat), 3)),
        tuple(Vec3(*vflat[j : j + 3]) for j in range(0, len(vflat), 3)),
        radii,
        d_con,
        flat,
        vflat,
    )


class ObservationRuns(NamedTuple):
    """A serialized Observation of the usual layout (`decode_observation_runs`): its scalar
    fields, its ids, and where its float64 runs are in the buffer, for arrays built on the bytes
    themselves (`numpy.frombuffer`) instead of one Python float per coordinate."""

    sec: int  # [s]
    nanosec: int  # [ns]
    agent_id: int
    step: int
    radius: float  # [m]
    sensing_radius: float  # [m]
    turns_completed: int
    neighbor_ids: tuple[int, ...]
    state_at: int  # [bytes] position x, y, z [m] then velocity x, y, z [m/s]: 6 float64
    positions_at: int  # [bytes] the neighbours' x0, y0, z0, x1, ... [m]: 3 k float64
    velocities_at: int  # [bytes] their vx0, vy0, vz0, vx1, ... [m/s]: 3 k float64
    radii_at: int  # [bytes] their radii [m]: k float64
    sensing_radii_at: int  # [bytes] their sensing radii [m]: k float64


_OBSERVATION_HEAD = _Layouts(OBSERVATION_FIELDS[:9])  # tag ... turns_completed


def decode_observation_runs(buf: bytes) -> ObservationRuns | None:
    """The scalars, ids and float64 runs of an Observation whose neighbour sequences are all as
    long as its ids; None for any other (decode it with `decode_observation`)."""
    usual = _usual_observation(buf)
    if usual is None:
        return None
    layout, frame, k = usual
    v = _OBSERVATION_HEAD.struct((frame,)).unpack_from(buf, _BASE)
    starts = layout.starts
    ids = struct.unpack_from(f"<{k}I", buf, starts[9])
    return ObservationRuns(v[1], v[2], v[5], v[6], v[13], v[14], v[15], ids, starts[4], *starts[10:14])


# -- ControlInput ----------------------------------------------------------------------------


def encode_control_input(
    sec: int,
    nanosec: int,
    frame_id: bytes,
    agent_id: int,
    step: int,
    force,
    mode: int,
    event_turn: int,
    a_hat: float,
    kappa: int,
    plan_index: int,
    goal_distance: float,
    a_hat_next: float,
    hold_ns: int,
    hold_saturated: bool,
    failsafe_gravity=(0.0, 0.0, 0.0),
    failsafe_kv: float = 0.0,
    failsafe_kp: float = 0.0,
    failsafe_stop_distance: float = 0.0,
    brake: bool = False,
    commands_sent: int = 0,
) -> bytes:
    frame = frame_id + b"\x00"
    s = _CONTROL_INPUT.struct((len(frame),))
    return ENCAPSULATION + s.pack(
        ZERO_TAG,
        sec,
        nanosec,
        len(frame),
        frame,
        agent_id,
        step,
        *force,
        mode,
        event_turn,
        a_hat,
        kappa,
        plan_index,
        goal_distance,
        a_hat_next,
        hold_ns,
        hold_saturated,
        *failsafe_gravity,
        failsafe_kv,
        failsafe_kp,
        failsafe_stop_distance,
        brake,
        commands_sent,
    )


def control_input_bytes(m) -> bytes:
    """A filled ControlInput message object, serialized."""
    st, f = m.header.stamp, m.force
    return encode_control_input(
        st.sec,
        st.nanosec,
        m.header.frame_id.encode(),
        m.agent_id,
        m.step,
        (f.x, f.y, f.z),
        m.mode,
        m.event_turn,
        m.a_hat,
        m.kappa,
        m.plan_index,
        m.goal_distance,
        m.a_hat_next,
        m.hold_ns,
        m.hold_saturated,
        (m.failsafe_gravity.x, m.failsafe_gravity.y, m.failsafe_gravity.z),
        m.failsafe_kv,
        m.failsafe_kp,
        m.failsafe_stop_distance,
        m.brake,
        m.commands_sent,
    )


def decode_control_input_flat(buf: bytes) -> ControlInputFlat:
    return ControlInputFlat._make(_unpack(_CONTROL_INPUT, buf))


def decode_control_input(buf: bytes) -> ControlInputWire:
    f = decode_control_input_flat(buf)
    return ControlInputWire(
        f.tag,
        HeaderWire(Stamp(f.sec, f.nanosec), _frame(f.frame_id)),
        f.agent_id,
        f.step,
        Vec3(f.force_x, f.force_y, f.force_z),
        *f[10:19],
        Vec3(f.failsafe_gravity_x, f.failsafe_gravity_y, f.failsafe_gravity_z),
        *f[22:],
    )


# -- AgentStatus -----------------------------------------------------------------------------


class AgentStatusWire(NamedTuple):
    tag: bytes
    header: HeaderWire
    agent_id: int
    step: int
    priority: int
    kappa: int
    plan_index: int
    turns_applied: int
    mode: int
    goal_point: str
    goal_position: Vec3  # [m]
    goal_distance: float  # [m]
    a_hat: float
    min_beta_col: float
    min_beta_con: float
    dropped_messages: int
    event_conflicts: int
    conflict_turn: int
    conflict_agent: int
    conflict_time: float  # [s]
    conflict_reason: str
    rejected_topics: tuple[str, ...]
    rejected_reasons: tuple[str, ...]
    rejected_counts: tuple[int, ...]


def decode_agent_status(buf: bytes) -> AgentStatusWire:
    """An AgentStatus from its bytes (the simulator reads every agent's at the status rate)."""
    lengths = _lengths(AGENT_STATUS_FIELDS, buf)
    v = _AGENT_STATUS.struct(lengths).unpack_from(buf, _BASE)
    # tag, sec, nanosec, frame length, frame, agent_id ... mode (7), goal_point length and bytes,
    # goal_position (3), goal_distance ... conflict_time (9), conflict_reason length and bytes
    i = 28
    topics, i = _strings(v, i)
    reasons, i = _strings(v, i)
    return AgentStatusWire(
        v[0],
        _header(v[1:]),
        v[5],
        v[6],
        v[7],
        v[8],
        v[9],
        v[10],
        v[11],
        _frame(v[13]),
        Vec3(*v[14:17]),
        v[17],
        v[18],
        v[19],
        v[20],
        v[21],
        v[22],
        v[23],
        v[24],
        v[25],
        _frame(v[27]),
        topics,
        reasons,
        tuple(v[i + 1 : i + 1 + v[i]]),
    )


def _strings(v: tuple, i: int) -> tuple[tuple[str, ...], int]:
    """The string sequence whose count is `v[i]` (each string its length and bytes), and the
    index after it."""
    n = v[i]
    return tuple(_frame(v[i + 2 + 2 * j]) for j in range(n)), i + 1 + 2 * n
