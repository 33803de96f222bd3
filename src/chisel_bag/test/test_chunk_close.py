"""Chunks closed in two halves (chisel_bag.chunk_close) against mcap's own one-call close.

The reference is a ``BagWriter`` without ``deferred_io``: it has no closer, and
its chunks are closed by mcap's ``Writer`` (``flush`` or past ``chunk_size``).
The writer under test closes its chunks at the same messages in two halves,
with messages (and a new topic) written between them; the two files must be
the same bytes, and an independent reader (rosbags) reads every message back.
"""

import os
import threading

import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from bag_samples import JOINTS, T0_NS, WRENCH
from chisel_bag import chunk_close
from chisel_bag.errors import BagError
from chisel_bag.writer import BagWriter

TOPICS = (('/wrench', WRENCH), ('/joint_states', JOINTS))


def _messages(n, seed=3):
    """Bytes that compress as recorded CDR does: a fixed layout with varying numbers."""
    rng = np.random.default_rng(seed)
    layout = bytes(range(64))
    return [layout + rng.normal(size=int(rng.integers(4, 20))).tobytes() for _ in range(n)]


def _write(path, *, deferred, compression='zstd', chunk_size=4 * 1024 * 1024,
           close_at=(), finish_after=5, late_topic_at=None):
    """Write 600 messages; close a chunk before each message index in ``close_at``.

    The reference (``deferred=False``) closes with ``flush(sync=False)``; the
    writer under test begins the close there and finishes it ``finish_after``
    messages later (``None``: never; ``close`` or the writer's own close must).
    """
    writer = BagWriter(path, compression=compression, chunk_size=chunk_size,
                       flush_interval_s=None, deferred_io=deferred, custom_data={'k': 'v'})
    for name, type_name in TOPICS:
        writer.add_topic(name, type_name)
    finish_at = set()
    for i, data in enumerate(_messages(600)):
        if i == late_topic_at:
            writer.add_topic('/late', WRENCH)
        if i in close_at:
            if deferred:
                if writer.chunk_close_pending:  # one at a time: the last one first
                    assert writer.finish_chunk_close(wait=True)
                assert writer.begin_chunk_close()
                assert writer.chunk_close_pending
                if finish_after is not None:
                    finish_at.add(i + finish_after)
            else:
                writer.flush(sync=False)
        if i in finish_at:
            assert writer.finish_chunk_close(wait=True)
            assert not writer.chunk_close_pending
        topic = '/late' if late_topic_at is not None and i > late_topic_at and i % 3 == 0 \
            else TOPICS[i % 2][0]
        writer.write(topic, data, T0_NS + 1000 * i)
    writer.close()
    return writer.mcap_path.read_bytes()


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_two_halves_write_the_bytes_of_mcaps_close(tmp_path, compression):
    close_at = (50, 51, 120, 300, 301, 450)
    want = _write(tmp_path / 'want' / 'bag', deferred=False, compression=compression,
                  close_at=close_at, late_topic_at=200)
    got = _write(tmp_path / 'got' / 'bag', deferred=True, compression=compression,
                 close_at=close_at, late_topic_at=200)
    assert got == want
    with Reader(tmp_path / 'got' / 'bag') as reader:
        assert sum(1 for _ in reader.messages()) == 600
        assert len({c.topic for c in reader.connections}) == 3


def test_a_pending_close_is_finished_by_the_writers_own_closes(tmp_path):
    # Never finished by hand: the writer's own close past chunk_size (2 KiB
    # here) and its close() must each write the pending chunk first.
    close_at = (10, 200, 590)
    want = _write(tmp_path / 'want' / 'bag', deferred=False, chunk_size=2048, close_at=close_at)
    got = _write(tmp_path / 'got' / 'bag', deferred=True, chunk_size=2048, close_at=close_at,
                 finish_after=None)
    assert got == want


def test_one_close_pending_at_a_time_and_none_of_an_empty_chunk(tmp_path):
    writer = BagWriter(tmp_path / 'b', flush_interval_s=None, deferred_io=True)
    writer.add_topic('/wrench', WRENCH)
    assert not writer.begin_chunk_close()  # no message yet: mcap writes no chunk either
    assert writer.finish_chunk_close()  # nothing pending
    data = _messages(3)
    writer.write('/wrench', data[0], T0_NS)
    assert writer.begin_chunk_close()
    writer.write('/wrench', data[1], T0_NS + 1)
    assert not writer.begin_chunk_close()  # one at a time
    assert writer.finish_chunk_close(wait=True)
    writer.write('/wrench', data[2], T0_NS + 2)
    writer.close()
    with Reader(tmp_path / 'b') as reader:
        assert [t for _, t, _ in reader.messages()] == [T0_NS, T0_NS + 1, T0_NS + 2]


def test_a_synced_count_waits_for_the_chunk_to_be_written(tmp_path):
    writer = BagWriter(tmp_path / 'b', flush_interval_s=None, deferred_io=True)
    writer.add_topic('/wrench', WRENCH)
    for i, data in enumerate(_messages(4)):
        writer.write('/wrench', data, T0_NS + i)
    assert writer.begin_chunk_close()
    writer.sync()
    assert writer.flushed_message_count == 0  # begun, not yet in the file
    assert writer.finish_chunk_close(wait=True)
    writer.sync()
    assert writer.flushed_message_count == 4
    writer.close()


def test_a_failed_compression_is_a_bag_error_and_the_bag_is_left_for_repair(
        tmp_path, monkeypatch):
    def broken(compression, data):
        raise MemoryError('no memory for the chunk')
    monkeypatch.setattr(chunk_close, '_compress', broken)
    writer = BagWriter(tmp_path / 'b', flush_interval_s=None, deferred_io=True)
    writer.add_topic('/wrench', WRENCH)
    writer.write('/wrench', _messages(1)[0], T0_NS)
    assert writer.begin_chunk_close()
    with pytest.raises(BagError, match='no memory for the chunk'):
        writer.finish_chunk_close(wait=True)
    with pytest.raises(BagError, match='repair_bag'):
        writer.close()
    assert not [t for t in threading.enumerate() if t.name == 'bag_compress']


def test_without_deferred_io_the_close_is_made_in_one_call(tmp_path):
    writer = BagWriter(tmp_path / 'b', flush_interval_s=None)
    writer.add_topic('/wrench', WRENCH)
    writer.write('/wrench', _messages(1)[0], T0_NS)
    assert writer.begin_chunk_close() and not writer.chunk_close_pending
    assert not [t for t in threading.enumerate() if t.name == 'bag_compress']
    writer.close()


def _compressor_priority(path):
    """Begin a close from a thread at SCHED_FIFO 20; return the compressing thread's."""
    seen = {}

    def loop():
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(20))
        writer = BagWriter(path, flush_interval_s=None, deferred_io=True)
        writer.add_topic('/wrench', WRENCH)
        writer.write('/wrench', _messages(1)[0], T0_NS)
        writer.begin_chunk_close()
        writer.finish_chunk_close(wait=True)
        thread = next(t for t in threading.enumerate() if t.name == 'bag_compress')
        seen['policy'] = os.sched_getscheduler(thread.native_id)
        seen['priority'] = os.sched_getparam(thread.native_id).sched_priority
        writer.close()

    worker = threading.Thread(target=loop)
    worker.start()
    worker.join()
    return seen


def test_the_compressing_thread_runs_one_priority_below_the_loop(tmp_path):
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except PermissionError:
        pytest.skip('SCHED_FIFO not permitted here (the thread keeps normal scheduling)')
    assert _compressor_priority(tmp_path / 'b') == {'policy': os.SCHED_FIFO, 'priority': 19}
