"""Tests of chisel_bag.writer against the rosbags and mcap readers.

Message bytes come from the real ``rclpy.serialization`` (no ``rclpy.init`` needed);
bags are checked with independent readers rather than with chisel_bag itself.
"""

from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from rclpy.serialization import serialize_message
from rosbags.interfaces import QosDurability, QosHistory, QosLiveliness, QosReliability
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from bag_samples import (JOINTS, N_JOINTS, N_WRENCH, T0_NS, WRENCH, installed_hash,
                         joints_msg, wrench_msg, write_reference)
from chisel_bag import writer as writer_module
from chisel_bag.definitions import message_definition
from chisel_bag.errors import BagError
from chisel_bag.info import bag_info
from chisel_bag.metadata import LIBRARY
from chisel_bag.reader import read_messages
from chisel_bag.repair import repair_bag
from chisel_bag.writer import BagWriter


def _assert_wrench_equal(got, want):
    assert got.header.stamp.sec == want.header.stamp.sec
    assert got.header.stamp.nanosec == want.header.stamp.nanosec
    assert got.header.frame_id == want.header.frame_id
    for part in ('force', 'torque'):
        for axis in 'xyz':
            assert getattr(getattr(got.wrench, part), axis) == getattr(
                getattr(want.wrench, part), axis)


def _assert_joints_equal(got, want):
    assert got.header.stamp.nanosec == want.header.stamp.nanosec
    assert got.header.frame_id == want.header.frame_id
    assert list(got.name) == list(want.name)
    for field in ('position', 'velocity', 'effort'):
        np.testing.assert_array_equal(np.asarray(getattr(got, field)),
                                      np.asarray(getattr(want, field)))


#: The reference bag, written by BagWriter as it was before the package was split
#: into modules (commit 8364623) with bag_samples.write_reference.
REFERENCE = Path(__file__).resolve().parent / 'data' / 'reference'


def _records(path):
    with open(path, 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True)
        header = reader.get_header()
        summary = reader.get_summary()
        messages = [(c.topic, m.log_time, m.publish_time, m.sequence, m.data)
                    for _, c, m in reader.iter_messages(log_time_order=False)]
        metadata = [(r.name, r.metadata) for r in reader.iter_metadata()]
    return header, summary, messages, metadata


def test_what_is_written_equals_the_reference(tmp_path):
    write_reference(BagWriter, tmp_path / 'reference')
    new, old = tmp_path / 'reference', REFERENCE
    assert (new / 'metadata.yaml').read_bytes() == (old / 'metadata.yaml').read_bytes()
    new_header, new_summary, new_messages, new_metadata = _records(new / 'reference_0.mcap')
    old_header, old_summary, old_messages, old_metadata = _records(old / 'reference_0.mcap')
    assert new_header.library == LIBRARY
    assert new_messages == old_messages and len(new_messages) == 160
    assert new_metadata == old_metadata
    assert new_summary.schemas == old_summary.schemas
    assert new_summary.channels == old_summary.channels
    if old_header.library == LIBRARY:  # the same mcap-python: the very same bytes
        assert (new / 'reference_0.mcap').read_bytes() == (
            old / 'reference_0.mcap').read_bytes()


def test_rosbags_reads_and_decodes_every_message(recorded):
    bag_dir, expected = recorded
    typestore = get_typestore(Stores.ROS2_JAZZY)
    seen = {'/wrench': [], '/joint_states': []}
    with Reader(bag_dir) as reader:
        for connection, log_ns, raw in reader.messages():
            seen[connection.topic].append(
                (typestore.deserialize_cdr(raw, connection.msgtype), log_ns))
    for topic, check in (('/wrench', _assert_wrench_equal),
                         ('/joint_states', _assert_joints_equal)):
        assert len(seen[topic]) == len(expected[topic])
        for (got, log_ns), (want, want_log_ns, _, _) in zip(seen[topic], expected[topic]):
            assert log_ns == want_log_ns
            check(got, want)


