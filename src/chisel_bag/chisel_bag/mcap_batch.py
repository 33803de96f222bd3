"""Many messages into an ``mcap.writer.Writer`` at once, in the bytes of one ``add_message`` each.

``Writer.add_message`` builds a ``Message`` record object and writes it field
by field: ~20 us a message, most of a simulated run's bag-writing time.
:func:`add_messages` writes the same message records, the same chunks (closed
at the same message: the first whose record takes the chunk past
``chunk_size``), message indexes and statistics, but packs the records' headers
with one numpy structured array and appends each chunk's records in one write.
It works on the writer's chunk builder and statistics (mcap 1.6's private
attributes); a writer without them gets one ``add_message`` per message, the
same file, slower. :class:`MessageAppender` is the same for one message at a
time (the recorder's realtime path): the record packed with one ``struct``
call, about a fifth of ``add_message``'s time.
"""

from itertools import chain
import struct

import numpy as np
from mcap.opcode import Opcode
from mcap.records import MessageIndex

__all__ = ['add_messages', 'add_messages_each', 'in_bulk', 'MessageAppender']

#: Opcode, record length, channel id, sequence, log time, publish time.
_MESSAGE_HEADER = np.dtype([('opcode', 'u1'), ('length', '<u8'), ('channel_id', '<u2'),
                            ('sequence', '<u4'), ('log_time', '<u8'), ('publish_time', '<u8')])
_PREFIX = 9  # opcode and record length, before the record's content

#: The private attributes of ``mcap.writer.Writer`` (mcap 1.6) this module works on.
_BUILDER, _STATISTICS = '_Writer__chunk_builder', '_Writer__statistics'
_CHUNK_SIZE, _FINALIZE = '_Writer__chunk_size', '_Writer__finalize_chunk'


class _PackedMessageIndex(MessageIndex):
    """A ``MessageIndex`` whose entries are written in one call (the same bytes).

    One ``struct.pack`` of the (log time, offset) pairs: a chunk's index of 16
    entries in 2.5 us, against 5.2 us through a numpy array (300 entries: 18
    against 44 us); at 2 kHz the recorder closes about 80 chunks a second in
    the loop, each with an index per topic (docs/results.md, "Where 2 kHz's
    missed ticks come from").
    """

    def write(self, stream):
        n = len(self.records)
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(n * 16)
        stream.write(struct.pack(f'<{2 * n}Q', *chain.from_iterable(self.records)))
        stream.finish_record()


#: The header of ``_MESSAGE_HEADER`` as one ``struct`` (little-endian, no padding).
_HEADER = struct.Struct('<BQHIQQ')


def in_bulk(writer):
    """Return whether :func:`add_messages` writes to ``writer`` in bulk (mcap 1.6's attributes)."""
    return all(hasattr(writer, a) for a in (_BUILDER, _STATISTICS, _CHUNK_SIZE, _FINALIZE))


def add_messages_each(writer, channel_ids, sequences, datas, log_times, publish_times):
    """Add the messages with one ``writer.add_message`` each (the reference path)."""
    for args in zip(channel_ids, log_times, datas, publish_times, sequences, strict=True):
        writer.add_message(*args)


def add_messages(writer, channel_ids, sequences, datas, log_times, publish_times):
    """Add messages to ``writer`` in order, as one ``add_message`` each would.

    Parameters
    ----------
    writer : mcap.writer.Writer
        A started, chunking writer.
    channel_ids, sequences : sequence of int
        Per message.
    datas : sequence of bytes
    log_times, publish_times : sequence of int
        Per message [ns], non-negative.
    """
    if not in_bulk(writer):
        add_messages_each(writer, channel_ids, sequences, datas, log_times, publish_times)
        return
    builder = getattr(writer, _BUILDER)
    n = len(datas)
    headers = np.empty(n, dtype=_MESSAGE_HEADER)
    headers['opcode'] = Opcode.MESSAGE
    sizes = np.fromiter(map(len, datas), dtype=np.int64, count=n)
    headers['length'] = sizes + (_MESSAGE_HEADER.itemsize - _PREFIX)
    headers['channel_id'] = channel_ids
    headers['sequence'] = sequences
    headers['log_time'] = log_times
    headers['publish_time'] = publish_times
    sizes += _MESSAGE_HEADER.itemsize
    ends = np.cumsum(sizes)  # end of message i's record, counted from the batch's start
    raw = headers.tobytes()
    step = _MESSAGE_HEADER.itemsize
    chunk_size = getattr(writer, _CHUNK_SIZE)
    start = 0
    while start < n:
        count = builder.count
        base = int(ends[start - 1]) if start else 0
        # The chunk closes after the first message that takes it past chunk_size.
        last = max(int(np.searchsorted(ends, chunk_size - count + base, side='right')), start)
        stop = min(last + 1, n)
        _append(writer, builder, raw[start * step:stop * step], datas[start:stop],
                headers['channel_id'][start:stop], headers['log_time'][start:stop],
                ends[start:stop] - sizes[start:stop] - base + count)
        if last < n:
            getattr(writer, _FINALIZE)()
        start = stop


