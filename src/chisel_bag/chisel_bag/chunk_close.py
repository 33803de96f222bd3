"""Close an MCAP writer's chunk in two halves, its compression on another thread.

``mcap.writer.Writer`` closes a chunk in one call: it compresses the chunk's
records (zstd: ~80 us for 32 KiB), builds the chunk record, writes it, the
chunk's message indexes and its chunk index. On a control loop's thread that
call is a missed deadline when the loop has no idle time for it (the recorder
at 2 kHz: docs/graph.md, "Where the recorder runs"). :class:`ChunkCloser`
splits it:

- :meth:`~ChunkCloser.begin` (the loop's thread, a few microseconds): takes the
  chunk's records, times and message indexes from the writer's chunk builder,
  empties the builder for the next messages, and hands the records to a
  thread that compresses them and computes their CRC (python-zstandard, lz4
  and zlib release the GIL while they work, so the loop runs meanwhile);
- :meth:`~ChunkCloser.finish` (the loop's thread, when that is done): writes the
  chunk record, its message indexes and its chunk index, in mcap's order.

The file is byte for byte the one ``Writer`` writes when its chunks close at
the same messages (tested): the same compressed bytes, and nothing reaches the
writer's stream between the halves (schemas and channels go into the next
chunk, as they would; a close the writer does itself, in ``flush``,
``finish`` or past its ``chunk_size``, first finishes the pending one). One
chunk is pending at a time. It works on mcap 1.6's private attributes;
:func:`available` says whether a writer has them (without them, the writer
closes its chunks itself, in one call).
"""

import os
import queue
import threading
import zlib

import lz4.frame
import zstandard
from mcap.records import Chunk, ChunkIndex
from mcap.writer import CompressionType, IndexType

__all__ = ['ChunkCloser', 'available']

#: mcap 1.6's private ``Writer`` attributes the two halves work on.
_ATTRIBUTES = ('_Writer__chunk_builder', '_Writer__statistics', '_Writer__stream',
               '_Writer__record_builder', '_Writer__chunk_indices', '_Writer__index_types',
               '_Writer__compression', '_Writer__enable_crcs', '_Writer__flush',
               '_Writer__finalize_chunk')


def available(writer):
    """Return whether ``writer`` has the attributes :class:`ChunkCloser` works on."""
    return all(hasattr(writer, a) for a in _ATTRIBUTES)


def _compress(compression, data):
    """Return ``(name, compressed bytes)`` as ``Writer.__finalize_chunk`` compresses."""
    if compression == CompressionType.ZSTD:
        return 'zstd', zstandard.compress(data)
    if compression == CompressionType.LZ4:
        return 'lz4', lz4.frame.compress(data)
    return '', data


class _Pending:
    """A chunk between the halves: what the builder held, and the thread's result."""

    __slots__ = ('data', 'start', 'end', 'indices', 'compression', 'compressed', 'crc',
                 'error', 'done')

    def __init__(self, data, start, end, indices):
        self.data, self.start, self.end, self.indices = data, start, end, indices
        self.compression = self.compressed = self.error = None
        self.crc = 0
        self.done = threading.Event()