def test_rosbags_metadata_matches_what_was_written(recorded):
    bag_dir, expected = recorded
    last = max(e[1] for entries in expected.values() for e in entries)
    with Reader(bag_dir) as reader:
        assert reader.message_count == N_WRENCH + N_JOINTS
        assert reader.start_time == T0_NS
        # rosbags reports duration + 1 ns (end is exclusive there).
        assert reader.duration == last - T0_NS + 1
        assert reader.ros_distro == 'jazzy'
        connections = {c.topic: c for c in reader.connections}
        assert connections['/wrench'].msgtype == WRENCH
        assert connections['/wrench'].msgcount == N_WRENCH
        assert connections['/joint_states'].msgtype == JOINTS
        assert connections['/joint_states'].msgcount == N_JOINTS
        assert connections['/wrench'].digest == installed_hash('geometry_msgs', 'WrenchStamped')
        wrench_qos, = connections['/wrench'].ext.offered_qos_profiles
        assert wrench_qos.history == QosHistory.KEEP_LAST
        assert wrench_qos.depth == 10
        assert wrench_qos.reliability == QosReliability.RELIABLE
        assert wrench_qos.durability == QosDurability.VOLATILE
        assert wrench_qos.liveliness == QosLiveliness.AUTOMATIC
        assert wrench_qos.deadline.sec == 9223372036
        joint_qos, = connections['/joint_states'].ext.offered_qos_profiles
        assert joint_qos.reliability == QosReliability.BEST_EFFORT
        assert joint_qos.depth == 5
    raw = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert raw['version'] == 9
    assert raw['storage_identifier'] == 'mcap'
    assert raw['relative_file_paths'] == ['run_0.mcap']
    assert raw['files'][0]['message_count'] == N_WRENCH + N_JOINTS
    assert raw['compression_format'] == '' and raw['compression_mode'] == ''


def test_schema_text_and_channel_metadata(recorded):
    bag_dir, _ = recorded
    with open(bag_dir / 'run_0.mcap', 'rb') as stream:
        summary = make_reader(stream).get_summary()
    assert len(summary.channels) == 2
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        text = schema.data.decode('utf-8')
        assert schema.encoding == 'ros2msg'
        # test_definitions checks message_definition against the .msg files.
        assert text == message_definition(schema.name)
        # The schema alone must let a reader build the types (as Foxglove/rosbags do).
        store = get_typestore(Stores.EMPTY)
        store.register(get_types_from_msg(text, schema.name))
        assert schema.name in store.fielddefs
        assert channel.message_encoding == 'cdr'
        hash_string = channel.metadata['topic_type_hash']
        assert hash_string.startswith('RIHS01_')
        package, _, name = schema.name.split('/')
        assert hash_string == installed_hash(package, name)
        profiles = yaml.safe_load(channel.metadata['offered_qos_profiles'])
        assert isinstance(profiles, list) and len(profiles) == 1
        assert set(profiles[0]) == {
            'history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
            'liveliness', 'liveliness_lease_duration', 'avoid_ros_namespace_conventions'}
        assert profiles[0]['history'] == 'keep_last'


def test_mcap_structure(recorded):
    bag_dir, _ = recorded
    with open(bag_dir / 'run_0.mcap', 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True)
        header = reader.get_header()
        summary = reader.get_summary()
        records = list(reader.iter_metadata())
        count = sum(1 for _ in reader.iter_messages())
    assert header.profile == 'ros2'
    assert 'chisel' in header.library
    assert summary.statistics.message_count == N_WRENCH + N_JOINTS == count
    # chunk_size=4096 forces several chunks, each with message indexes.
    assert len(summary.chunk_indexes) > 3
    assert all(ci.message_index_offsets for ci in summary.chunk_indexes)
    assert {ci.compression for ci in summary.chunk_indexes} == {'zstd'}
    rosbag2_records = [r for r in records if r.name == 'rosbag2']
    assert len(rosbag2_records) == 1
    meta = rosbag2_records[0].metadata
    assert meta['ROS_DISTRO'] == 'jazzy'
    serialized = yaml.safe_load(meta['serialized_metadata'])
    assert serialized['version'] == 9
    assert serialized['message_count'] == N_WRENCH + N_JOINTS


