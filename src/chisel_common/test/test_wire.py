"""The fixed-layout codecs against rclpy's serializer and rosbags' CDR (independent)."""

import math
import struct

import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState

from chisel_common import topics, wire
from chisel_common.cdr import canonicalize
from chisel_common.messages import joint_state_msg, wrench_msg

STORE = get_typestore(Stores.ROS2_JAZZY)
JS = 'sensor_msgs/msg/JointState'

T_NS = 1_797_000_123_456_789_012
P3, V3, E3 = [0.1, -0.25, 3.5e-3], [1.0, -2.0, math.pi], [70.0, 0.0, -1e-9]
P6, V6, E6 = P3 + [4.0, 5.0, 6.0], V3 + [-7.0, 8.5, 0.0], E3 + E3

# (layout, field values in position/velocity/effort order, names, typed fields)
CASES = [
    (wire.JOINT_STATES, (P3, V3), topics.AXES, (P3, V3, ())),
    (wire.COMMAND, (V3,), topics.AXES, ((), V3, ())),
    (wire.REFERENCE, (P6, V6, E6), topics.REFERENCE_JOINTS, (P6, V6, E6)),
    (wire.FEEDFORWARD, (P6, V6, E6), topics.FEEDFORWARD_JOINTS, (P6, V6, E6)),
    (wire.TISSUE, (P3, E3), topics.TISSUE_JOINTS, (P3, (), E3)),
]


@pytest.mark.parametrize('layout, values, names, typed', CASES)
def test_encoded_bytes_equal_rclpy_serialization_made_canonical(layout, values, names, typed):
    msg = joint_state_msg(T_NS, names, *typed)
    expected = canonicalize(serialize_message(msg), JS)
    assert layout.encode(T_NS, *values) == expected
    assert deserialize_message(layout.encode(T_NS, *values), JointState) == msg


@pytest.mark.parametrize('layout, values, names, typed', CASES)
def test_encoded_bytes_equal_rosbags_cdr(layout, values, names, typed):
    data = layout.encode(T_NS, *values)
    decoded = STORE.deserialize_cdr(data, JS)
    assert list(decoded.name) == list(names)
    assert decoded.header.stamp.sec * 10**9 + decoded.header.stamp.nanosec == T_NS
    assert bytes(STORE.serialize_cdr(decoded, JS)) == data


@pytest.mark.parametrize('layout, values, names, typed', CASES)
def test_decode_reads_every_filled_field(layout, values, names, typed):
    data = layout.encode(T_NS, *values)
    for field, expected in zip(layout.fields, values):
        assert layout.decode(data, field) == (T_NS, list(expected))


def test_wrench_layout_against_rclpy_and_rosbags():
    values = [1.0, -2.0, 3.5, 0.1, 0.2, -0.3]
    layout = wire.WrenchLayout(topics.SENSOR_FRAME)
    data = layout.encode(T_NS, values)
    typed = wrench_msg(T_NS, values, topics.SENSOR_FRAME)
    assert data == canonicalize(serialize_message(typed), 'geometry_msgs/msg/WrenchStamped')
    assert deserialize_message(data, WrenchStamped) == typed
    decoded = STORE.deserialize_cdr(data, 'geometry_msgs/msg/WrenchStamped')
    assert decoded.wrench.force.z == 3.5 and decoded.header.frame_id == topics.SENSOR_FRAME
    assert layout.decode(data) == (T_NS, values)
    assert wire.stamp_ns(data) == T_NS


def test_other_publishers_layouts_are_read_by_name():
    # Another tool's JointState: other joint order, a frame id, extra joints.
    msg = joint_state_msg(42, ('z', 'extra', 'x', 'y'), (3.0, 9.0, 1.0, 2.0), (), ())
    msg.header.frame_id = 'base'
    data = bytes(serialize_message(msg))  # rclpy's own bytes, trailing junk included
    assert wire.JOINT_STATES.decode(data, 'position') == (42, [1.0, 2.0, 3.0])
    with pytest.raises(wire.CdrError, match='lacks velocity'):
        wire.JOINT_STATES.decode(data, 'velocity')
    other = wrench_msg(7, [1, 2, 3, 4, 5, 6], 'another_sensor_frame')
    assert wire.WrenchLayout(topics.SENSOR_FRAME).decode(
        bytes(serialize_message(other))) == (7, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])


def test_decode_all_reads_every_field_in_one_go_like_rclpy():
    layout = wire.graph_layouts(5).joint_states
    data = layout.encode(T_NS, [1.0, 2.0, 3.0, 0.1, 0.2], [4.0, 5.0, 6.0, 0.3, 0.4])
    typed = deserialize_message(data, JointState)
    assert layout.decode_all(data) == (T_NS, [list(typed.position), list(typed.velocity)])
    # Another publisher's order: looked up by name.
    msg = joint_state_msg(42, ('phi_z', 'x', 'y', 'z', 'phi_y'), (5.0, 1.0, 2.0, 3.0, 4.0),
                          (0.5, 0.1, 0.2, 0.3, 0.4), ())
    assert layout.decode_all(bytes(serialize_message(msg))) == (
        42, [[1.0, 2.0, 3.0, 4.0, 5.0], [0.1, 0.2, 0.3, 0.4, 0.5]])
    three = wire.graph_layouts(3).joint_states.encode(T_NS, P3, V3)
    with pytest.raises(wire.CdrError, match='phi_y'):
        layout.decode_all(three)


@pytest.mark.parametrize('data, reason', [
    (b'', 'not a little-endian'),
    (b'\x00\x00\x00\x00' + bytes(40), 'not a little-endian'),  # big endian
    (wire.JOINT_STATES.encode(5, P3, V3)[:30], 'exceeds the buffer'),
    (wire.JOINT_STATES.encode(5, P3, V3)[:10], 'ends inside'),
])
def test_bad_bytes_are_a_cdr_error(data, reason):
    with pytest.raises(wire.CdrError, match=reason):
        wire.JOINT_STATES.decode(data, 'position')


def test_a_corrupt_sequence_length_is_refused_without_allocating():
    data = bytearray(wire.JOINT_STATES.encode(5, P3, V3))
    # The name count sits after the stamp and the frame id string (4 + 1 -> 8).
    struct.pack_into('<I', data, 4 + 8 + 8, 0x7FFFFFFF)
    with pytest.raises(wire.CdrError, match='exceeds the buffer'):
        wire.decode_joint_state(bytes(data))


@pytest.mark.parametrize('num_axes', [3, 5])
def test_the_reference_carries_the_axes_then_their_next_state(num_axes):
    names = topics.joint_names(num_axes)
    layout = wire.graph_layouts(num_axes).reference
    assert layout.names == names + tuple(f'{a}_next' for a in names)
    assert layout.fields == ('position', 'velocity', 'effort')
    # A reader that asks for the axes only (the analysis, older tools) still gets them.
    values = [float(i) for i in range(2 * num_axes)]
    data = layout.encode(T_NS, values, values, values)
    assert layout.decode(data, 'velocity', names) == (T_NS, values[:num_axes])
