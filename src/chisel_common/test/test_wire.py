"""The codecs against rclpy's serializer and rosbags' CDR (both independent references).

rclpy 7.1.6 sizes its buffer by an upper bound and leaves the alignment
padding uninitialised, so its bytes vary from call to call there:
:func:`assert_rclpy_bytes` requires our bytes to decode to the message in
rclpy and to equal rclpy's in every byte rclpy writes a value to (a byte
where they differ is zero in ours and one rclpy's own decoder ignores).
rosbags writes zero padding and the exact length: there the bytes must be
equal outright.
"""

import math
import struct

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from chisel_common import topics, wire

STORE = get_typestore(Stores.ROS2_JAZZY)
JS = 'sensor_msgs/msg/JointState'
WS = 'geometry_msgs/msg/WrenchStamped'

T_NS = 1_797_000_123_456_789_012
LAYOUT_NAMES = ('joint_states', 'command', 'reference', 'feedforward', 'tissue')


def _stamp(t_ns):
    return Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)


def _joint_state(t_ns, names, frame_id='', **fields):
    msg = JointState(name=list(names), **{k: [float(v) for v in vs] for k, vs in fields.items()})
    msg.header.stamp = _stamp(t_ns)
    msg.header.frame_id = frame_id
    return msg


def _wrench(t_ns, values, frame_id):
    msg = WrenchStamped()
    msg.header.stamp = _stamp(t_ns)
    msg.header.frame_id = frame_id
    f, t = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z, t.x, t.y, t.z = (float(v) for v in values)
    return msg


def _values(layout, seed):
    """Distinct, non-round values, one sequence per filled field."""
    n = len(layout.names)
    return [[math.sin(seed + 7 * j + i) * 10.0 ** (i % 5 - 2) for i in range(n)]
            for j in range(len(layout.fields))]


def assert_rclpy_bytes(data, msg):
    """``data`` is rclpy's serialization of ``msg``, padding zeroed, tail cut."""
    assert deserialize_message(data, type(msg)) == msg
    theirs = bytes(serialize_message(msg))
    assert len(theirs) >= len(data)
    for i, (ours, their) in enumerate(zip(data, theirs)):
        if ours != their:  # rclpy's uninitialised padding: no value lives there
            assert ours == 0, f'byte {i}'
            changed = data[:i] + bytes([their]) + data[i + 1:]
            assert deserialize_message(changed, type(msg)) == msg, f'byte {i}'


def _layout_cases():
    return [(n, name) for n in (3, 5) for name in LAYOUT_NAMES]


@pytest.mark.parametrize('num_axes, name', _layout_cases())
def test_joint_state_encoding_is_rclpys_and_rosbags_bytes(num_axes, name):
    layout = getattr(wire.graph_layouts(num_axes), name)
    values = _values(layout, num_axes)
    data = layout.encode(T_NS, *values)
    msg = _joint_state(T_NS, layout.names, **dict(zip(layout.fields, values)))
    assert_rclpy_bytes(data, msg)
    decoded = STORE.deserialize_cdr(data, JS)
    assert list(decoded.name) == list(layout.names)
    assert decoded.header.stamp.sec * 10**9 + decoded.header.stamp.nanosec == T_NS
    assert bytes(STORE.serialize_cdr(decoded, JS)) == data


@pytest.mark.parametrize('num_axes, name', _layout_cases())
def test_joint_state_decoding_round_trips(num_axes, name):
    layout = getattr(wire.graph_layouts(num_axes), name)
    values = _values(layout, 2 * num_axes)
    data = layout.encode(T_NS, *values)
    assert layout.decode_all(data) == (T_NS, values)
    for field, expected in zip(layout.fields, values):
        assert layout.decode(data, field) == (T_NS, expected)
    # rclpy's bytes of the same message (its padding and tail included) read the same.
    msg = _joint_state(T_NS, layout.names, **dict(zip(layout.fields, values)))
    assert layout.decode_all(bytes(serialize_message(msg))) == (T_NS, values)
    parsed = wire.decode_joint_state(data)
    assert parsed['name'] == list(layout.names) and parsed['t_ns'] == T_NS
    for field in ('position', 'velocity', 'effort'):
        assert parsed[field] == list(getattr(msg, field))