def test_chunk_index_kept_compact_points_at_every_chunk(tmp_path):
    # The writer keeps its chunk index as record bytes (memory of long runs);
    # the summary it writes must still index every chunk exactly.
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader
    writer = BagWriter(tmp_path / 'many', chunk_size=2048, flush_interval_s=None)
    assert isinstance(getattr(writer._writer, writer_module._WRITER_CHUNK_INDEXES),
                      writer_module._CompactChunkIndexes)
    writer.add_topic('/wrench', WRENCH)
    for i in range(400):
        writer.write('/wrench', serialize_message(wrench_msg(i)), T0_NS + i * 1_000_000)
    writer.close()
    path = tmp_path / 'many' / 'many_0.mcap'
    with open(path, 'rb') as stream:
        indexes = make_reader(stream, validate_crcs=True).get_summary().chunk_indexes
    with open(path, 'rb') as stream:
        chunks = [r for r in StreamReader(stream, skip_magic=False, emit_chunks=True).records
                  if isinstance(r, Chunk)]
    assert len(indexes) == len(chunks) > 20
    for index, chunk in zip(indexes, chunks):
        assert (index.message_start_time, index.message_end_time, index.uncompressed_size,
                index.compressed_size) == (chunk.message_start_time, chunk.message_end_time,
                                           chunk.uncompressed_size, len(chunk.data))
    assert len(list(read_messages(tmp_path / 'many'))) == 400


def test_flush_interval_closes_chunks(tmp_path, monkeypatch):
    clock = [100.0]
    monkeypatch.setattr(writer_module.time, 'monotonic', lambda: clock[0])
    writer = BagWriter(tmp_path / 'b', flush_interval_s=0.5)
    writer.add_topic('/wrench', WRENCH)
    data = serialize_message(wrench_msg(1))
    for i in range(10):
        clock[0] += 0.3
        writer.write('/wrench', data, T0_NS + i)
    # Flushes at t=+0.6, +1.2, +1.8, +2.4, +3.0: after messages 2, 4, 6, 8, 10.
    assert writer.flushed_message_count == 10
    writer.close()
    with open(writer.mcap_path, 'rb') as stream:
        assert len(make_reader(stream).get_summary().chunk_indexes) == 5


@pytest.mark.parametrize('compression', ['lz4', 'none'])
def test_other_chunk_compressions_read_by_rosbags(tmp_path, compression):
    with BagWriter(tmp_path / 'c', compression=compression) as writer:
        writer.add_topic('/joint_states', JOINTS)
        for i in range(20):
            writer.write('/joint_states', serialize_message(joints_msg(i)), T0_NS + i)
    typestore = get_typestore(Stores.ROS2_JAZZY)
    with Reader(tmp_path / 'c') as reader:
        decoded = [typestore.deserialize_cdr(raw, c.msgtype) for c, _, raw in reader.messages()]
    assert [m.header.stamp.nanosec for m in decoded] == [i * 3 for i in range(20)]
    assert bag_info(tmp_path / 'c').chunk_compression == (compression,)


def test_empty_bag_is_readable(tmp_path):
    with BagWriter(tmp_path / 'e') as writer:
        writer.add_topic('/wrench', WRENCH)
    with Reader(tmp_path / 'e') as reader:
        assert reader.message_count == 0
        assert [c.topic for c in reader.connections] == ['/wrench']
    assert bag_info(tmp_path / 'e').message_count == 0


def test_unwritable_location_raises_bag_error(tmp_path):
    blocker = tmp_path / 'a_file'
    blocker.write_text('not a directory')
    with pytest.raises(BagError, match=str(blocker)):
        BagWriter(blocker / 'bag')


