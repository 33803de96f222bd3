"""rosbag2-compatible MCAP bags written and read in pure Python.

A bag is a directory ``BAG_DIR/`` holding ``metadata.yaml`` and ``BAG_DIR_0.mcap``,
laid out the way rosbag2 Jazzy's MCAP storage plugin writes them (docs/design.md,
*Recording and replay*):
profile ``ros2``, schema encoding ``ros2msg`` carrying the full concatenated
message definition, message encoding ``cdr``, per-channel ``offered_qos_profiles``
and ``topic_type_hash`` metadata, a ``rosbag2`` metadata record holding the
serialized bag metadata, chunked and indexed with a summary section. Such bags
open in ``ros2 bag info/play``, Foxglove and the ``rosbags`` reader.

The writer takes serialized bytes (as ``rclpy.serialization.serialize_message``
produces them); of rclpy it imports only the QoS policy enums (for the policy
names), never message classes. Message
definitions and type hashes come from the installed ``share/<pkg>/msg`` files.

Crash safety: the writer closes the current chunk and flushes and fsyncs the file
at most every ``flush_interval_s``; after a SIGKILL, :func:`repair_bag` recovers
every complete chunk and writes the summary and ``metadata.yaml`` that the killed
writer never wrote. ``metadata.yaml`` is written only on close, as rosbag2 does, so
its absence marks an unfinished bag; everything repair needs (types, QoS, hashes)
is in the channel and schema records of the chunks already on disk.
"""

import dataclasses
import functools
import heapq
import json
import math
import os
import re
import sys
import threading
import time
from pathlib import Path
from typing import NamedTuple

import mcap
import yaml
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, MessageIndex, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, IndexType, Writer
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, ReliabilityPolicy

__all__ = [
    'BagError',
    'BagWriter',
    'BagMessage',
    'BagInfo',
    'TopicInfo',
    'RepairResult',
    'read_messages',
    'bag_info',
    'format_info',
    'repair_bag',
    'message_definition',
    'type_description_hash',
    'default_qos_profile',
]

BAG_FORMAT_VERSION = 9  # rosbag2 Jazzy's metadata version
ROS_DISTRO = 'jazzy'
STORAGE_IDENTIFIER = 'mcap'
SERIALIZATION_FORMAT = 'cdr'
SCHEMA_ENCODING = 'ros2msg'
MCAP_PROFILE = 'ros2'
LIBRARY = f'chisel_bringup.bag (chisel force display); mcap-python {mcap.__version__}'
DEFAULT_CHUNK_SIZE = 768 * 1024  # the mcap C++ writer's default, used by rosbag2

# rmw's RMW_DURATION_INFINITE as rosbag2 records it for "no deadline/lifespan/lease".
_INFINITE_SEC = 9223372036
_INFINITE_NSEC = 854775807
_EMPTY_START_NS = 2**63 - 1

_COMPRESSION = {
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
    'none': CompressionType.NONE,
}

# rmw_qos_*_policy_to_str names are rclpy's policy enum names in lower case; the
# integer keys are the rmw enum values that rosbag2 wrote before metadata version 9.
_QOS_POLICIES = {
    key: {policy.value: policy.name.lower() for policy in enum}
    for key, enum in (('history', HistoryPolicy), ('reliability', ReliabilityPolicy),
                      ('durability', DurabilityPolicy), ('liveliness', LivelinessPolicy))
}
_QOS_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')


#: Name of the MCAP metadata record that carries ``custom_data`` from the start
#: of the file (metadata.yaml and the rosbag2 record only exist after close).
CUSTOM_DATA_RECORD = 'chisel_custom_data'


class BagError(OSError):
    """A bag could not be written, finalized or read; the message names the path."""


# ---------------------------------------------------------------------------------------
# Message definitions and type hashes from the installed interface files
# ---------------------------------------------------------------------------------------

_ROS_NAME = r'[a-zA-Z][a-zA-Z0-9_]*'
_TYPE_RE = re.compile(rf'^({_ROS_NAME})/(?:({_ROS_NAME})/)?({_ROS_NAME})$')
# The field-type pattern and primitive list of rosbag2's LocalMessageDefinitionSource,
# so the dependency set (and thus the section order) comes out the same.
_FIELD_TYPE_RE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string',
    # rosbag2 lacks wstring and would fall back to IDL for such types; a .msg
    # definition is just as decodable, so it is treated as the primitive it is.
    'wstring',
})
_MAX_DEFINITION_DEPTH = 50  # ROSBAG2_CPP_LOCAL_MESSAGE_DEFINITION_SOURCE_MAX_RECURSION_DEPTH
_DELIMITER = '=' * 80 + '\n'


def _split_type_name(type_name):
    """Return ``(package, namespace, name)`` of ``pkg/Type`` or ``pkg/ns/Type``."""
    if not isinstance(type_name, str):
        raise ValueError(f'type name must be a string, got {type_name!r}')
    match = _TYPE_RE.match(type_name)
    if match is None:
        raise ValueError(
            f"type name {type_name!r} is not of the form 'pkg/msg/Type' or 'pkg/Type'")
    package, namespace, name = match.groups()
    return package, namespace or 'msg', name


