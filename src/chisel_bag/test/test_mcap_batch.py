"""Writing in bulk, and one at a time, against mcap's own ``add_message``.

The reference is mcap's ``Writer.add_message``, one message at a time, on a
plain writer: :func:`add_messages` (the batches) and :class:`MessageAppender`
(what :meth:`BagWriter.write` calls) must write the same file byte for byte.
Through :class:`BagWriter`, ``write`` and ``write_many`` must write the same
files, and mcap's reader must read back every message as it was given.
"""

import io
import zlib

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from chisel_bag.mcap_batch import add_messages, add_messages_each, in_bulk, MessageAppender
from chisel_bag.writer import BagWriter

TOPICS = {'/wrench': 'geometry_msgs/msg/WrenchStamped',
          '/joint_states': 'sensor_msgs/msg/JointState',
          '/command': 'sensor_msgs/msg/JointState'}
T0_NS = 1_700_000_000_000_000_000


def _messages(n, seed=0):
    """``(topic, data, log_time, publish_time)``: the topics interleaved, sizes varying."""
    names = list(TOPICS)[::-1]  # not the order of registration: the dicts' order counts
    out = []
    for i in range(n):
        data = zlib.crc32(bytes([seed, i % 251])).to_bytes(4, 'little') * (1 + (i * 7) % 23)
        t = T0_NS + (i // len(names)) * 1_000_000
        out.append((names[i % len(names)], data, t, t - (i % 5)))
    return out


def _bag(directory, messages, batches, **options):
    """Write ``messages``: ``batches`` sizes through write_many, 1 meaning write()."""
    with BagWriter(directory / 'bag', flush_interval_s=None, **options) as writer:
        for name, type_name in TOPICS.items():
            writer.add_topic(name, type_name)
        start = 0
        for size in batches:
            part = messages[start:start + size]
            start += size
            if size == 1:
                writer.write(*part[0])
            else:
                topic, data, log, publish = zip(*part) if part else ((), (), (), ())
                writer.write_many(list(topic), list(data), list(log), list(publish))
        assert start == len(messages)
        assert writer.message_count == len(messages)
    return directory / 'bag'


def _read(bag):
    with open(bag / 'bag_0.mcap', 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True)
        return [(c.topic, m.data, m.log_time, m.publish_time, m.sequence)
                for _, c, m in reader.iter_messages(log_time_order=False)]


@pytest.mark.parametrize('chunk_size, compression', [
    (1, 'zstd'), (700, 'zstd'), (4096, 'lz4'), (4096, 'none'), (768 * 1024, 'zstd')])
def test_write_many_writes_the_file_write_does(tmp_path, chunk_size, compression):
    messages = _messages(1500)
    options = dict(chunk_size=chunk_size, compression=compression)
    reference = _bag(tmp_path / 'each', messages, [1] * len(messages), **options)
    batched = _bag(tmp_path / 'many', messages, [len(messages)], **options)
    # Batches across chunk boundaries, single writes in between, an empty batch.
    mixed = _bag(tmp_path / 'mixed', messages, [1, 700, 0, 1, 1, 97, 700], **options)
    want = (reference / 'bag_0.mcap').read_bytes()
    for bag in (batched, mixed):
        assert (bag / 'bag_0.mcap').read_bytes() == want
        assert (bag / 'metadata.yaml').read_bytes() == (reference / 'metadata.yaml').read_bytes()
    sequences = {}
    expected = []
    for topic, data, log, publish in messages:
        expected.append((topic, data, log, publish, sequences.get(topic, 0)))
        sequences[topic] = sequences.get(topic, 0) + 1
    assert _read(batched) == expected


def test_one_topic_for_every_message(tmp_path):
    messages = [('/wrench', bytes([i]) * 40, T0_NS + i, T0_NS + i) for i in range(50)]
    reference = _bag(tmp_path / 'each', messages, [1] * 50, chunk_size=512)
    with BagWriter(tmp_path / 'one' / 'bag', flush_interval_s=None, chunk_size=512) as writer:
        for name, type_name in TOPICS.items():
            writer.add_topic(name, type_name)
        writer.write_many('/wrench', [m[1] for m in messages], [m[2] for m in messages])
    assert (tmp_path / 'one' / 'bag' / 'bag_0.mcap').read_bytes() == (
        reference / 'bag_0.mcap').read_bytes()


def _raw_mcap(add, messages, chunk_size):
    stream = io.BytesIO()
    writer = Writer(stream, chunk_size=chunk_size)
    writer.start()
    schema = writer.register_schema('s', 'ros2msg', b'')
    channels = {t: writer.register_channel(t, 'cdr', schema) for t in TOPICS}
    topic, data, log, publish = zip(*messages)
    add(writer, [channels[t] for t in topic], list(range(len(data))), list(data),
        list(log), list(publish))
    writer.finish()
    return stream.getvalue()


def test_add_messages_equals_add_message_on_a_plain_writer():
    assert in_bulk(Writer(io.BytesIO()))  # the installed mcap: the bulk path is tested
    messages = _messages(900, seed=3)
    for chunk_size in (1, 1000, 1 << 20):
        assert _raw_mcap(add_messages, messages, chunk_size) == _raw_mcap(
            add_messages_each, messages, chunk_size)


def _add_one_by_one(writer, channel_ids, sequences, datas, log_times, publish_times):
    add = MessageAppender(writer).add
    for args in zip(channel_ids, sequences, datas, log_times, publish_times, strict=True):
        add(*args)


def test_one_message_at_a_time_equals_add_message_on_a_plain_writer():
    messages = _messages(900, seed=5)
    for chunk_size in (1, 1000, 1 << 20):
        assert _raw_mcap(_add_one_by_one, messages, chunk_size) == _raw_mcap(
            add_messages_each, messages, chunk_size)


def test_write_many_refuses_bad_input(tmp_path):
    with BagWriter(tmp_path / 'bag', flush_interval_s=None) as writer:
        writer.add_topic('/wrench', TOPICS['/wrench'])
        with pytest.raises(ValueError, match='unknown topic'):
            writer.write_many('/other', [b'x'], [1])
        with pytest.raises(ValueError, match='non-negative ints'):
            writer.write_many('/wrench', [b'x'], [-1])
        with pytest.raises(ValueError, match='non-negative ints'):
            writer.write_many('/wrench', [b'x'], [1.0])
        with pytest.raises(ValueError, match='1 log_times_ns for 2'):
            writer.write_many('/wrench', [b'x', b'y'], [1])
        with pytest.raises(ValueError, match='2 topics for 1'):
            writer.write_many(['/wrench', '/wrench'], [b'x'], [1])
        with pytest.raises(ValueError, match='must be bytes'):
            writer.write_many('/wrench', ['x'], [1])
        assert writer.message_count == 0
        writer.write_many('/wrench', [bytearray(b'x'), memoryview(b'y')], [1, 2])
        assert writer.message_count == 2
    assert [m[1] for m in _read(tmp_path / 'bag')] == [b'x', b'y']