def test_write_error_raises_bag_error(tmp_path, monkeypatch):
    writer = BagWriter(tmp_path / 'full', flush_interval_s=None)
    writer.add_topic('/wrench', WRENCH)
    writer.write('/wrench', serialize_message(wrench_msg(0)), T0_NS)

    def disk_full(fd):
        raise OSError(28, 'No space left on device')

    monkeypatch.setattr(writer_module.os, 'fsync', disk_full)
    with pytest.raises(BagError, match='full_0.mcap'):
        writer.flush()
    with pytest.raises(BagError):
        writer.write('/wrench', b'\x00\x01\x00\x00', T0_NS + 1)
    monkeypatch.undo()
    with pytest.raises(BagError, match='repair_bag'):
        writer.close()


def test_existing_non_empty_bag_dir_is_refused(tmp_path):
    bag_dir = tmp_path / 'old'
    bag_dir.mkdir()
    (bag_dir / 'metadata.yaml').write_text('x')
    with pytest.raises(ValueError, match=str(bag_dir)):
        BagWriter(bag_dir)
    empty = tmp_path / 'empty'
    empty.mkdir()
    BagWriter(empty).close()  # an empty existing directory is fine


def test_unknown_topic_and_type(tmp_path):
    with BagWriter(tmp_path / 'b') as writer:
        with pytest.raises(ValueError, match='/nope'):
            writer.write('/nope', b'', T0_NS)
        with pytest.raises(ValueError, match='geometry_msgs/msg/NoSuchType'):
            writer.add_topic('/x', 'geometry_msgs/msg/NoSuchType')
        with pytest.raises(ValueError, match='no_such_pkg/msg/Foo'):
            writer.add_topic('/x', 'no_such_pkg/msg/Foo')
        with pytest.raises(ValueError, match='not a type'):
            writer.add_topic('/x', 'not a type')
        writer.add_topic('/wrench', WRENCH)
        with pytest.raises(ValueError, match='/wrench'):
            writer.add_topic('/wrench', WRENCH)
        with pytest.raises(ValueError, match='log_time_ns'):
            writer.write('/wrench', b'', 1.5)


@pytest.mark.parametrize('bad', [-1, 1.0, True, np.int64(5), None, '7'])
def test_a_bad_time_or_data_is_refused_and_nothing_is_written(tmp_path, bad):
    with BagWriter(tmp_path / 'b', flush_interval_s=None) as writer:
        writer.add_topic('/wrench', WRENCH)
        if bad is not None:
            with pytest.raises(ValueError, match='log_time_ns must be a non-negative int'):
                writer.write('/wrench', b'x', bad)
            with pytest.raises(ValueError, match='publish_time_ns must be a non-negative int'):
                writer.write('/wrench', b'x', T0_NS, bad)
        for data in ('x', [1], 7):
            with pytest.raises(ValueError, match='data must be bytes'):
                writer.write('/wrench', data, T0_NS)
        assert writer.message_count == 0
        writer.write('/wrench', bytearray(b'ab'), T0_NS)
        writer.write('/wrench', memoryview(b'cd'), T0_NS + 1, T0_NS)
    with open(tmp_path / 'b' / 'b_0.mcap', 'rb') as stream:
        got = [(m.data, m.log_time, m.publish_time, m.sequence)
               for _, _, m in make_reader(stream).iter_messages()]
    assert got == [(b'ab', T0_NS, T0_NS, 0), (b'cd', T0_NS + 1, T0_NS, 1)]


def test_close_after_a_failing_finish_closes_the_file_and_reports(tmp_path):
    writer = BagWriter(tmp_path / 'broken', flush_interval_s=None)
    writer.add_topic('/wrench', WRENCH)
    writer.write('/wrench', serialize_message(wrench_msg(0)), T0_NS)
    writer.flush()
    stream = writer._file

    def finish_fails():  # fault injection: a failure that is not an OSError
        raise RuntimeError('summary could not be built\nsecond line')

    writer._writer.finish = finish_fails
    with pytest.raises(BagError) as info:
        writer.close()
    message = str(info.value)
    assert 'broken_0.mcap' in message and 'RuntimeError' in message
    assert 'repair_bag' in message and '\n' not in message
    assert stream.closed
    assert not (tmp_path / 'broken' / 'metadata.yaml').exists()
    writer.close()  # a second close is a no-op
    assert repair_bag(tmp_path / 'broken').message_count == 1
