"""Fixed-layout CDR codecs for the graph's hot-path messages (ROS-free).

The 1 kHz path publishes and takes *serialized* messages (``publish(bytes)``,
``create_subscription(..., raw=True)``): in rclpy 7.1.6 a typed publish costs
~31 us and a typed take ~13 us, a raw publish ~19 us and a raw take ~3 us,
and building the bytes with :mod:`struct` ~0.2 us (docs/graph.md, "The hot
path"). The messages stay the standard ``sensor_msgs/msg/JointState`` and
``geometry_msgs/msg/WrenchStamped`` on the wire; only the encoding work moves
from the generated C code to one precompiled :class:`struct.Struct` per
layout.

This module is the one codec of the workspace's messages: the nodes publish
its bytes, the in-process simulator writes the same bytes to its bags
(through the same functions), and the analysis reads every bag with its
decoders, so what a run records does not depend on who produced it and
nothing outside the ROS side imports a message package.

A *layout* is what a topic of this graph always carries: fixed joint names,
frame id, and which of ``position``/``velocity``/``effort`` are filled. The
encoder of a layout writes canonical little-endian CDR: the bytes rclpy's
serializer writes for the same message, with zero alignment padding (rclpy
7.1.6 leaves it uninitialised) and the exact length, so equal values give
equal bytes. The decoder takes the fast path when the bytes have the layout's
shape and otherwise parses any ``JointState``/``WrenchStamped`` in full, so a
message from another publisher (other joint order, other frame id) is read
correctly, just slower. ``encode_many`` encodes a whole run's arrays at once:
one numpy structured array with the layout's record, the same bytes.
:func:`encode_clock`/:func:`decode_clock` and
:func:`encode_diagnostic_array`/:func:`decode_diagnostic_array` cover the
auxiliary messages the graph uses.
"""

import functools
import struct

import numpy as np

from . import topics

__all__ = [
    'CdrError', 'JointStateLayout', 'WrenchLayout', 'decode_joint_state', 'decode_wrench',
    'joint_values', 'stamp_ns', 'GraphLayouts', 'graph_layouts', 'encode_clock',
    'decode_clock', 'encode_diagnostic_array', 'decode_diagnostic_array',
]

_NS = 1_000_000_000
_HEADER = b'\x00\x01\x00\x00'  # CDR little endian, no options
_STAMP = struct.Struct('<iI')
_STAMP_BE = struct.Struct('>iI')
_U32 = struct.Struct('<I')
_U8 = struct.Struct('<B')


class CdrError(ValueError):
    """The bytes are not a message of the expected type (one-line reason)."""


def stamp_ns(data):
    """Return the header stamp [ns] that leads every stamped message (either endianness).

    ``std_msgs/Header`` comes first in ``WrenchStamped`` and ``JointState``:
    after the 4-byte encapsulation header, ``int32 sec`` and ``uint32 nanosec``.

    Raises
    ------
    CdrError
        If the buffer is shorter than a stamp or its encapsulation is unknown.
    """
    if len(data) < 12:
        raise CdrError(f'CDR buffer of {len(data)} bytes is too short for a header stamp')
    if data[0] != 0 or data[1] not in (0, 1):
        raise CdrError(f'unknown CDR encapsulation {bytes(data[:2]).hex()}')
    sec, nanosec = (_STAMP if data[1] else _STAMP_BE).unpack_from(data, 4)
    return sec * _NS + nanosec


# ------------------------------------------------------------------ writer
class _Writer:
    """Builds a struct format: constant runs bound in, value slots in between.

    Offsets count from the payload start (after the 4-byte CDR header), as CDR
    aligns relative to it.
    """

    def __init__(self):
        self.parts = [('4s', _HEADER, 1)]  # (format, constant or None, unpacked items)
        self.pos = 0
        self._pending = bytearray()

    def _flush(self):
        if self._pending:
            self.parts.append((f'{len(self._pending)}s', bytes(self._pending), 1))
            self._pending = bytearray()

    def const(self, data):
        self._pending += data
        self.pos += len(data)

    def align(self, n):
        self.const(b'\x00' * ((-self.pos) % n))

    def u32(self, value):
        self.align(4)
        self.const(_U32.pack(value))

    def string(self, text):
        raw = text.encode() + b'\x00'
        self.u32(len(raw))
        self.const(raw)

    def stamp(self):
        self.align(4)
        self._flush()
        self.parts.append(('iI', None, 2))
        self.pos += 8

    def doubles(self, count):
        if not count:
            return
        self.align(8)
        self._flush()
        self.parts.append((f'{count}d', None, count))
        self.pos += 8 * count