def _share_dirs(package):
    """Yield candidate share directories of ``package``, ament index first."""
    try:
        from ament_index_python.packages import get_package_share_directory
        yield Path(get_package_share_directory(package))
    except (ImportError, LookupError, OSError, ValueError):
        # No ament environment sourced (plain venv): fall through to the prefixes.
        pass
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    for prefix in prefixes:
        yield Path(prefix) / 'share' / package


def _find_interface_file(type_name, suffix):
    package, namespace, name = _split_type_name(type_name)
    for share in _share_dirs(package):
        candidate = share / namespace / f'{name}{suffix}'
        if candidate.is_file():
            return candidate
    return None


@functools.lru_cache(maxsize=None)
def _load_msg_spec(type_name):
    """Return ``(text, dependencies)`` of one ``.msg`` file."""
    path = _find_interface_file(type_name, '.msg')
    if path is None:
        raise ValueError(
            f'unknown message type {type_name!r}: no .msg file found in the share '
            f'directories of package {_split_type_name(type_name)[0]!r}')
    # Bytes, not text mode: the definition must be the file verbatim.
    text = path.read_bytes().decode('utf-8')
    package = _split_type_name(type_name)[0]
    dependencies = set()
    for match in _FIELD_TYPE_RE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVE_TYPES:
            continue
        dependencies.add(field_type if '/' in field_type else f'{package}/{field_type}')
    # rosbag2 keeps them in a std::set, i.e. sorted bytewise.
    return text, tuple(sorted(dependencies))


@functools.lru_cache(maxsize=None)
def message_definition(type_name):
    """Return the full ``ros2msg`` definition text of a message type.

    The text is assembled as rosbag2's ``LocalMessageDefinitionSource`` does: the
    root type's ``.msg`` text, then for each dependency, depth first in sorted
    order and each only once, a newline, a line of 80 ``=``, a line
    ``MSG: pkg/Type`` and that type's ``.msg`` text.

    Parameters
    ----------
    type_name : str
        ``'pkg/msg/Type'`` (or ``'pkg/Type'``), e.g. ``'geometry_msgs/msg/WrenchStamped'``.

    Returns
    -------
    str
        The concatenated definition, as stored in the MCAP schema record.

    Raises
    ------
    ValueError
        If the name is malformed or a ``.msg`` file of the type or of one of its
        dependencies is not installed.
    """
    seen = set()

    def append(name, depth):
        if depth <= 0:
            raise ValueError(f'definition of {type_name!r} nests deeper than '
                             f'{_MAX_DEFINITION_DEPTH} levels')
        text, dependencies = _load_msg_spec(name)
        parts = [text]
        for dependency in dependencies:
            if dependency not in seen:
                seen.add(dependency)
                parts.append(f'\n{_DELIMITER}MSG: {dependency}\n')
                parts.append(append(dependency, depth - 1))
        return ''.join(parts)

    return append(type_name, _MAX_DEFINITION_DEPTH)


@functools.lru_cache(maxsize=None)
def type_description_hash(type_name):
    """Return the ``RIHS01_...`` type description hash of a message type.

    The hash is read from the type description JSON that rosidl installs next to
    the ``.msg`` file (``share/<pkg>/msg/<Type>.json``, entry ``type_hashes``); it is
    the same value the middleware reports as the topic type hash.

    Parameters
    ----------
    type_name : str
        ``'pkg/msg/Type'`` (or ``'pkg/Type'``).

    Returns
    -------
    str
        For example ``'RIHS01_f49fb3ae...'``.

    Raises
    ------
    ValueError
        If the name is malformed or no type description names the type.
    """
    package, namespace, name = _split_type_name(type_name)
    full_name = f'{package}/{namespace}/{name}'
    path = _find_interface_file(type_name, '.json')
    if path is None:
        raise ValueError(f'unknown message type {type_name!r}: no type description '
                         f'{namespace}/{name}.json installed for package {package!r}')
    for entry in json.loads(path.read_text(encoding='utf-8')).get('type_hashes', []):
        if entry.get('type_name') == full_name:
            return entry['hash_string']
    raise ValueError(f'type description {path} has no hash for {full_name!r}')


# ---------------------------------------------------------------------------------------
# QoS profiles and YAML in rosbag2's form
# ---------------------------------------------------------------------------------------

def default_qos_profile(depth=10):
    """Return the QoS profile recorded for a topic when none is given.

    Parameters
    ----------
    depth : int, optional
        History depth, by default 10.

    Returns
    -------
    dict
        keep_last / reliable / volatile / automatic with infinite deadline, lifespan
        and lease, as rosbag2 records a default rclcpp/rclpy publisher.
    """
    infinite = {'sec': _INFINITE_SEC, 'nsec': _INFINITE_NSEC}
    return {
        'history': 'keep_last',
        'depth': int(depth),
        'reliability': 'reliable',
        'durability': 'volatile',
        'deadline': dict(infinite),
        'lifespan': dict(infinite),
        'liveliness': 'automatic',
        'liveliness_lease_duration': dict(infinite),
        'avoid_ros_namespace_conventions': False,
    }


