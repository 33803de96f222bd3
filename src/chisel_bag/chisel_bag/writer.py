"""The bag writer: a rosbag2-compatible MCAP bag written in pure Python (no rclpy).

:class:`BagWriter` writes what rosbag2 Jazzy's MCAP storage plugin writes:
profile ``ros2``, schema encoding ``ros2msg`` carrying the full concatenated
message definition, message encoding ``cdr``, per-channel ``offered_qos_profiles``
and ``topic_type_hash`` metadata, a ``rosbag2`` metadata record holding the
serialized bag metadata, chunked and indexed with a summary section. Such bags
open in ``ros2 bag info/play``, Foxglove and the ``rosbags`` reader. It takes
serialized bytes (as ``rclpy.serialization.serialize_message`` produces them)
and plain QoS profiles (:mod:`chisel_bag.qos`).

Crash safety: the writer closes the current chunk and flushes and fsyncs the file
at most every ``flush_interval_s``; after a SIGKILL,
:func:`~chisel_bag.repair.repair_bag` recovers every complete chunk and writes the
summary and ``metadata.yaml`` that the killed writer never wrote; everything it
needs (types, QoS, hashes) is in the channel and schema records of the chunks
already on disk.
"""

import math
import os
import threading
import time
from pathlib import Path

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.writer import CompressionType, IndexType, Writer

from .chunk_close import available as _closes_in_halves, ChunkCloser
from .definitions import message_definition, split_type_name, type_description_hash
from .errors import BagError
from .mcap_batch import add_messages, MessageAppender
from .metadata import (CUSTOM_DATA_RECORD, DEFAULT_CHUNK_SIZE, LIBRARY, MCAP_PROFILE,
                       SCHEMA_ENCODING, SERIALIZATION_FORMAT, TopicStats, add_rosbag2_record,
                       bag_metadata, write_metadata_yaml)
from .qos import default_qos_profile, normalize_qos, qos_yaml

__all__ = ['COMPRESSION', 'BagWriter']

#: Chunk compressions by name; all three are read by rosbag2, Foxglove and rosbags.
COMPRESSION = {
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
    'none': CompressionType.NONE,
}


class _DeferredFile:
    """A write-only file for a control loop: writes go to memory, ``drain`` does the I/O.

    The MCAP writer writes and asks ``tell()`` as with a file; the bytes reach
    the file only when another thread calls :meth:`drain` (the recorder's sync
    thread, once a second, then ``fsync``): a ``write()`` into a page the
    kernel is writing back can wait for the disk (measured: a 50 ms stall of
    the loop once every few runs).
    """

    def __init__(self, raw):
        self._raw = raw
        self._pos = raw.tell()
        self._chunks = []
        self._swap = threading.Lock()
        self._io = threading.Lock()
        self._error = None

    def write(self, data):
        """Queue ``data``; return its length."""
        data = bytes(data)
        with self._swap:
            self._chunks.append(data)
            self._pos += len(data)
        return len(data)

    def tell(self):
        """Return the position after everything written so far."""
        return self._pos

    def flush(self):
        """Do nothing: the bytes reach the file in :meth:`drain`."""

    def drain(self):
        """Write everything queued to the file (in the calling thread).

        After a failed write nothing more is written (the error is raised
        again): bytes appended after a gap would only be damage for
        :func:`~chisel_bag.repair.repair_bag` to skip.
        """
        with self._io:
            with self._swap:
                chunks, self._chunks = self._chunks, []
            if self._error is not None:
                raise self._error
            try:
                for data in chunks:
                    self._raw.write(data)
                self._raw.flush()
            except OSError as error:
                self._error = error
                raise

    def fileno(self):
        """Return the file's descriptor."""
        return self._raw.fileno()

    def close(self):
        """Drain, then close the file."""
        try:
            self.drain()
        finally:
            self._raw.close()


class _RecordBytes:
    """Records already serialized: ``write`` appends their bytes (as a record does)."""

    __slots__ = ('data',)

    def __init__(self, data):
        self.data = data

    def write(self, stream):
        stream.write(self.data)