def _append(writer, builder, raw_headers, datas, channel_ids, log_times, offsets):
    """Append one chunk's share of the batch to the chunk builder and the statistics."""
    step = _MESSAGE_HEADER.itemsize
    parts = [None] * (2 * len(datas))
    parts[0::2] = [raw_headers[i:i + step] for i in range(0, len(raw_headers), step)]
    parts[1::2] = datas
    builder.record_writer.write(b''.join(parts))
    # Per channel, in the order the channels first appear: the order of the
    # builder's and the statistics' dicts, which are written in that order.
    channels, first, counts = np.unique(channel_ids, return_index=True, return_counts=True)
    order = np.argsort(first, kind='stable')
    indices = builder.message_indices
    for k in order:
        channel_id, mine = int(channels[k]), channel_ids == channels[k]
        index = indices.get(channel_id)
        if not index:
            index = indices[channel_id] = _PackedMessageIndex(channel_id=channel_id,
                                                              records=[])
        index.records.extend(zip(log_times[mine].tolist(), offsets[mine].tolist()))
    low, high = int(log_times.min()), int(log_times.max())
    statistics = getattr(writer, _STATISTICS)
    _widen(builder, builder.num_messages == 0, low, high)
    _widen(statistics, statistics.message_count == 0, low, high)
    builder.num_messages += len(datas)
    statistics.message_count += len(datas)
    for channel_id, number in zip(channels[order].tolist(), counts[order].tolist()):
        statistics.channel_message_counts[channel_id] += number


def _widen(counter, empty, low, high):
    """Widen the message time span of ``counter`` (a chunk builder or the statistics)."""
    counter.message_start_time = low if empty else min(counter.message_start_time, low)
    counter.message_end_time = max(counter.message_end_time, high)


class MessageAppender:
    """``writer.add_message`` one message at a time, in the bytes it writes, faster.

    The statistics, the chunk's message index and times, the record (its
    header packed in one call) and the chunk's close past ``chunk_size``, in
    ``Writer.add_message``'s order. A writer without mcap 1.6's attributes
    (:func:`in_bulk`) gets its own ``add_message``.
    """

    def __init__(self, writer):
        self._writer = writer
        self._bulk = in_bulk(writer)
        if self._bulk:
            self._builder = getattr(writer, _BUILDER)
            self._statistics = getattr(writer, _STATISTICS)
            self._chunk_size = getattr(writer, _CHUNK_SIZE)
            self._finalize = getattr(writer, _FINALIZE)

    def add(self, channel_id, sequence, data, log_time, publish_time):
        """Add one message (``data`` bytes; times non-negative ints [ns])."""
        if not self._bulk:
            self._writer.add_message(channel_id, log_time, data, publish_time, sequence)
            return
        stats = self._statistics
        _widen(stats, stats.message_count == 0, log_time, log_time)
        stats.channel_message_counts[channel_id] += 1
        stats.message_count += 1
        builder = self._builder
        _widen(builder, builder.num_messages == 0, log_time, log_time)
        index = builder.message_indices.get(channel_id)
        if not index:
            index = builder.message_indices[channel_id] = _PackedMessageIndex(
                channel_id=channel_id, records=[])
        records = builder.record_writer
        index.records.append((log_time, records.count))
        builder.num_messages += 1
        records.write(_HEADER.pack(Opcode.MESSAGE, len(data) + _HEADER.size - _PREFIX,
                                   channel_id, sequence, log_time, publish_time))
        records.write(data)
        if records.count > self._chunk_size:
            self._finalize()