def _qos_policy(key, value):
    table = _QOS_POLICIES[key]
    if hasattr(value, 'name') and not isinstance(value, str):  # rclpy enum member
        value = value.name.lower()
    if isinstance(value, bool):
        raise ValueError(f'QoS {key} must be a policy name, got {value!r}')
    if isinstance(value, int):
        if value not in table:
            raise ValueError(f'QoS {key} value {value} is not an rmw {key} policy')
        return table[value]
    if not isinstance(value, str) or value.lower() not in table.values():
        raise ValueError(
            f'QoS {key} must be one of {sorted(set(table.values()))}, got {value!r}')
    return value.lower()


def _qos_duration(key, value):
    if isinstance(value, dict):
        return {'sec': int(value['sec']), 'nsec': int(value['nsec'])}
    nanoseconds = getattr(value, 'nanoseconds', value)  # rclpy Duration or int ns
    if isinstance(nanoseconds, bool) or not isinstance(nanoseconds, int) or nanoseconds < 0:
        raise ValueError(f'QoS {key} must be {{sec, nsec}}, a Duration or int ns, '
                         f'got {value!r}')
    sec, nsec = divmod(nanoseconds, 1_000_000_000)
    return {'sec': sec, 'nsec': nsec}


def _normalize_qos(profile):
    """Return a rosbag2-ordered QoS dict from a mapping or an rclpy ``QoSProfile``."""
    result = default_qos_profile()
    for key in result:
        if isinstance(profile, dict):
            if key not in profile:
                continue
            value = profile[key]
        elif hasattr(profile, key):
            value = getattr(profile, key)
        else:
            continue
        if key in _QOS_POLICIES:
            result[key] = _qos_policy(key, value)
        elif key in _QOS_DURATIONS:
            result[key] = _qos_duration(key, value)
        elif key == 'depth':
            result[key] = int(value)
        else:
            result[key] = bool(value)
    if isinstance(profile, dict) and (unknown := set(profile) - set(result)):
        raise ValueError(f'unknown QoS keys {sorted(unknown)}')
    return result


def _dump_yaml(node):
    """Block-style YAML of plain dicts, lists and scalars (rosbag2 reads any YAML)."""
    # width=inf: never fold a long string (a run description) over lines.
    return yaml.safe_dump(node, default_flow_style=False, sort_keys=False,
                          allow_unicode=True, width=math.inf).rstrip('\n')


def _qos_string(profiles):
    """Return the channel-metadata form, a YAML sequence as serialize_rclcpp_qos_vector dumps."""
    return _dump_yaml(profiles) if profiles else ''


# ---------------------------------------------------------------------------------------
# Bag metadata
# ---------------------------------------------------------------------------------------

@dataclasses.dataclass
class _TopicStats:
    name: str
    type_name: str
    qos_profiles: list
    type_hash: str
    serialization_format: str = SERIALIZATION_FORMAT
    message_count: int = 0


def _bag_metadata(file_entries, topics, custom_data=None):
    """Return the ``rosbag2_bagfile_information`` mapping (version 9).

    ``file_entries`` is a list of ``(relative_path, start_ns, end_ns, count)``;
    ``custom_data`` a str -> str mapping (rosbag2's ``custom_data``) or None.
    """
    counted = [f for f in file_entries if f[3] > 0]
    # An empty bag gets rosbag2's time_point::max() start and zero duration.
    start = min((f[1] for f in counted), default=_EMPTY_START_NS)
    end = max((f[2] for f in counted), default=_EMPTY_START_NS)
    return {
        'version': BAG_FORMAT_VERSION,
        'storage_identifier': STORAGE_IDENTIFIER,
        'duration': {'nanoseconds': end - start},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(f[3] for f in file_entries),
        'topics_with_message_count': [
            {
                'topic_metadata': {
                    'name': t.name,
                    'type': t.type_name,
                    'serialization_format': t.serialization_format,
                    'offered_qos_profiles': t.qos_profiles,
                    'type_description_hash': t.type_hash,
                },
                'message_count': t.message_count,
            }
            for t in topics
        ],
        # Chunk compression is internal to MCAP; rosbag2 reports it as no compression.
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f[0] for f in file_entries],
        'files': [
            {
                'path': f[0],
                'starting_time': {'nanoseconds_since_epoch': f[1] if f[3] else _EMPTY_START_NS},
                'duration': {'nanoseconds': f[2] - f[1] if f[3] else 0},
                'message_count': f[3],
            }
            for f in file_entries
        ],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ROS_DISTRO,
    }


def _fsync_dir(path):
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_metadata_yaml(bag_dir, metadata):
    """Write ``metadata.yaml`` atomically (temp file, fsync, rename)."""
    target = Path(bag_dir) / 'metadata.yaml'
    temp = target.with_name('.metadata.yaml.tmp')
    text = _dump_yaml({'rosbag2_bagfile_information': metadata}) + '\n'
    try:
        with open(temp, 'w', encoding='utf-8') as stream:
            stream.write(text)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temp, target)
        _fsync_dir(target.parent)
    except OSError as error:
        raise BagError(f'cannot write bag metadata {target}: {error}') from error


def _add_rosbag2_record(writer, metadata):
    # rosbag2's MCAP plugin stores the bag metadata (without the top-level key) in a
    # metadata record named "rosbag2"; its reader takes the metadata version from it.
    writer.add_metadata('rosbag2', {
        'serialized_metadata': _dump_yaml(metadata),
        'ROS_DISTRO': ROS_DISTRO,
    })