class _CompactChunkIndexes:
    """The chunk index of a file being written, kept as the bytes of its records.

    mcap's ``Writer`` keeps one ``ChunkIndex`` object per chunk (with a dict of
    message index offsets per channel) until ``finish`` writes the summary:
    about 0.9 KB a chunk, 2.2 MB a minute for the recorder's ~40 chunks a second
    (``chisel soak`` saw the container grow by 22 MB in 9 minutes). Serialized
    at ``append`` into one buffer they are ~0.15 KB a chunk (0.4 MB a minute),
    and ``finish`` writes exactly these bytes. It stands in for that list.
    """

    def __init__(self):
        self._data = bytearray()
        self._count = 0
        self._builder = RecordBuilder()

    def append(self, index):
        """Serialize ``index`` (a ``ChunkIndex``) and keep its bytes."""
        index.write(self._builder)
        self._data += self._builder.end()
        self._count += 1

    def __iter__(self):
        return iter([_RecordBytes(bytes(self._data))] if self._count else [])

    def __len__(self):
        return self._count


#: The private attribute of ``mcap.writer.Writer`` (mcap 1.6) holding its chunk index.
_WRITER_CHUNK_INDEXES = '_Writer__chunk_indices'


def _compact_chunk_index(writer):
    """Give ``writer`` a :class:`_CompactChunkIndexes` (if this mcap has that list)."""
    if isinstance(getattr(writer, _WRITER_CHUNK_INDEXES, None), list) \
            and not getattr(writer, _WRITER_CHUNK_INDEXES):
        setattr(writer, _WRITER_CHUNK_INDEXES, _CompactChunkIndexes())