@pytest.mark.parametrize('num_axes', [3, 5])
def test_the_graph_layouts_carry_the_topic_joints(num_axes):
    layouts = wire.graph_layouts(num_axes)
    names = topics.joint_names(num_axes)
    assert layouts.names == names
    assert layouts.joint_states.names == names and layouts.command.names == names
    assert layouts.joint_states.fields == ('position', 'velocity')
    assert layouts.command.fields == ('velocity',)
    assert layouts.feedforward.names == topics.feedforward_joints(names)
    assert layouts.tissue.names == topics.TISSUE_JOINTS
    assert layouts.tissue.fields == ('position', 'effort')
    assert wire.graph_layouts(num_axes) is layouts


def test_wrench_encoding_and_decoding():
    values = [1.0, -2.0, 3.5, 0.1, 0.2, -0.3]
    layout = wire.WrenchLayout(topics.SENSOR_FRAME)
    data = layout.encode(T_NS, values)
    assert_rclpy_bytes(data, _wrench(T_NS, values, topics.SENSOR_FRAME))
    decoded = STORE.deserialize_cdr(data, WS)
    assert decoded.wrench.force.z == 3.5 and decoded.header.frame_id == topics.SENSOR_FRAME
    assert bytes(STORE.serialize_cdr(decoded, WS)) == data
    assert layout.decode(data) == (T_NS, values)
    assert wire.decode_wrench(data) == {'t_ns': T_NS, 'frame_id': topics.SENSOR_FRAME,
                                        'wrench': values}
    assert wire.stamp_ns(data) == T_NS


def test_clock_encoding_and_decoding():
    data = wire.encode_clock(T_NS)
    assert_rclpy_bytes(data, Clock(clock=_stamp(T_NS)))
    assert bytes(STORE.serialize_cdr(STORE.deserialize_cdr(data, 'rosgraph_msgs/msg/Clock'),
                                     'rosgraph_msgs/msg/Clock')) == data
    assert wire.decode_clock(data) == T_NS
    assert wire.decode_clock(bytes(serialize_message(Clock(clock=_stamp(5))))) == 5
    with pytest.raises(wire.CdrError, match='12 CDR bytes'):
        wire.decode_clock(data + b'\x00')


def test_diagnostic_array_decodes_what_rclpy_serializes():
    msg = DiagnosticArray(status=[
        DiagnosticStatus(level=b'\x01', name='chisel/admittance', message='stale inputs',
                         hardware_id='', values=[KeyValue(key='stale_cycles', value='3'),
                                                 KeyValue(key='mode', value='lockstep')]),
        DiagnosticStatus(level=b'\x00', name='drive_sim', message='', hardware_id='sim'),
    ])
    msg.header.stamp = _stamp(T_NS)
    msg.header.frame_id = 'f'
    assert wire.decode_diagnostic_array(bytes(serialize_message(msg))) == {
        't_ns': T_NS, 'frame_id': 'f', 'status': [
            {'level': 1, 'name': 'chisel/admittance', 'message': 'stale inputs',
             'hardware_id': '', 'values': {'stale_cycles': '3', 'mode': 'lockstep'}},
            {'level': 0, 'name': 'drive_sim', 'message': '', 'hardware_id': 'sim',
             'values': {}}]}
    with pytest.raises(wire.CdrError):
        wire.decode_diagnostic_array(bytes(serialize_message(msg))[:40])