class _Layout:
    """A compiled layout: one :class:`struct.Struct` for encode and fast decode."""

    def __init__(self, writer):
        writer._flush()
        self._struct = struct.Struct('<' + ''.join(f for f, _, _ in writer.parts))
        self.size = self._struct.size
        # Where each constant and each value slot sits in the unpacked tuple.
        self._unpacked_const, self._var_slices = [], []
        i = 0
        for _, const, n in writer.parts:
            if const is not None:
                self._unpacked_const.append((i, const))
            else:
                self._var_slices.append((i, i + n))
            i += n
        # The same record as a numpy dtype, for encode_many: constants as bytes,
        # the stamp as (int32 sec, uint32 nanosec), value slots as float64.
        dtype, self._const_fields, self._value_fields = [], [], []
        for i, (fmt, const, n) in enumerate(writer.parts):
            if const is not None:
                dtype.append((f'c{i}', 'u1', (len(const),)))
                self._const_fields.append((f'c{i}', np.frombuffer(const, dtype='u1')))
            elif fmt == 'iI':
                dtype += [('sec', '<i4'), ('nanosec', '<u4')]
            else:
                dtype.append((f'v{i}', '<f8', (n,)))
                self._value_fields.append((f'v{i}', n))
        self._dtype = np.dtype(dtype)
        assert self._dtype.itemsize == self.size
        self._pack_groups, self._unpack_fast = _specialize(
            self._struct, writer.parts, self._unpacked_const, self._var_slices)

    def _pack_many(self, t_ns, values):
        """Return the bytes of one message per stamp of ``t_ns``; ``values``: (N, n) per slot."""
        t_ns = np.asarray(t_ns)
        if t_ns.ndim != 1 or not np.issubdtype(t_ns.dtype, np.integer):
            raise ValueError(f't_ns must be a 1-D integer array, got {t_ns.dtype} {t_ns.shape}')
        records = np.empty(t_ns.shape[0], dtype=self._dtype)
        for name, const in self._const_fields:
            records[name] = const
        sec, nanosec = np.divmod(t_ns.astype(np.int64), _NS)
        if sec.size and (sec.min() < -2**31 or sec.max() >= 2**31):
            raise ValueError('a stamp is outside the int32 seconds of a ROS time')
        records['sec'], records['nanosec'] = sec, nanosec
        for (name, n), value in zip(self._value_fields, values, strict=True):
            value = np.asarray(value, dtype=float)
            if value.shape != (t_ns.shape[0], n):
                raise ValueError(f'values must have shape {(t_ns.shape[0], n)},'
                                 f' got {value.shape}')
            records[name] = value
        data, size = records.tobytes(), self.size
        return [data[i:i + size] for i in range(0, len(data), size)]

    def _unpack(self, data):
        """Return the value slots of ``data``, or None if it has another shape."""
        if len(data) != self.size:
            return None
        return self._unpack_fast(data)


def _specialize(packer, parts, consts_at, slices):
    """Return a layout's ``(pack(*groups), unpack(data))``, written out for its slots.

    ``pack`` takes one sequence per value slot and calls ``packer.pack``
    with the constants bound in between; ``unpack`` checks the constants of
    the unpacked tuple and returns the slots' items, or None. Both are the
    layout's loops over its parts unrolled into one expression each (as
    :mod:`dataclasses` writes its methods): an encode takes 23-32 % less
    time, a decode 12-30 % (docs/results.md, "Codecs written out per layout").
    """
    env = {'_pack': packer.pack, '_unpack': packer.unpack}
    args, groups = [], []
    for i, (_, const, _) in enumerate(parts):
        if const is None:
            groups.append(f'g{len(groups)}')
            args.append(f'*{groups[-1]}')
        else:
            env[f'c{i}'] = const
            args.append(f'c{i}')
    checks = ' or '.join(f'items[{i}] != k{n}' for n, (i, _) in enumerate(consts_at)) or 'False'
    env.update({f'k{n}': const for n, (_, const) in enumerate(consts_at)})
    source = (f"def pack({', '.join(groups)}):\n"
              f"    return _pack({', '.join(args)})\n"
              f"def unpack(data):\n"
              f"    items = _unpack(data)\n"
              f"    if {checks}:\n"
              f"        return None\n"
              f"    return [{', '.join(f'items[{a}:{b}]' for a, b in slices)}]\n")
    exec(compile(source, f'<wire layout {packer.format}>', 'exec'), env)  # noqa: S102
    return env['pack'], env['unpack']