class BagWriter:
    """Write a rosbag2 (Jazzy, MCAP storage) bag directory.

    Lifecycle: construct (creates the directory and the ``.mcap`` file), call
    :meth:`add_topic` for each topic, :meth:`write` serialized messages, then
    :meth:`close` (or use it as a context manager), which finalizes the MCAP file
    and writes ``metadata.yaml``. Calls are serialized by a lock, so executor
    callbacks on several threads may write.

    Parameters
    ----------
    bag_dir : str or os.PathLike
        Bag directory to create. It may exist if it is empty. The MCAP file is
        ``<bag_dir>/<name>_0.mcap`` with ``name`` the directory's name.
    chunk_size : int, optional
        Uncompressed chunk size in bytes at which a chunk is closed.
    flush_interval_s : float or None, optional
        At a :meth:`write` at least this long (``time.monotonic``) after the last
        flush, the current chunk is closed and the file flushed and fsynced, so a
        SIGKILL loses at most this interval of data. ``None`` flushes only on
        :meth:`flush` and :meth:`close`.
    compression : {'zstd', 'lz4', 'none'}, optional
        Chunk compression; all three are read by rosbag2, Foxglove and rosbags.
    custom_data : dict of str to str, optional
        Written as rosbag2's ``custom_data`` in ``metadata.yaml`` and the
        ``rosbag2`` record at close (run facts: controller, scenario...), and
        as a ``chisel_custom_data`` metadata record right after the header, so
        that :func:`~chisel_bag.repair.repair_bag` restores it after a crash.
    deferred_io : bool, optional
        Keep what is written in memory until :meth:`sync` (or :meth:`close`)
        writes and fsyncs it, so that :meth:`write` and ``flush(sync=False)``
        never touch the disk: for a writer on a control loop's thread with
        :meth:`sync` on another (the recorder). ``flush_interval_s`` should
        then be None. Such a writer can also close a chunk in two halves,
        its compression on another thread (:meth:`begin_chunk_close`).

    Raises
    ------
    ValueError
        If ``bag_dir`` exists and is not an empty directory, or an argument is invalid.
    BagError
        If the directory or file cannot be created.
    """

    def __init__(self, bag_dir, *, chunk_size=DEFAULT_CHUNK_SIZE, flush_interval_s=1.0,
                 compression='zstd', custom_data=None, deferred_io=False):
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
            raise ValueError(f'chunk_size must be a positive int, got {chunk_size!r}')
        if flush_interval_s is not None and not (
                isinstance(flush_interval_s, (int, float))
                and math.isfinite(flush_interval_s) and flush_interval_s > 0):
            raise ValueError(
                f'flush_interval_s must be a positive number or None, got {flush_interval_s!r}')
        if compression not in COMPRESSION:
            raise ValueError(
                f'compression must be one of {sorted(COMPRESSION)}, got {compression!r}')
        if custom_data is not None and not all(
                isinstance(k, str) and isinstance(v, str) for k, v in custom_data.items()):
            raise ValueError('custom_data must map str to str')
        self.custom_data_of = dict(custom_data or {})
        self._bag_dir = Path(bag_dir)
        if self._bag_dir.exists() and (
                not self._bag_dir.is_dir() or any(self._bag_dir.iterdir())):
            raise ValueError(f'bag directory {self._bag_dir} already exists and is not empty')
        self._mcap_path = self._bag_dir / f'{self._bag_dir.name}_0.mcap'
        self._flush_interval_s = flush_interval_s
        self._lock = threading.Lock()
        self._topics = {}
        self._channel_ids = {}
        self._schema_ids = {}
        self._sequences = {}
        self._message_count = 0
        self._flushed_message_count = 0
        self._unsynced_count = 0
        self._start_ns = None
        self._end_ns = None
        self._closed = False
        self._failed = None
        try:
            self._bag_dir.mkdir(parents=True, exist_ok=True)
            self._file = open(self._mcap_path, 'xb')
        except OSError as error:
            raise BagError(f'cannot create bag {self._mcap_path}: {error}') from error
        if deferred_io:
            self._file = _DeferredFile(self._file)
        try:
            self._writer = Writer(
                self._file, chunk_size=chunk_size, compression=COMPRESSION[compression],
                index_types=IndexType.ALL, repeat_channels=True, repeat_schemas=True,
                use_chunking=True, use_statistics=True, use_summary_offsets=True,
                enable_crcs=True)
            _compact_chunk_index(self._writer)
            # Before the appender caches the writer's chunk close (the closer wraps it).
            self._closer = ChunkCloser(self._writer) \
                if deferred_io and _closes_in_halves(self._writer) else None
            self._closing_count = 0
            self._append = MessageAppender(self._writer).add
            self._writer.start(profile=MCAP_PROFILE, library=LIBRARY)
            if self.custom_data_of:
                # Also up front, so that a repaired bag keeps the run facts.
                self._writer.add_metadata(CUSTOM_DATA_RECORD, self.custom_data_of)
        except OSError as error:
            self._file.close()
            raise BagError(f'cannot write bag {self._mcap_path}: {error}') from error
        self._last_flush = time.monotonic()

    @property
    def bag_dir(self):
        """pathlib.Path: The bag directory."""
        return self._bag_dir

    @property
    def mcap_path(self):
        """pathlib.Path: The MCAP file inside the bag directory."""
        return self._mcap_path

    @property
    def message_count(self):
        """int: Messages written so far."""
        return self._message_count

    @property
    def flushed_message_count(self):
        """int: Messages known to be on disk (flushed and fsynced)."""
        return self._flushed_message_count

    def add_topic(self, name, type_name, *, qos_profiles=None, type_hash=None):
        """Register a topic before writing messages on it.

        Parameters
        ----------
        name : str
            Topic name, e.g. ``'/wrench'``.
        type_name : str
            ``'pkg/msg/Type'``; its ``.msg`` files must be installed.
        qos_profiles : sequence of dict, optional
            Offered QoS of the recorded publishers in the plain form of
            :func:`~chisel_bag.qos.normalize_qos` (missing keys take the default).
            By default one :func:`~chisel_bag.qos.default_qos_profile`.
        type_hash : str, optional
            ``RIHS01_...`` hash; by default
            :func:`~chisel_bag.definitions.type_description_hash`.

        Raises
        ------
        ValueError
            If the topic exists, the type is unknown, or a QoS profile is invalid.
        """
        if not isinstance(name, str) or not name:
            raise ValueError(f'topic name must be a non-empty string, got {name!r}')
        package, namespace, short = split_type_name(type_name)
        if f'{package}/{namespace}/{short}' != type_name:
            raise ValueError(f"type name {type_name!r} must be of the form 'pkg/msg/Type'")
        definition = message_definition(type_name)
        if type_hash is None:
            type_hash = type_description_hash(type_name)
        elif not isinstance(type_hash, str):
            raise ValueError(f'type_hash must be a string, got {type_hash!r}')
        profiles = [normalize_qos(p) for p in (
            [default_qos_profile()] if qos_profiles is None else qos_profiles)]
        with self._lock:
            self._check_open()
            if name in self._topics:
                raise ValueError(f'topic {name!r} was already added')
            try:
                schema_id = self._schema_ids.get(type_name)
                if schema_id is None:
                    schema_id = self._writer.register_schema(
                        type_name, SCHEMA_ENCODING, definition.encode('utf-8'))
                    self._schema_ids[type_name] = schema_id
                self._channel_ids[name] = self._writer.register_channel(
                    name, SERIALIZATION_FORMAT, schema_id,
                    {'offered_qos_profiles': qos_yaml(profiles),
                     'topic_type_hash': type_hash})
            except OSError as error:
                raise self._fail(error) from error
            self._topics[name] = TopicStats(name, type_name, profiles, type_hash)
            self._sequences[name] = 0

    def write(self, topic, data, log_time_ns, publish_time_ns=None):
        """Append one serialized message.

        Parameters
        ----------
        topic : str
            A topic registered with :meth:`add_topic`.
        data : bytes
            CDR bytes, e.g. from ``rclpy.serialization.serialize_message``.
        log_time_ns : int
            Receive time, nanoseconds since the epoch (MCAP ``log_time``).
        publish_time_ns : int, optional
            Send time (MCAP ``publish_time``); defaults to ``log_time_ns``.

        Raises
        ------
        ValueError
            If the topic is unknown, a time is not a non-negative int, or the
            writer is closed.
        BagError
            If writing or flushing the file fails (disk full, I/O error).
        """
        if publish_time_ns is None:
            publish_time_ns = log_time_ns
        elif type(publish_time_ns) is not int or publish_time_ns < 0:
            _check_time('publish_time_ns', publish_time_ns)
        if type(log_time_ns) is not int or log_time_ns < 0:
            _check_time('log_time_ns', log_time_ns)
        if type(data) is not bytes:
            if not isinstance(data, (bytes, bytearray, memoryview)):
                raise ValueError(f'data must be bytes, got {type(data).__name__}')
            data = bytes(data)
        with self._lock:
            self._check_open()
            channel_id = self._channel_ids.get(topic)
            if channel_id is None:
                raise ValueError(f'unknown topic {topic!r}; call add_topic first')
            sequence = self._sequences[topic]
            try:
                self._append(channel_id, sequence & 0xFFFFFFFF, data, log_time_ns,
                             publish_time_ns)
            except OSError as error:
                raise self._fail(error) from error
            self._sequences[topic] = sequence + 1
            self._topics[topic].message_count += 1
            self._message_count += 1
            if self._start_ns is None:
                self._start_ns = self._end_ns = log_time_ns
            elif log_time_ns < self._start_ns:
                self._start_ns = log_time_ns
            elif log_time_ns > self._end_ns:
                self._end_ns = log_time_ns
            if self._flush_interval_s is not None:
                now = time.monotonic()
                if now - self._last_flush >= self._flush_interval_s:
                    self._flush_locked(now)

    def write_many(self, topics, datas, log_times_ns, publish_times_ns=None):
        """Append serialized messages in order: the file :meth:`write` on each would give.

        The same records, sequences, chunks and indexes, written in bulk
        (:mod:`chisel_bag.mcap_batch`); the flush interval is checked once, after
        the batch.

        Parameters
        ----------
        topics : str or sequence of str
            One registered topic for all, or one per message.
        datas : sequence of bytes
            CDR bytes per message.
        log_times_ns, publish_times_ns : sequence of int
            Per message [ns]; ``publish_times_ns`` defaults to ``log_times_ns``.

        Raises
        ------
        ValueError
            As :meth:`write`, or if the sequences differ in length.
        BagError
            If writing or flushing the file fails.
        """
        n = len(datas)
        topics = [topics] * n if isinstance(topics, str) else list(topics)
        log = _times('log_times_ns', log_times_ns, n)
        publish = log if publish_times_ns is None else _times('publish_times_ns',
                                                              publish_times_ns, n)
        if len(topics) != n:
            raise ValueError(f'{len(topics)} topics for {n} messages')
        if not all(isinstance(d, bytes) for d in datas):
            datas = [_as_bytes(d) for d in datas]
        with self._lock:
            self._check_open()
            unknown = set(topics).difference(self._channel_ids)
            if unknown:
                raise ValueError(f'unknown topic {sorted(unknown)[0]!r}; call add_topic first')
            sequences, channel_ids = [], []
            next_sequence, channel_of = dict(self._sequences), self._channel_ids
            for topic in topics:
                sequences.append(next_sequence[topic] & 0xFFFFFFFF)
                next_sequence[topic] += 1
                channel_ids.append(channel_of[topic])
            if not n:
                return
            try:
                add_messages(self._writer, channel_ids, sequences, datas, log, publish)
            except OSError as error:
                raise self._fail(error) from error
            for topic, sequence in next_sequence.items():
                self._topics[topic].message_count += sequence - self._sequences[topic]
            self._sequences = next_sequence
            self._message_count += n
            low, high = min(log), max(log)
            self._start_ns = low if self._start_ns is None else min(self._start_ns, low)
            self._end_ns = high if self._end_ns is None else max(self._end_ns, high)
            if self._flush_interval_s is not None:
                now = time.monotonic()
                if now - self._last_flush >= self._flush_interval_s:
                    self._flush_locked(now)

    def flush(self, sync=True):
        """Close the current chunk and flush (and with ``sync``, fsync) the file now.

        Call it from a timer when messages may stop arriving: :meth:`write` only
        checks the flush interval when a message comes in. A caller that must
        not block on the disk flushes with ``sync=False`` and calls
        :meth:`sync` from another thread (``fsync`` releases the GIL).

        Raises
        ------
        BagError
            If the file cannot be written.
        """
        with self._lock:
            self._check_open()
            if sync:
                self._flush_locked(time.monotonic())
                return
            self._flush_unsynced()

    @property
    def closes_in_halves(self):
        """bool: Whether :meth:`begin_chunk_close` leaves the compression to a thread."""
        return self._closer is not None

    @property
    def chunk_close_pending(self):
        """bool: Whether :meth:`begin_chunk_close` began a close not yet finished."""
        return self._closer is not None and self._closer.pending

    def begin_chunk_close(self):
        """Begin closing the current chunk, its compression on another thread.

        What ``flush(sync=False)`` does in one call, in two: this takes the
        chunk (microseconds) and :meth:`finish_chunk_close` writes it once it
        is compressed (:mod:`chisel_bag.chunk_close`; the same file). While a
        close is pending nothing is begun; a writer without ``deferred_io``
        (or on an mcap without the attributes) closes the chunk here, in one
        call. Returns whether a close was begun (or made).

        Raises
        ------
        BagError
            If the file cannot be written.
        """
        with self._lock:
            self._check_open()
            if self._closer is None:
                self._flush_unsynced()
                return True
            if not self._closer.begin():
                return False
            self._closing_count = self._message_count
            return True

    def finish_chunk_close(self, wait=False):
        """Write the chunk :meth:`begin_chunk_close` began, if it is compressed.

        With ``wait``, wait for its compression. Returns whether no close is
        pending now; the chunk's messages are then counted for :meth:`sync`.

        Raises
        ------
        BagError
            If the chunk cannot be compressed or written.
        """
        with self._lock:
            self._check_open()
            if self._closer is None or not self._closer.pending:
                return True
            try:
                if not self._closer.finish(wait):
                    return False
            except Exception as error:  # noqa: BLE001 - a failed chunk: not finalized
                raise self._fail(error) from error
            self._unsynced_count = self._closing_count
            return True

    def sync(self):
        """Fsync what :meth:`flush` wrote; safe to call from another thread.

        Raises
        ------
        BagError
            If the fsync fails.
        """
        count = self._unsynced_count
        try:
            drain = getattr(self._file, 'drain', None)
            if drain is not None:
                drain()
            os.fsync(self._file.fileno())
        except (OSError, ValueError) as error:  # ValueError: closed meanwhile
            if isinstance(error, OSError):
                # What reached the file is no longer what the writer counted
                # on (offsets): the bag is repaired, not finalized.
                self._failed = error
            raise BagError(f'cannot sync bag {self._mcap_path}: {error}') from error
        self._flushed_message_count = max(self._flushed_message_count, count)

    def close(self):
        """Finalize the MCAP file (summary, footer) and write ``metadata.yaml``.

        Closing twice is a no-op. The file is closed whatever happens; if
        finalizing fails (a write error before, or any exception while writing
        the summary) :class:`BagError` is raised with the reason and
        :func:`~chisel_bag.repair.repair_bag` recovers the chunks already written.

        Raises
        ------
        BagError
            If finalizing or writing the metadata fails.
        """
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                if self._failed is not None:
                    raise BagError(f'bag {self._mcap_path} was not finalized after a write '
                                   f'error ({self._failed}); recover it with repair_bag')
                metadata = self._metadata()
                try:
                    self._writer.flush()
                    add_rosbag2_record(self._writer, metadata)
                    self._writer.finish()
                    self._file.flush()
                    if isinstance(self._file, _DeferredFile):
                        self._file.drain()
                    os.fsync(self._file.fileno())
                except Exception as error:  # noqa: BLE001 - any failure leaves it unfinalized
                    first = (str(error).splitlines() or [''])[0]
                    reason = type(error).__name__ + (f': {first}' if first else '')
                    raise BagError(f'cannot finalize bag {self._mcap_path} ({reason}); '
                                   'recover it with repair_bag') from error
            finally:
                if self._closer is not None:
                    self._stop_closer()
                self._file.close()
            write_metadata_yaml(self._bag_dir, metadata)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, traceback):
        self.close()
        return False

    def _stop_closer(self):
        """End the closer's thread; a pending chunk is written unless a write failed."""
        try:
            self._closer.stop(write=self._failed is None)
        except Exception:  # noqa: BLE001 - the file is closed unfinalized either way
            pass

    def _check_open(self):
        if self._closed:
            raise ValueError(f'bag writer for {self._mcap_path} is closed')
        if self._failed is not None:
            raise BagError(f'bag {self._mcap_path} is unusable after a write error: '
                           f'{self._failed}')

    def _fail(self, error):
        self._failed = error
        return BagError(f'cannot write bag {self._mcap_path}: {error}')

    def _flush_unsynced(self):
        """Close the chunk (after a pending one) and write it, without fsync."""
        try:
            self._writer.flush()
        except OSError as error:
            raise self._fail(error) from error
        self._last_flush = time.monotonic()
        self._unsynced_count = self._message_count

    def _flush_locked(self, now):
        try:
            self._writer.flush()
            if isinstance(self._file, _DeferredFile):
                self._file.drain()
            os.fsync(self._file.fileno())
        except OSError as error:
            raise self._fail(error) from error
        self._last_flush = now
        self._flushed_message_count = self._message_count

    def _metadata(self):
        start = self._start_ns or 0
        end = self._end_ns or 0
        entries = [(self._mcap_path.name, start, end, self._message_count)]
        return bag_metadata(entries, list(self._topics.values()), self.custom_data_of)


def _check_time(label, value):
    """Raise the ValueError of a time that is not a non-negative int (a bool is not)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f'{label} must be a non-negative int, got {value!r}')


def _times(label, values, n):
    """Return ``values`` as a list of ``n`` non-negative ints, or raise ValueError."""
    if isinstance(values, np.ndarray) and values.dtype.kind in 'iu':
        good = values.ndim == 1 and (values.size == 0 or values.min() >= 0)
        values = values.tolist()
    else:
        values = list(values)
        good = all(type(v) is int and v >= 0 for v in values)
    if len(values) != n:
        raise ValueError(f'{len(values)} {label} for {n} messages')
    if not good:
        raise ValueError(f'{label} must be non-negative ints')
    return values


def _as_bytes(data):
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise ValueError(f'data must be bytes, got {type(data).__name__}')
    return bytes(data)
