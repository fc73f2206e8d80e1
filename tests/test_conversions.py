"""`ltl_coord_ros.conversions`: every message <-> sample conversion gives back what went in, and the
core's mode constants are the messages'."""

from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import Point, Vector3
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message

from ltl_coord_core.agent_core import InvalidInput, StepOutput
from ltl_coord_core.agent_session import StatusReport
from ltl_coord_core.auth.rejections import Rejections
from ltl_coord_core.commands import MODE_ACTIVE, MODE_PASSIVE, NO_EVENT, Command, EventConflict, Restore
from ltl_coord_core.control.failsafe import FailsafeLaw
from ltl_coord_core.control.hybrid import GoalEvent
from ltl_coord_msgs.msg import AgentStatus, ControlInput, Observation
from ltl_coord_ros import cdr_wire, conversions
from ltl_coord_ros.stamps import stamp_ns, stamp_of_ns


def test_mode_constants_are_the_messages():
    assert (ControlInput.MODE_PASSIVE, ControlInput.MODE_ACTIVE) == (MODE_PASSIVE, MODE_ACTIVE)
    assert (AgentStatus.MODE_PASSIVE, AgentStatus.MODE_ACTIVE) == (MODE_PASSIVE, MODE_ACTIVE)
    assert ControlInput.NO_EVENT == NO_EVENT


def test_stamp_round_trip():
    for t_ns in (0, 1, 999_999_999, 1_000_000_000, 44_480_000_001, 2**40 + 7):
        assert stamp_ns(stamp_of_ns(t_ns)) == t_ns


def test_command_round_trips_through_bytes_and_objects():
    c = Command(
        3,
        4448,
        44_480_000_000,
        (0.1, -2.5e-7, 9.81),
        MODE_ACTIVE,
        2,
        0.25,
        3,
        5,
        0.125,
        0.2500001,
        2_500_000,
        True,
        FailsafeLaw((0.0, -0.5, 14.715), 37.5, 812.25, 0.0375),
        True,
        2**40 + 7,
    )
    assert conversions.command_of(cdr_wire.decode_control_input(conversions.command_bytes(c))) == c
    assert conversions.command_of(cdr_wire.decode_control_input_flat(conversions.command_bytes(c))) == c
    assert conversions.command_of(conversions.fill_control_input(ControlInput(), c)) == c


def test_goal_event_round_trip():
    e = GoalEvent(7, 12.34, 2, "c4", frozenset({"m2", "b2"}), 3, (0.0, -6.0, 2.0))
    assert conversions.goal_event(conversions.goal_reached(e, 1234, e.position)) == e


def test_restore_round_trip():
    for r in (Restore(2, True), Restore(4, False, 812, 8_120_000_000, 0.31, 2, 1)):
        assert conversions.restore_of_msg(conversions.restore_msg(r)) == r


def test_status_carries_the_newest_conflict():
    out = StepOutput(
        10,
        0.1,
        np.zeros(3),
        True,
        None,
        0.2,
        1,
        0,
        0,
        "c2",
        (1.0, 2.0, 3.0),
        4.0,
        0.9,
        0.8,
        frozenset(),
        10_000_000,
    )
    none = conversions.fill_status(AgentStatus(), StatusReport(out, 2, 0, None))
    assert conversions.status_conflict(none) is None
    assert none.mode == MODE_ACTIVE and none.dropped_messages == 2
    c = EventConflict(0, 1, 0.34, "turn 0: differs")
    msg = conversions.fill_status(AgentStatus(), StatusReport(None, 0, 1, c))
    assert conversions.status_conflict(msg) == c and msg.event_conflicts == 1
    assert math.isclose(msg.conflict_time, 0.34)
    # the simulator reads the status from its bytes: the same conflict and refusals
    refused = Rejections()
    refused.add("/agent_1/observation", "bad_tag")
    refused.add("/agent_1/observation", "bad_tag")
    refused.add("/events", "unsigned")
    conversions.fill_rejections(msg, refused)
    wire = cdr_wire.decode_agent_status(serialize_message(msg))
    assert conversions.status_conflict(wire) == c
    assert conversions.status_rejections(wire).by_topic == refused.by_topic
    assert conversions.status_rejections(msg).by_topic == refused.by_topic


def _observation_bytes(velocities_flat) -> bytes:
    """Agent 2 at step 7 (t = 0.07 s) senses agents 1 and 4."""
    return cdr_wire.encode_observation(
        0,
        70_000_000,
        b"world",
        2,
        7,
        (1.0, 2.0, 3.0),
        (0.5, -0.25, 0.0),
        0.3,
        4.0,
        1,
        [1, 4],
        [0.0, 0.0, 1.0, 5.0, 6.0, 7.0],
        velocities_flat,
        [0.2, 0.4],
        [3.0, 5.0],
    )


def test_observation_gives_the_state_and_sensing_of_its_step():
    state, sensing = conversions.observation_samples(
        cdr_wire.decode_observation(_observation_bytes([0.1, 0.2, 0.3, -1.0, -2.0, -3.0]))
    )
    assert (state.agent_id, state.step, state.turns_completed, state.time_ns) == (2, 7, 1, 70_000_000)
    assert state.x.tolist() == [1.0, 2.0, 3.0] and state.v.tolist() == [0.5, -0.25, 0.0]
    assert (sensing.agent_id, sensing.step, sensing.ids) == (2, 7, (1, 4))
    assert sensing.positions.tolist() == [[0.0, 0.0, 1.0], [5.0, 6.0, 7.0]]
    assert sensing.velocities.tolist() == [[0.1, 0.2, 0.3], [-1.0, -2.0, -3.0]]
    assert sensing.radii.tolist() == [0.2, 0.4] and sensing.d_con.tolist() == [3.0, 5.0]