class JointStateLayout(_Layout):
    """A ``sensor_msgs/msg/JointState`` with fixed names and filled fields.

    Parameters
    ----------
    names : sequence of str
        Joint names, in order.
    position, velocity, effort : bool
        Which fields hold one value per joint (the others stay empty).
    frame_id : str
        ``header.frame_id`` (empty in this graph).
    """

    def __init__(self, names, position=True, velocity=True, effort=True, frame_id=''):
        self.names = tuple(names)
        self.fields = tuple(f for f, on in (('position', position), ('velocity', velocity),
                                            ('effort', effort)) if on)
        n = len(self.names)
        w = _Writer()
        w.stamp()
        w.string(frame_id)
        w.u32(n)
        for name in self.names:
            w.string(name)
        for field in ('position', 'velocity', 'effort'):
            count = n if field in self.fields else 0
            w.u32(count)
            w.doubles(count)
        super().__init__(w)

    def encode(self, t_ns, *fields):
        """Return the CDR bytes at stamp ``t_ns`` with one sequence per filled field.

        ``fields`` are given in the order position, velocity, effort (only the
        filled ones), each with one float per joint.
        """
        t_ns = int(t_ns)
        return self._pack_groups((t_ns // _NS, t_ns % _NS), *fields)

    def encode_many(self, t_ns, *fields):
        """Return the CDR bytes of N messages, one :meth:`encode` per row, as a list.

        ``t_ns`` is the (N,) integer stamps; ``fields`` one (N, joints) array
        per filled field, in the order of :meth:`encode`.

        Raises
        ------
        ValueError
            If an array has another shape or a stamp does not fit a ROS time.
        """
        return self._pack_many(t_ns, fields)

    def decode(self, data, field, names=None):
        """Return ``(t_ns, values)`` of ``field`` for ``names`` (default: the layout's).

        Bytes of the layout's shape are unpacked in one call; any other
        ``JointState`` is parsed in full and the joints are looked up by name.

        Raises
        ------
        CdrError
            If the bytes are no ``JointState`` or lack ``field`` for a name.
        """
        names = self.names if names is None else tuple(names)
        parts = self._unpack(data)
        if parts is not None and names == self.names and field in self.fields:
            sec, nanosec = parts[0]
            return sec * _NS + nanosec, list(parts[1 + self.fields.index(field)])
        msg = decode_joint_state(data)
        return msg['t_ns'], joint_values(msg, field, names)

    def decode_all(self, data):
        """Return ``(t_ns, [values per filled field])`` in the layout's names and field order.

        One unpack for every field (the hot path reads position and velocity of
        one message); any other ``JointState`` is parsed in full, looked up by name.

        Raises
        ------
        CdrError
            If the bytes are no ``JointState`` or lack a field for a name.
        """
        parts = self._unpack(data)
        if parts is not None:
            sec, nanosec = parts[0]
            return sec * _NS + nanosec, [list(p) for p in parts[1:]]
        msg = decode_joint_state(data)
        return msg['t_ns'], [joint_values(msg, field, self.names) for field in self.fields]


def joint_values(msg, field, names):
    """Return the values of ``field`` for ``names``, in that order.

    Parameters
    ----------
    msg : dict
        A parsed ``JointState`` (:func:`decode_joint_state`).
    field : str
        ``'position'``, ``'velocity'`` or ``'effort'``.
    names : sequence of str

    Raises
    ------
    CdrError
        If a name is missing or the field is shorter than the name list.
    """
    values = msg[field]
    index = {n: i for i, n in enumerate(msg['name'])}
    try:
        return [values[index[n]] for n in names]
    except (KeyError, IndexError):
        raise CdrError(f'JointState lacks {field} for joints {list(names)}'
                       f' (has {list(msg["name"])})') from None


class WrenchLayout(_Layout):
    """A ``geometry_msgs/msg/WrenchStamped`` with a fixed ``frame_id``."""

    def __init__(self, frame_id):
        self.frame_id = frame_id
        w = _Writer()
        w.stamp()
        w.string(frame_id)
        w.doubles(6)
        super().__init__(w)

    def encode(self, t_ns, values):
        """Return the CDR bytes of ``(fx, fy, fz, tx, ty, tz)`` at stamp ``t_ns``."""
        t_ns = int(t_ns)
        return self._pack_groups((t_ns // _NS, t_ns % _NS), values)

    def encode_many(self, t_ns, values):
        """Return the CDR bytes of N wrenches, one :meth:`encode` per row, as a list.

        ``t_ns`` is the (N,) integer stamps, ``values`` the (N, 6) wrenches.

        Raises
        ------
        ValueError
            If an array has another shape or a stamp does not fit a ROS time.
        """
        return self._pack_many(t_ns, [values])

    def decode(self, data):
        """Return ``(t_ns, [fx, fy, fz, tx, ty, tz])`` (any frame id accepted).

        Raises
        ------
        CdrError
            If the bytes are no ``WrenchStamped``.
        """
        parts = self._unpack(data)
        if parts is not None:
            sec, nanosec = parts[0]
            return sec * _NS + nanosec, list(parts[1])
        msg = decode_wrench(data)
        return msg['t_ns'], msg['wrench']


# ------------------------------------------------------------------ full parse
class _Reader:
    def __init__(self, data):
        if len(data) < 4 or bytes(data[:2]) != b'\x00\x01':
            raise CdrError('not a little-endian CDR buffer')
        self.data = data
        self.pos = 4

    def align(self, n):
        self.pos += (-(self.pos - 4)) % n

    def unpack(self, st):
        if self.pos + st.size > len(self.data):
            raise CdrError('CDR buffer ends inside the message')
        out = st.unpack_from(self.data, self.pos)
        self.pos += st.size
        return out

    def u32(self):
        self.align(4)
        return self.unpack(_U32)[0]

    def count(self, item_size):
        n = self.u32()
        # A corrupt length must not allocate or loop beyond the buffer.
        if n * item_size > len(self.data) - self.pos:
            raise CdrError(f'CDR sequence length {n} exceeds the buffer')
        return n

    def string(self):
        n = self.count(1)
        raw = bytes(self.data[self.pos:self.pos + n])
        self.pos += n
        return raw.rstrip(b'\x00').decode('utf-8', errors='replace')

    def header(self):
        self.align(4)
        sec, nanosec = self.unpack(_STAMP)
        return sec * _NS + nanosec, self.string()

    def doubles(self, n):
        if not n:
            return []
        self.align(8)
        return list(self.unpack(struct.Struct(f'<{n}d')))


def decode_joint_state(data):
    """Parse any ``JointState``; return a dict of its fields (``t_ns``, ``name``...).

    Raises
    ------
    CdrError
        If the bytes are not a ``JointState``.
    """
    r = _Reader(data)
    t_ns, frame_id = r.header()
    names = [r.string() for _ in range(r.count(4))]
    out = {'t_ns': t_ns, 'frame_id': frame_id, 'name': names}
    for field in ('position', 'velocity', 'effort'):
        out[field] = r.doubles(r.count(8))
    return out


def decode_wrench(data):
    """Parse any ``WrenchStamped``; return ``{'t_ns', 'frame_id', 'wrench'}``.

    Raises
    ------
    CdrError
        If the bytes are not a ``WrenchStamped``.
    """
    r = _Reader(data)
    t_ns, frame_id = r.header()
    return {'t_ns': t_ns, 'frame_id': frame_id, 'wrench': r.doubles(6)}


def encode_diagnostic_array(t_ns, frame_id, statuses):
    """Return the CDR bytes of a ``diagnostic_msgs/msg/DiagnosticArray``.

    ``statuses``: ``(level, name, message, hardware_id, [(key, value), ...])``
    per ``DiagnosticStatus`` (``level`` an int 0-255, the rest str). Canonical
    CDR as the layouts write it (zero padding, the exact length): what rclpy's
    serializer writes for the same message but for its uninitialised padding.
    A node's status with 17 values: 25 us, against 58 us to build it as
    message objects and serialize them (docs/results.md, "Forced chunk closes
    at 2 kHz").
    """
    parts = [_HEADER]
    pos = 0

    def string(text):
        nonlocal pos
        raw = text.encode()
        pad = (-pos) % 4
        parts.append(b'\x00' * pad + _U32.pack(len(raw) + 1) + raw + b'\x00')
        pos += pad + 5 + len(raw)

    def count(n):
        nonlocal pos
        pad = (-pos) % 4
        parts.append(b'\x00' * pad + _U32.pack(n))
        pos += pad + 4

    t_ns = int(t_ns)
    parts.append(_STAMP.pack(t_ns // _NS, t_ns % _NS))
    pos = 8
    string(frame_id)
    count(len(statuses))
    for level, name, message, hardware_id, values in statuses:
        parts.append(_U8.pack(level))
        pos += 1
        string(name)
        string(message)
        string(hardware_id)
        count(len(values))
        for key, value in values:
            string(key)
            string(value)
    return b''.join(parts)


def decode_diagnostic_array(data):
    """Parse a ``diagnostic_msgs/msg/DiagnosticArray``.

    Returns
    -------
    dict
        ``{'t_ns', 'frame_id', 'status'}``; ``status`` is a list of
        ``{'level': int, 'name', 'message', 'hardware_id', 'values': {key: value}}``.

    Raises
    ------
    CdrError
        If the bytes are not a ``DiagnosticArray``.
    """
    r = _Reader(data)
    t_ns, frame_id = r.header()
    status = []
    for _ in range(r.count(5)):  # level + an empty string's length, at least
        level = r.unpack(_U8)[0]
        name, message, hardware_id = r.string(), r.string(), r.string()
        values = {}
        for _ in range(r.count(8)):
            key = r.string()
            values[key] = r.string()
        status.append({'level': level, 'name': name, 'message': message,
                       'hardware_id': hardware_id, 'values': values})
    return {'t_ns': t_ns, 'frame_id': frame_id, 'status': status}


_CLOCK = struct.Struct('<4siI')


def encode_clock(t_ns):
    """Return the CDR bytes of a ``rosgraph_msgs/msg/Clock`` at ``t_ns``."""
    t_ns = int(t_ns)
    return _CLOCK.pack(_HEADER, t_ns // _NS, t_ns % _NS)


def decode_clock(data):
    """Return the time [ns] of a ``rosgraph_msgs/msg/Clock`` (either endianness).

    Raises
    ------
    CdrError
        If the bytes are no ``Clock``.
    """
    if len(data) != _CLOCK.size:
        raise CdrError(f'a Clock is {_CLOCK.size} CDR bytes, got {len(data)}')
    return stamp_ns(data)


# ------------------------------------------------------------------ the graph's layouts
class GraphLayouts:
    """The joint-state layouts of a graph with ``num_axes`` axes (3 or 5).

    Attributes
    ----------
    names : tuple of str
        The joints (``topics.joint_names(num_axes)``).
    joint_states : JointStateLayout
        Drive state: position and velocity per axis.
    command : JointStateLayout
        Velocity command per axis.
    reference : JointStateLayout
        Proper model on the raw force at ``t_k`` (the axes), then its state at
        ``t_k+1`` (``<axis>_next``, ``topics.reference_joints``); effort = the
        raw force (torque on a rotation), held over the period, on both.
    feedforward : JointStateLayout
        Both feed-forward models on F_v; effort = F_v.
    tissue : JointStateLayout
        Supported object, situation, split; effort[0] = peak of a blow ending now.
    """

    def __init__(self, num_axes=3):
        self.names = topics.joint_names(num_axes)
        self.joint_states = JointStateLayout(self.names, position=True, velocity=True,
                                             effort=False)
        self.command = JointStateLayout(self.names, position=False, velocity=True,
                                        effort=False)
        self.reference = JointStateLayout(topics.reference_joints(self.names))
        self.feedforward = JointStateLayout(topics.feedforward_joints(self.names))
        self.tissue = JointStateLayout(topics.TISSUE_JOINTS, position=True, velocity=False,
                                       effort=True)


@functools.lru_cache(maxsize=None)
def graph_layouts(num_axes):
    """Return the :class:`GraphLayouts` of ``num_axes`` axes (built once per count)."""
    return GraphLayouts(num_axes)