def test_diagnostic_array_encodes_what_rclpy_reads():
    statuses = [(1, 'chisel/admittance', 'stale inputs', '/chisel/admittance',
                 [('stale_cycles', '3'), ('mode', 'lockstep'), ('weights', '1.000 0.000'),
                  ('größe', 'ünicode'), ('', '')]),
                (0, 'drive_sim', '', 'sim', []),
                (255, 'a', 'bc', 'def', [('k', 'v' * 7)])]
    data = wire.encode_diagnostic_array(T_NS, 'f', statuses)
    msg = deserialize_message(data, DiagnosticArray)  # rclpy's reader, independent
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (T_NS // 10**9, T_NS % 10**9)
    assert msg.header.frame_id == 'f'
    assert [(ord(s.level), s.name, s.message, s.hardware_id,
             [(kv.key, kv.value) for kv in s.values]) for s in msg.status] == statuses
    # rclpy writes the same length; its padding bytes are not initialised, ours are zero.
    assert len(bytes(serialize_message(msg))) == len(data)
    assert wire.decode_diagnostic_array(data)['status'][0]['values']['größe'] == 'ünicode'
    empty = wire.encode_diagnostic_array(0, '', [])
    assert deserialize_message(empty, DiagnosticArray).status == []


def test_other_publishers_layouts_are_read_by_name():
    # Another tool's JointState: other joint order, a frame id, extra joints.
    layout = wire.graph_layouts(3).joint_states
    msg = _joint_state(42, ('z', 'extra', 'x', 'y'), 'base', position=(3.0, 9.0, 1.0, 2.0))
    data = bytes(serialize_message(msg))  # rclpy's own bytes, trailing junk included
    assert layout.decode(data, 'position') == (42, [1.0, 2.0, 3.0])
    with pytest.raises(wire.CdrError, match='lacks velocity'):
        layout.decode(data, 'velocity')
    other = _wrench(7, [1, 2, 3, 4, 5, 6], 'another_sensor_frame')
    assert wire.WrenchLayout(topics.SENSOR_FRAME).decode(
        bytes(serialize_message(other))) == (7, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])


def test_decode_all_reads_another_publishers_order_by_name():
    layout = wire.graph_layouts(5).joint_states
    msg = _joint_state(42, ('phi_z', 'x', 'y', 'z', 'phi_y'),
                       position=(5.0, 1.0, 2.0, 3.0, 4.0), velocity=(0.5, 0.1, 0.2, 0.3, 0.4))
    assert layout.decode_all(bytes(serialize_message(msg))) == (
        42, [[1.0, 2.0, 3.0, 4.0, 5.0], [0.1, 0.2, 0.3, 0.4, 0.5]])
    three = wire.graph_layouts(3).joint_states.encode(T_NS, [0.0] * 3, [0.0] * 3)
    with pytest.raises(wire.CdrError, match='phi_y'):
        layout.decode_all(three)


def _three_axis_state():
    return wire.graph_layouts(3).joint_states.encode(5, [0.1, 0.2, 0.3], [1.0, 2.0, 3.0])


@pytest.mark.parametrize('data, reason', [
    (b'', 'not a little-endian'),
    (b'\x00\x00\x00\x00' + bytes(40), 'not a little-endian'),  # big endian
    (_three_axis_state()[:30], 'exceeds the buffer'),
    (_three_axis_state()[:10], 'ends inside'),
])
def test_bad_bytes_are_a_cdr_error(data, reason):
    with pytest.raises(wire.CdrError, match=reason):
        wire.graph_layouts(3).joint_states.decode(data, 'position')


def test_a_corrupt_sequence_length_is_refused_without_allocating():
    data = bytearray(_three_axis_state())
    # The name count sits after the stamp and the frame id string (4 + 1 -> 8).
    struct.pack_into('<I', data, 4 + 8 + 8, 0x7FFFFFFF)
    with pytest.raises(wire.CdrError, match='exceeds the buffer'):
        wire.decode_joint_state(bytes(data))


@pytest.mark.parametrize('num_axes', [3, 5])
def test_the_reference_carries_the_axes_their_next_state_and_the_resync_counter(num_axes):
    names = topics.joint_names(num_axes)
    layout = wire.graph_layouts(num_axes).reference
    assert layout.names == names + tuple(f'{a}_next' for a in names) + ('resyncs',)
    assert layout.fields == ('position', 'velocity', 'effort')
    # A reader that asks for the axes only (the analysis, older tools) still gets them.
    values = [float(i) for i in range(2 * num_axes + 1)]
    data = layout.encode(T_NS, values, values, values)
    assert layout.decode(data, 'velocity', names) == (T_NS, values[:num_axes])