def test_observation_message_object_gives_the_same_samples():
    raw = _observation_bytes([0.1, 0.2, 0.3, -1.0, -2.0, -3.0])
    theirs = conversions.observation_samples(deserialize_message(raw, Observation))
    ours = conversions.observation_samples(cdr_wire.decode_observation(raw))
    for a, b in zip(ours, theirs):
        assert a._fields == b._fields
        for x, y in zip(a, b):
            assert np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y


def _same_samples(ours, theirs) -> None:
    for a, b in zip(ours, theirs, strict=True):
        assert a._fields == b._fields
        for x, y in zip(a, b, strict=True):
            if isinstance(x, np.ndarray):
                assert x.dtype == y.dtype and x.shape == y.shape
                assert x.tobytes() == y.tobytes()  # bit for bit, NaN payloads included
            else:
                assert x == y


_coordinate = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=200, deadline=None)
@given(
    frame=st.text(max_size=6),
    rows=st.lists(
        st.tuples(st.integers(0, 2**32 - 1), st.lists(_coordinate, min_size=8, max_size=8)), max_size=7
    ),
    own=st.lists(_coordinate, min_size=6, max_size=6),
    stamp=st.tuples(st.integers(0, 2**31 - 1), st.integers(0, 999_999_999)),
)
def test_samples_of_the_bytes_are_those_of_the_decoded_message(frame, rows, own, stamp):
    """The agent's path (arrays on the received bytes) against rclpy's own deserialization."""
    m = Observation(agent_id=3, step=11, radius=0.5, sensing_radius=4.0, turns_completed=2)
    m.header.stamp.sec, m.header.stamp.nanosec = stamp
    m.header.frame_id = frame
    m.position.x, m.position.y, m.position.z = own[:3]
    m.velocity.x, m.velocity.y, m.velocity.z = own[3:]
    m.neighbor_ids = [i for i, _ in rows]
    m.neighbor_positions = [Point(x=c[0], y=c[1], z=c[2]) for _, c in rows]
    m.neighbor_velocities = [Vector3(x=c[3], y=c[4], z=c[5]) for _, c in rows]
    m.neighbor_radii = [c[6] for _, c in rows]
    m.neighbor_sensing_radii = [c[7] for _, c in rows]
    raw = serialize_message(m)
    assert cdr_wire.decode_observation_runs(raw) is not None  # the usual layout
    _same_samples(conversions.observation_samples_of_bytes(raw), conversions.observation_samples(m))


def test_samples_of_bytes_with_sequences_of_other_lengths_take_the_decoded_path():
    m = Observation(agent_id=2, step=7, neighbor_ids=[1, 4], neighbor_radii=[0.2, 0.4, 0.6])
    m.neighbor_positions = [Point(x=1.0), Point(y=2.0)]
    m.neighbor_velocities = [Vector3(), Vector3(z=-1.0)]
    m.neighbor_sensing_radii = [3.0, 5.0]
    raw = serialize_message(m)
    assert cdr_wire.decode_observation_runs(raw) is None
    _same_samples(conversions.observation_samples_of_bytes(raw), conversions.observation_samples(m))
    with pytest.raises(cdr_wire.WireError):
        conversions.observation_samples_of_bytes(raw[:60])


def test_observation_with_fewer_velocities_than_neighbours_is_invalid():
    m = Observation(agent_id=2, step=7, neighbor_ids=[1, 4], neighbor_radii=[0.2, 0.4])
    m.neighbor_positions = [Point(), Point()]
    m.neighbor_velocities = [Vector3()]
    m.neighbor_sensing_radii = [3.0, 5.0]
    raw = serialize_message(m)
    for form in (m, cdr_wire.decode_observation(raw)):
        with pytest.raises(InvalidInput) as exc:
            conversions.observation_samples(form)
        assert exc.value.kind == "wrong_size"
    with pytest.raises(InvalidInput) as exc:
        conversions.observation_samples_of_bytes(raw)
    assert exc.value.kind == "wrong_size"


@pytest.mark.parametrize("field", ["gravity", "k_v", "k_p", "stop_distance", "brake"])
def test_the_command_tag_covers_its_failsafe_law(field):
    """A signed command whose failsafe law (or brake flag) is changed after signing is refused:
    the tag covers the new fields as every other."""
    from ltl_coord_core.auth.keyfile import TeamKey
    from ltl_coord_core.auth.tags import BAD_TAG, CONTROL, MessageAuth

    auth = MessageAuth(TeamKey(bytes(range(32)), bytes(16)))
    law = FailsafeLaw((0.0, 0.0, -14.7), 40.0, 300.0, 0.05)
    c = Command(
        2,
        10,
        100_000_000,
        (1.0, 2.0, 3.0),
        MODE_ACTIVE,
        NO_EVENT,
        0.1,
        1,
        0,
        2.0,
        0.1,
        10_000_000,
        False,
        law,
    )
    signed = auth.sign(CONTROL, conversions.command_bytes(c))
    assert auth.check(CONTROL, signed) is None
    if field == "brake":
        doctored = c._replace(brake=True)
    elif field == "gravity":
        doctored = c._replace(failsafe=law._replace(gravity=(0.0, 0.0, 0.0)))
    else:
        doctored = c._replace(failsafe=law._replace(**{field: getattr(law, field) * 2}))
    forged = conversions.command_bytes(doctored)
    forged = forged[:4] + signed[4:36] + forged[36:]
    assert auth.check(CONTROL, forged) == BAD_TAG