# ---------------------------------------------------------------------------------------
# Writer
# ---------------------------------------------------------------------------------------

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
        that :func:`repair_bag` restores it after a crash.

    Raises
    ------
    ValueError
        If ``bag_dir`` exists and is not an empty directory, or an argument is invalid.
    BagError
        If the directory or file cannot be created.
    """

    def __init__(self, bag_dir, *, chunk_size=DEFAULT_CHUNK_SIZE, flush_interval_s=1.0,
                 compression='zstd', custom_data=None):
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
            raise ValueError(f'chunk_size must be a positive int, got {chunk_size!r}')
        if flush_interval_s is not None and not (
                isinstance(flush_interval_s, (int, float))
                and math.isfinite(flush_interval_s) and flush_interval_s > 0):
            raise ValueError(
                f'flush_interval_s must be a positive number or None, got {flush_interval_s!r}')
        if compression not in _COMPRESSION:
            raise ValueError(
                f'compression must be one of {sorted(_COMPRESSION)}, got {compression!r}')
        if custom_data is not None and not all(
                isinstance(k, str) and isinstance(v, str) for k, v in custom_data.items()):
            raise ValueError('custom_data must map str to str')
        self._custom_data = dict(custom_data or {})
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
        try:
            self._writer = Writer(
                self._file, chunk_size=chunk_size, compression=_COMPRESSION[compression],
                index_types=IndexType.ALL, repeat_channels=True, repeat_schemas=True,
                use_chunking=True, use_statistics=True, use_summary_offsets=True,
                enable_crcs=True)
            self._writer.start(profile=MCAP_PROFILE, library=LIBRARY)
            if self._custom_data:
                # Also up front, so that a repaired bag keeps the run facts.
                self._writer.add_metadata(CUSTOM_DATA_RECORD, self._custom_data)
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
        qos_profiles : sequence of (dict or rclpy.qos.QoSProfile), optional
            Offered QoS of the recorded publishers; dict keys as in
            :func:`default_qos_profile` (missing keys take the default). By
            default one :func:`default_qos_profile`.
        type_hash : str, optional
            ``RIHS01_...`` hash; by default :func:`type_description_hash`.

        Raises
        ------
        ValueError
            If the topic exists, the type is unknown, or a QoS profile is invalid.
        """
        if not isinstance(name, str) or not name:
            raise ValueError(f'topic name must be a non-empty string, got {name!r}')
        package, namespace, short = _split_type_name(type_name)
        if f'{package}/{namespace}/{short}' != type_name:
            raise ValueError(f"type name {type_name!r} must be of the form 'pkg/msg/Type'")
        definition = message_definition(type_name)
        if type_hash is None:
            type_hash = type_description_hash(type_name)
        elif not isinstance(type_hash, str):
            raise ValueError(f'type_hash must be a string, got {type_hash!r}')
        profiles = [_normalize_qos(p) for p in (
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
                    {'offered_qos_profiles': _qos_string(profiles),
                     'topic_type_hash': type_hash})
            except OSError as error:
                raise self._fail(error) from error
            self._topics[name] = _TopicStats(name, type_name, profiles, type_hash)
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
        for label, value in (('log_time_ns', log_time_ns), ('publish_time_ns', publish_time_ns)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f'{label} must be a non-negative int, got {value!r}')
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise ValueError(f'data must be bytes, got {type(data).__name__}')
        with self._lock:
            self._check_open()
            channel_id = self._channel_ids.get(topic)
            if channel_id is None:
                raise ValueError(f'unknown topic {topic!r}; call add_topic first')
            try:
                self._writer.add_message(channel_id, log_time_ns, bytes(data), publish_time_ns,
                                         self._sequences[topic] & 0xFFFFFFFF)
            except OSError as error:
                raise self._fail(error) from error
            self._sequences[topic] += 1
            self._topics[topic].message_count += 1
            self._message_count += 1
            self._start_ns = log_time_ns if self._start_ns is None else min(
                self._start_ns, log_time_ns)
            self._end_ns = log_time_ns if self._end_ns is None else max(
                self._end_ns, log_time_ns)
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
            try:
                self._writer.flush()
            except OSError as error:
                raise self._fail(error) from error
            self._last_flush = time.monotonic()
            self._unsynced_count = self._message_count

    def sync(self):
        """Fsync what :meth:`flush` wrote; safe to call from another thread.

        Raises
        ------
        BagError
            If the fsync fails.
        """
        count = self._unsynced_count
        try:
            os.fsync(self._file.fileno())
        except (OSError, ValueError) as error:  # ValueError: closed meanwhile
            raise BagError(f'cannot sync bag {self._mcap_path}: {error}') from error
        self._flushed_message_count = max(self._flushed_message_count, count)

    def close(self):
        """Finalize the MCAP file (summary, footer) and write ``metadata.yaml``.

        Closing twice is a no-op. The file is closed whatever happens; if
        finalizing fails (a write error before, or any exception while writing
        the summary) :class:`BagError` is raised with the reason and
        :func:`repair_bag` recovers the chunks already written.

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
                    _add_rosbag2_record(self._writer, metadata)
                    self._writer.finish()
                    self._file.flush()
                    os.fsync(self._file.fileno())
                except Exception as error:  # noqa: BLE001 - any failure leaves it unfinalized
                    first = (str(error).splitlines() or [''])[0]
                    reason = type(error).__name__ + (f': {first}' if first else '')
                    raise BagError(f'cannot finalize bag {self._mcap_path} ({reason}); '
                                   'recover it with repair_bag') from error
            finally:
                self._file.close()
            _write_metadata_yaml(self._bag_dir, metadata)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, traceback):
        self.close()
        return False

    def _check_open(self):
        if self._closed:
            raise ValueError(f'bag writer for {self._mcap_path} is closed')
        if self._failed is not None:
            raise BagError(f'bag {self._mcap_path} is unusable after a write error: '
                           f'{self._failed}')

    def _fail(self, error):
        self._failed = error
        return BagError(f'cannot write bag {self._mcap_path}: {error}')

    def _flush_locked(self, now):
        try:
            self._writer.flush()
            os.fsync(self._file.fileno())
        except OSError as error:
            raise self._fail(error) from error
        self._last_flush = now
        self._flushed_message_count = self._message_count

    def _metadata(self):
        start = self._start_ns or 0
        end = self._end_ns or 0
        entries = [(self._mcap_path.name, start, end, self._message_count)]
        return _bag_metadata(entries, list(self._topics.values()), self._custom_data)


# ---------------------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------------------

class BagMessage(NamedTuple):
    """One recorded message."""

    topic: str
    type_name: str
    data: bytes
    log_time_ns: int
    publish_time_ns: int


@dataclasses.dataclass(frozen=True)
class TopicInfo:
    """Per-topic facts of a bag.

    ``rate_hz`` is ``(message_count - 1) / (end_ns - start_ns)`` over the topic's own
    first and last message, or ``None`` with fewer than two distinct times.
    """

    name: str
    type_name: str
    serialization_format: str
    message_count: int
    start_ns: int
    end_ns: int
    rate_hz: float | None
    type_hash: str
    offered_qos_profiles: str


@dataclasses.dataclass(frozen=True)
class BagInfo:
    """Facts of a bag, as ``ros2 bag info`` reports them plus per-topic rates."""

    path: str
    files: tuple
    size_bytes: int
    storage_identifier: str
    metadata_version: int | None
    ros_distro: str | None
    chunk_compression: tuple
    message_count: int
    start_ns: int
    end_ns: int
    duration_ns: int
    topics: tuple
    custom_data: dict = dataclasses.field(default_factory=dict)


def _mcap_files(path):
    """Return ``(bag_dir_or_None, [mcap paths], metadata dict or None)`` for a path."""
    path = Path(path)
    if path.is_file():
        return None, [path], None
    if not path.is_dir():
        raise BagError(f'no bag at {path}')
    metadata_path = path / 'metadata.yaml'
    if metadata_path.is_file():
        try:
            metadata = yaml.safe_load(metadata_path.read_text(encoding='utf-8'))
            metadata = metadata['rosbag2_bagfile_information']
            files = [path / Path(p).name for p in metadata['relative_file_paths']]
        except (OSError, yaml.YAMLError, KeyError, TypeError) as error:
            raise BagError(f'cannot read bag metadata {metadata_path}: {error}') from error
        if metadata.get('storage_identifier') != STORAGE_IDENTIFIER:
            raise BagError(f'bag {path} uses storage {metadata.get("storage_identifier")!r}; '
                           'only mcap is supported')
        return path, files, metadata
    files = sorted(p for p in path.glob('*.mcap') if p.is_file())
    if not files:
        raise BagError(f'no .mcap file in bag directory {path}')
    return path, files, None


def _open_finalized(stream, mcap_path):
    """Return ``(reader, summary)`` of a finalized MCAP stream."""
    try:
        stream.seek(0)  # the seeking reader checks the magic where the stream is
        reader = make_reader(stream)
        summary = reader.get_summary()
    except Exception as error:  # noqa: BLE001 - any parse failure here means unfinalized
        raise BagError(f'{mcap_path} has no valid footer (writer killed?); '
                       f'recover it with repair_bag: {error}') from error
    if summary is None or summary.statistics is None:
        raise BagError(f'{mcap_path} has no summary; recover it with repair_bag')
    return reader, summary


def read_messages(path, topics=None):
    """Iterate over the messages of a bag in log-time order.

    Parameters
    ----------
    path : str or os.PathLike
        A bag directory or a single finalized ``.mcap`` file.
    topics : str or iterable of str, optional
        Only these topics; all by default.

    Yields
    ------
    BagMessage
        ``(topic, type_name, data, log_time_ns, publish_time_ns)``.

    Raises
    ------
    BagError
        If the bag is missing or not finalized (use :func:`repair_bag`).
    """
    if isinstance(topics, str):
        topics = [topics]
    topics = None if topics is None else set(topics)
    _, files, _ = _mcap_files(path)

    def one_file(mcap_path):
        try:
            stream = open(mcap_path, 'rb')
        except OSError as error:
            raise BagError(f'cannot open {mcap_path}: {error}') from error
        with stream:
            reader, _ = _open_finalized(stream, mcap_path)
            for schema, channel, message in reader.iter_messages(
                    topics=topics, log_time_order=True):
                yield BagMessage(channel.topic, schema.name if schema else '',
                                 message.data, message.log_time, message.publish_time)

    if len(files) == 1:
        yield from one_file(files[0])
    else:
        yield from heapq.merge(*(one_file(f) for f in files), key=lambda m: m.log_time_ns)


def _channel_time_ranges(stream, summary):
    """Return ``{channel_id: (first_ns, last_ns)}`` from the message index records."""
    ranges = {}
    for chunk_index in summary.chunk_indexes:
        for channel_id, offset in chunk_index.message_index_offsets.items():
            stream.seek(offset + 1 + 8)  # skip opcode and record length
            index = MessageIndex.read(ReadDataStream(stream))
            if not index.records:
                continue
            times = [t for t, _ in index.records]
            first, last = min(times), max(times)
            if channel_id in ranges:
                first = min(first, ranges[channel_id][0])
                last = max(last, ranges[channel_id][1])
            ranges[channel_id] = (first, last)
    return ranges


def _rosbag2_record(reader):
    try:
        for record in reader.iter_metadata():
            if record.name == 'rosbag2':
                meta = yaml.safe_load(record.metadata.get('serialized_metadata', '')) or {}
                meta.setdefault('ros_distro', record.metadata.get('ROS_DISTRO'))
                return meta
    except (McapError, yaml.YAMLError, ValueError, AttributeError):
        pass  # a foreign or damaged record only costs the distro/version fields
    return None


def bag_info(path):
    """Collect the facts of a finalized bag.

    Parameters
    ----------
    path : str or os.PathLike
        A bag directory or a single ``.mcap`` file.

    Returns
    -------
    BagInfo
        Times in integer nanoseconds; topics sorted by name.

    Raises
    ------
    BagError
        If the bag is missing or not finalized.
    """
    bag_dir, files, metadata = _mcap_files(path)
    topics = {}
    compressions = set()
    total = 0
    start_ns = end_ns = None
    for mcap_path in files:
        try:
            stream = open(mcap_path, 'rb')
        except OSError as error:
            raise BagError(f'cannot open {mcap_path}: {error}') from error
        with stream:
            reader, summary = _open_finalized(stream, mcap_path)
            stats = summary.statistics
            if metadata is None:
                # A bare .mcap file: the rosbag2 record carries what metadata.yaml would.
                metadata = _rosbag2_record(reader)
            ranges = _channel_time_ranges(stream, summary)
        compressions.update(c.compression or 'none' for c in summary.chunk_indexes)
        total += stats.message_count
        if stats.message_count:
            start_ns = stats.message_start_time if start_ns is None else min(
                start_ns, stats.message_start_time)
            end_ns = stats.message_end_time if end_ns is None else max(
                end_ns, stats.message_end_time)
        for channel_id, channel in summary.channels.items():
            schema = summary.schemas.get(channel.schema_id)
            count = stats.channel_message_counts.get(channel_id, 0)
            first, last = ranges.get(channel_id, (0, 0))
            previous = topics.get(channel.topic)
            if previous is not None and previous['message_count']:
                if count:
                    first = min(first, previous['start_ns'])
                    last = max(last, previous['end_ns'])
                else:
                    first, last = previous['start_ns'], previous['end_ns']
                count += previous['message_count']
            topics[channel.topic] = {
                'name': channel.topic,
                'type_name': schema.name if schema else '',
                'serialization_format': channel.message_encoding,
                'message_count': count,
                'start_ns': first,
                'end_ns': last,
                'type_hash': channel.metadata.get('topic_type_hash', ''),
                'offered_qos_profiles': channel.metadata.get('offered_qos_profiles', ''),
            }
    infos = []
    for entry in sorted(topics.values(), key=lambda t: t['name']):
        span = entry['end_ns'] - entry['start_ns']
        rate = (entry['message_count'] - 1) / (span * 1e-9) if (
            entry['message_count'] > 1 and span > 0) else None
        infos.append(TopicInfo(rate_hz=rate, **entry))
    start_ns = start_ns or 0
    end_ns = end_ns or 0
    return BagInfo(
        path=str(bag_dir if bag_dir is not None else files[0]),
        files=tuple(f.name for f in files),
        size_bytes=sum(f.stat().st_size for f in files),
        storage_identifier=STORAGE_IDENTIFIER,
        metadata_version=metadata.get('version') if metadata else None,
        ros_distro=metadata.get('ros_distro') if metadata else None,
        chunk_compression=tuple(sorted(compressions)),
        message_count=total,
        start_ns=start_ns,
        end_ns=end_ns,
        duration_ns=end_ns - start_ns,
        topics=tuple(infos),
        custom_data=dict((metadata or {}).get('custom_data') or {}),
    )


def _format_size(size):
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if size < 1024 or unit == 'GiB':
            return f'{size} {unit}' if unit == 'B' else f'{size:.1f} {unit}'
        size /= 1024
    return f'{size:.1f} GiB'


def _format_time(ns):
    sec, nsec = divmod(ns, 1_000_000_000)
    return f'{time.strftime("%b %e %Y %H:%M:%S", time.localtime(sec))}.{nsec:09d} ' \
           f'({sec}.{nsec:09d})'


def format_info(info):
    """Render a :class:`BagInfo` the way ``ros2 bag info`` prints a bag.

    Parameters
    ----------
    info : BagInfo
        As returned by :func:`bag_info`.

    Returns
    -------
    str
        Multi-line text; each topic line adds the mean rate.
    """
    label = '{:<19}'.format
    sec, nsec = divmod(info.duration_ns, 1_000_000_000)
    lines = [
        label('Files:') + ('\n' + ' ' * 19).join(info.files),
        label('Bag size:') + _format_size(info.size_bytes),
        label('Storage id:') + info.storage_identifier,
        label('ROS Distro:') + (info.ros_distro or 'unknown'),
        label('Duration:') + f'{sec}.{nsec:09d}s',
        label('Start:') + _format_time(info.start_ns),
        label('End:') + _format_time(info.end_ns),
        label('Messages:') + str(info.message_count),
    ]
    topic_lines = []
    for topic in info.topics:
        rate = 'n/a' if topic.rate_hz is None else f'{topic.rate_hz:.1f} Hz'
        topic_lines.append(
            f'Topic: {topic.name} | Type: {topic.type_name} | Count: {topic.message_count} | '
            f'Serialization Format: {topic.serialization_format} | Rate: {rate}')
    lines.append(label('Topic information:') + ('\n' + ' ' * 19).join(topic_lines))
    return '\n'.join(lines)


# ---------------------------------------------------------------------------------------
# Repair
# ---------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class RepairResult:
    """Outcome of :func:`repair_bag`.

    ``original_paths`` lists where unfinalized files were kept (``.mcap.orig``);
    ``discarded_bytes`` is the torn tail (incomplete chunk) that could not be used.
    """

    bag_dir: str
    rewritten: bool
    message_count: int
    topic_message_counts: dict
    discarded_bytes: int
    original_paths: tuple


def _finalized_stats(mcap_path):
    """Return stats, topics and custom data of a finalized file, or ``None`` if unfinalized."""
    try:
        with open(mcap_path, 'rb') as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            custom_data = {}
            if summary is not None and summary.statistics is not None:
                for record in reader.iter_metadata():
                    if record.name == CUSTOM_DATA_RECORD:
                        custom_data = dict(record.metadata)
    except Exception:  # noqa: BLE001 - a torn tail can fail to parse in any way
        return None
    if summary is None or summary.statistics is None:
        return None
    stats = summary.statistics
    topics = []
    for channel_id, channel in summary.channels.items():
        schema = summary.schemas.get(channel.schema_id)
        topics.append(_channel_topic(channel, schema, stats.channel_message_counts.get(
            channel_id, 0)))
    entry = (mcap_path.name, stats.message_start_time, stats.message_end_time,
             stats.message_count)
    return entry, topics, custom_data


def _channel_topic(channel, schema, count):
    qos_text = channel.metadata.get('offered_qos_profiles', '')
    try:
        profiles = yaml.safe_load(qos_text) if qos_text else []
        profiles = [_normalize_qos(p) for p in profiles or []]
    except (yaml.YAMLError, ValueError, TypeError, KeyError, AttributeError):
        profiles = []  # unreadable QoS: record none rather than invent one
    return _TopicStats(channel.topic, schema.name if schema else '', profiles,
                       channel.metadata.get('topic_type_hash', ''),
                       channel.message_encoding, count)


def _recover_file(mcap_path, keep_original):
    """Rewrite an unfinalized MCAP file from its complete chunks.

    Returns ``(entry, topics, discarded_bytes, custom_data, original_path)``.
    """
    temp_path = mcap_path.with_name(mcap_path.name + '.repair-tmp')
    original_path = mcap_path.with_name(mcap_path.name + '.orig')
    if keep_original and original_path.exists():
        raise BagError(f'{original_path} exists; move it away before repairing again')
    schemas, channels, topics = {}, {}, {}
    new_schema_ids, new_channel_ids, counts = {}, {}, {}
    start_ns = end_ns = None
    total = 0
    good_end = 0
    custom_data = {}
    try:
        source = open(mcap_path, 'rb')
        target = open(temp_path, 'wb')
    except OSError as error:
        raise BagError(f'cannot repair {mcap_path}: {error}') from error
    with source, target:
        size = os.fstat(source.fileno()).st_size
        reader = StreamReader(source, emit_chunks=True, validate_crcs=True)
        writer = None
        try:
            for record in reader.records:
                if writer is None:
                    profile = getattr(record, 'profile', MCAP_PROFILE) or MCAP_PROFILE
                    writer = Writer(target, chunk_size=DEFAULT_CHUNK_SIZE,
                                    compression=CompressionType.ZSTD, enable_crcs=True)
                    writer.start(profile=profile, library=f'{LIBRARY} (repaired)')
                inner = breakup_chunk(record, validate_crc=True) if isinstance(
                    record, Chunk) else [record]
                for item in inner:
                    if isinstance(item, Schema) and item.id not in new_schema_ids:
                        schemas[item.id] = item
                        new_schema_ids[item.id] = writer.register_schema(
                            item.name, item.encoding, item.data)
                    elif isinstance(item, Channel) and item.id not in new_channel_ids:
                        channels[item.id] = item
                        new_channel_ids[item.id] = writer.register_channel(
                            item.topic, item.message_encoding,
                            new_schema_ids.get(item.schema_id, 0), dict(item.metadata))
                        counts[item.id] = 0
                    elif isinstance(item, Metadata) and item.name == CUSTOM_DATA_RECORD:
                        custom_data = dict(item.metadata)
                        writer.add_metadata(item.name, custom_data)
                    elif isinstance(item, Message) and item.channel_id in new_channel_ids:
                        writer.add_message(new_channel_ids[item.channel_id], item.log_time,
                                           item.data, item.publish_time, item.sequence)
                        counts[item.channel_id] += 1
                        total += 1
                        start_ns = item.log_time if start_ns is None else min(
                            start_ns, item.log_time)
                        end_ns = item.log_time if end_ns is None else max(end_ns, item.log_time)
                # Only now is the record known to be whole (chunk CRC checked).
                good_end = source.tell()
        except OSError as error:
            temp_path.unlink(missing_ok=True)
            raise BagError(f'cannot repair {mcap_path}: {error}') from error
        except Exception:  # noqa: BLE001 - whatever fails to parse is the torn tail
            pass
        if writer is None:
            temp_path.unlink(missing_ok=True)
            raise BagError(f'{mcap_path} has no readable MCAP header; nothing to recover')
        for channel_id, channel in channels.items():
            topics[channel_id] = _channel_topic(
                channel, schemas.get(channel.schema_id), counts[channel_id])
        entry = (mcap_path.name, start_ns or 0, end_ns or 0, total)
        metadata = _bag_metadata([entry], list(topics.values()), custom_data)
        try:
            writer.flush()
            _add_rosbag2_record(writer, metadata)
            writer.finish()
            target.flush()
            os.fsync(target.fileno())
        except OSError as error:
            temp_path.unlink(missing_ok=True)
            raise BagError(f'cannot write repaired {temp_path}: {error}') from error
    try:
        if keep_original:
            # A hard link keeps the original without a moment in which <name>.mcap
            # is missing; a rename is the fallback where links are not supported.
            try:
                os.link(mcap_path, original_path)
            except OSError:
                os.replace(mcap_path, original_path)
        os.replace(temp_path, mcap_path)
        _fsync_dir(mcap_path.parent)
    except OSError as error:
        raise BagError(f'cannot replace {mcap_path} by its repaired copy: {error}') from error
    return entry, list(topics.values()), size - good_end, custom_data, (
        str(original_path) if keep_original else None)


def repair_bag(bag_dir, *, keep_original=True):
    """Finalize a bag whose writer died (SIGKILL, power loss).

    Every ``.mcap`` file of the directory without a valid summary is read from
    the start with the streaming reader; every complete, CRC-valid chunk is
    copied into a new file that gets chunk indexes, a summary, a footer and the
    ``rosbag2`` metadata record. The torn tail is dropped. The new file replaces
    the old one by an atomic rename; the old one is kept as ``<file>.mcap.orig``
    unless ``keep_original`` is false. Finally ``metadata.yaml`` is (re)written
    from what the files hold. A bag that is already complete is left alone.

    Parameters
    ----------
    bag_dir : str or os.PathLike
        The bag directory.
    keep_original : bool, optional
        Keep unfinalized originals as ``.mcap.orig`` (default) instead of deleting them.

    Returns
    -------
    RepairResult
        Recovered message counts, discarded tail bytes and kept originals.

    Raises
    ------
    ValueError
        If ``bag_dir`` is not a directory holding ``.mcap`` files.
    BagError
        If a file cannot be read, written or replaced.
    """
    bag_dir = Path(bag_dir)
    if not bag_dir.is_dir():
        raise ValueError(f'bag directory {bag_dir} does not exist')
    mcap_paths = sorted(p for p in bag_dir.glob('*.mcap') if p.is_file())
    if not mcap_paths:
        raise ValueError(f'no .mcap file in bag directory {bag_dir}')
    entries, all_topics, originals = [], {}, []
    custom_data = {}
    discarded = 0
    rewritten = False
    for mcap_path in mcap_paths:
        finalized = _finalized_stats(mcap_path)
        if finalized is None:
            entry, topics, tail, custom, original = _recover_file(mcap_path, keep_original)
            rewritten = True
            discarded += tail
            if original:
                originals.append(original)
        else:
            entry, topics, custom = finalized
        custom_data.update(custom)
        entries.append(entry)
        for topic in topics:
            if topic.name in all_topics:
                all_topics[topic.name].message_count += topic.message_count
            else:
                all_topics[topic.name] = topic
    if rewritten or not (bag_dir / 'metadata.yaml').is_file():
        _write_metadata_yaml(bag_dir, _bag_metadata(entries, list(all_topics.values()),
                                                    custom_data))
    return RepairResult(
        bag_dir=str(bag_dir),
        rewritten=rewritten,
        message_count=sum(e[3] for e in entries),
        topic_message_counts={t.name: t.message_count for t in all_topics.values()},
        discarded_bytes=discarded,
        original_paths=tuple(originals),
    )