# ------------------------------------------------------------------ encode_many
STAMPS = np.array([0, 999_999_999, 1_000_000_000, T_NS, 2**31 * 10**9 - 1], dtype=np.int64)


def _rows(seed, shape):
    """Non-round values with the awkward ones: -0.0, NaN, inf, a subnormal."""
    values = np.sin(np.arange(np.prod(shape), dtype=float).reshape(shape) + seed) * 1e3
    values.flat[:4] = [-0.0, math.nan, -math.inf, 5e-324]
    return values


def _rosbags_joint_state(t_ns, layout, fields):
    msg_type, header, time = (STORE.types[t] for t in (JS, 'std_msgs/msg/Header',
                                                       'builtin_interfaces/msg/Time'))
    arrays = {f: np.asarray(fields[f], dtype=np.float64) if f in fields
              else np.zeros(0, dtype=np.float64) for f in ('position', 'velocity', 'effort')}
    return msg_type(header=header(stamp=time(sec=int(t_ns) // 10**9, nanosec=int(t_ns) % 10**9),
                                  frame_id=''), name=list(layout.names), **arrays)


@pytest.mark.parametrize('num_axes, name', _layout_cases())
def test_encode_many_is_encode_per_row_and_rosbags_bytes(num_axes, name):
    layout = getattr(wire.graph_layouts(num_axes), name)
    fields = [_rows(j, (len(STAMPS), len(layout.names))) for j in range(len(layout.fields))]
    many = layout.encode_many(STAMPS, *fields)
    assert len(many) == len(STAMPS) and all(type(d) is bytes for d in many)
    for k, t_ns in enumerate(STAMPS.tolist()):
        row = [f[k].tolist() for f in fields]
        assert many[k] == layout.encode(t_ns, *row)
        msg = _rosbags_joint_state(t_ns, layout, dict(zip(layout.fields, row)))
        assert bytes(STORE.serialize_cdr(msg, JS)) == many[k]


def test_wrench_encode_many_is_encode_per_row_and_rosbags_bytes():
    layout = wire.WrenchLayout(topics.SENSOR_FRAME)
    values = _rows(3, (len(STAMPS), 6))
    many = layout.encode_many(STAMPS, values)
    types = STORE.types
    for k, t_ns in enumerate(STAMPS.tolist()):
        assert many[k] == layout.encode(t_ns, values[k].tolist())
        v = values[k].tolist()
        msg = types[WS](
            header=types['std_msgs/msg/Header'](
                stamp=types['builtin_interfaces/msg/Time'](sec=t_ns // 10**9,
                                                           nanosec=t_ns % 10**9),
                frame_id=topics.SENSOR_FRAME),
            wrench=types['geometry_msgs/msg/Wrench'](
                force=types['geometry_msgs/msg/Vector3'](x=v[0], y=v[1], z=v[2]),
                torque=types['geometry_msgs/msg/Vector3'](x=v[3], y=v[4], z=v[5])))
        assert bytes(STORE.serialize_cdr(msg, WS)) == many[k]


def test_encode_many_of_nothing_and_bad_shapes():
    layout = wire.graph_layouts(3).command
    assert layout.encode_many(np.zeros(0, dtype=np.int64), np.zeros((0, 3))) == []
    with pytest.raises(ValueError, match='shape'):
        layout.encode_many(STAMPS, np.zeros((len(STAMPS), 5)))
    with pytest.raises(ValueError, match='integer'):
        layout.encode_many(STAMPS.astype(float), np.zeros((len(STAMPS), 3)))
    with pytest.raises(ValueError, match='int32'):
        layout.encode_many(np.array([2**31 * 10**9]), np.zeros((1, 3)))