class ChunkCloser:
    """Close ``writer``'s chunks in two halves (:meth:`begin`, :meth:`finish`).

    Parameters
    ----------
    writer : mcap.writer.Writer
        A chunking writer with mcap 1.6's attributes (:func:`available`). The
        closer takes over its own chunk closes, so that each first finishes
        a pending one: construct it before anything caches the writer's
        ``_Writer__finalize_chunk``.

    The compressing thread starts with the first :meth:`begin`, in that
    caller's scheduling (a realtime loop's SCHED_FIFO), and lowers itself one
    priority below it where permitted, so the loop preempts it on a shared CPU;
    :meth:`stop` ends it.
    """

    def __init__(self, writer):
        if not available(writer):
            raise ValueError('this mcap Writer lacks the attributes ChunkCloser works on')
        self._writer = writer
        self._builder = writer._Writer__chunk_builder
        self._closes_itself = writer._Writer__finalize_chunk
        # Every close the writer makes itself goes through close_now from here on.
        writer._Writer__finalize_chunk = self.close_now
        self._jobs = queue.SimpleQueue()
        self._thread = None
        self._pending = None

    @property
    def pending(self):
        """bool: Whether a chunk was begun and not yet finished."""
        return self._pending is not None

    @property
    def ready(self):
        """bool: Whether the pending chunk is compressed (:meth:`finish` will not wait)."""
        return self._pending is not None and self._pending.done.is_set()

    def begin(self):
        """Take the current chunk and start compressing it; return whether one was taken.

        Nothing is taken while a chunk is pending or when the current chunk
        holds no message (``Writer`` writes no chunk then either).
        """
        builder = self._builder
        if self._pending is not None or not builder or builder.num_messages == 0:
            return False
        self._writer._Writer__statistics.chunk_count += 1
        indices, builder.message_indices = builder.message_indices, {}
        pending = _Pending(builder.end(), builder.message_start_time,
                           builder.message_end_time, indices)
        builder.reset()
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name='bag_compress', daemon=True)
            self._thread.start()
        self._pending = pending
        self._jobs.put(pending)
        return True

    def finish(self, wait=False):
        """Write the pending chunk if it is compressed (or, with ``wait``, once it is).

        Returns whether no chunk is pending now. Raises what compressing it
        raised, and what the writer's stream raises.
        """
        pending = self._pending
        if pending is None:
            return True
        if not pending.done.is_set():
            if not wait:
                return False
            pending.done.wait()
        self._pending = None
        if pending.error is not None:
            raise pending.error
        self._write(pending)
        return True

    def close_now(self):
        """Close the current chunk in one call, after the pending one (the writer's own)."""
        self.finish(wait=True)
        self._closes_itself()

    def stop(self, write=True):
        """Finish the pending chunk (or, without ``write``, drop it); end the thread."""
        try:
            if write:
                self.finish(wait=True)
            self._pending = None
        finally:
            if self._thread is not None:
                self._jobs.put(None)
                self._thread.join()
                self._thread = None

    def _run(self):
        _lower_priority()
        writer = self._writer
        compression, crcs = writer._Writer__compression, writer._Writer__enable_crcs
        while True:
            pending = self._jobs.get()
            if pending is None:
                return
            try:
                pending.compression, pending.compressed = _compress(compression, pending.data)
                pending.crc = zlib.crc32(pending.data) if crcs else 0
            except Exception as error:  # noqa: BLE001 - raised again in finish
                pending.error = error
            pending.done.set()

    def _write(self, pending):
        """Write the chunk, its message indexes and its chunk index as mcap 1.6 does."""
        writer = self._writer
        flush, stream = writer._Writer__flush, writer._Writer__stream
        records = writer._Writer__record_builder
        chunk = Chunk(compression=pending.compression, data=pending.compressed,
                      message_start_time=pending.start, message_end_time=pending.end,
                      uncompressed_crc=pending.crc, uncompressed_size=len(pending.data))
        flush()
        chunk_start = stream.tell()
        chunk.write(records)
        index = ChunkIndex(
            message_start_time=chunk.message_start_time, message_end_time=chunk.message_end_time,
            chunk_start_offset=chunk_start, chunk_length=records.count,
            message_index_offsets={}, message_index_length=0, compression=chunk.compression,
            compressed_size=len(pending.compressed), uncompressed_size=chunk.uncompressed_size)
        flush()
        indexes_start = stream.tell()
        if writer._Writer__index_types & IndexType.MESSAGE:
            for channel_id, message_index in pending.indices.items():
                index.message_index_offsets[channel_id] = indexes_start + records.count
                message_index.write(records)  # mcap_batch._PackedMessageIndex: one struct
        index.message_index_length = records.count
        flush()
        writer._Writer__chunk_indices.append(index)


def _lower_priority():
    """Run the calling thread one SCHED_FIFO priority below what it inherited, if it can."""
    try:
        if os.sched_getscheduler(0) != os.SCHED_FIFO:
            return
        priority = os.sched_getparam(0).sched_priority
        if priority > 1:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority - 1))
    except (AttributeError, OSError):
        pass  # not Linux, or not permitted: the inherited scheduling
