"""Canonical CDR bytes for the graph's message types.

``rclpy.serialization.serialize_message`` of the PyPI Jazzy wheels (rclpy
7.1.6) returns a buffer sized by an upper bound: the bytes past the message's
end, and the alignment padding inside it, are left uninitialised. The payload
decodes, but the same message gives different bytes from call to call and
strict readers (``rosbags``) reject the trailing garbage. :func:`canonicalize`
walks the CDR encoding of the types this workspace writes itself, copies every
value byte, zeroes the padding and cuts the buffer at the message's end, so a
simulator bag is byte-for-byte reproducible and readable everywhere.
"""

import struct

__all__ = ['canonicalize', 'CANONICAL_TYPES']


class _Walker:
    def __init__(self, data):
        self.src = data
        self.out = bytearray(data[:2]) + b'\x00\x00'
        self.pos = 4

    def align(self, n):
        pad = (-(self.pos - 4)) % n
        self.out += b'\x00' * pad
        self.pos += pad

    def take(self, n):
        chunk = self.src[self.pos:self.pos + n]
        if len(chunk) != n:
            raise ValueError('CDR buffer ends inside the message')
        self.out += chunk
        self.pos += n
        return chunk

    def uint32(self):
        self.align(4)
        return struct.unpack('<I', self.take(4))[0]

    def string(self):
        n = self.uint32()
        self.take(n)

    def header(self):
        self.align(4)
        self.take(8)  # builtin_interfaces/Time: int32 sec, uint32 nanosec
        self.string()

    def doubles(self, count):
        if count:
            self.align(8)
            self.take(8 * count)

    def double_sequence(self):
        self.doubles(self.uint32())


def _joint_state(w):
    w.header()
    for _ in range(w.uint32()):
        w.string()
    for _ in range(3):  # position, velocity, effort
        w.double_sequence()


def _wrench_stamped(w):
    w.header()
    w.doubles(6)


def _clock(w):
    w.align(4)
    w.take(8)


_WALKERS = {
    'sensor_msgs/msg/JointState': _joint_state,
    'geometry_msgs/msg/WrenchStamped': _wrench_stamped,
    'rosgraph_msgs/msg/Clock': _clock,
}

#: The types :func:`canonicalize` knows.
CANONICAL_TYPES = tuple(_WALKERS)


def canonicalize(data, type_name):
    """Return the canonical little-endian CDR bytes of a serialized message.

    Parameters
    ----------
    data : bytes
        Serialized message (CDR, little endian).
    type_name : str
        One of :data:`CANONICAL_TYPES`.

    Raises
    ------
    ValueError
        For an unknown type, a big-endian buffer, or a buffer that ends early.
    """
    walker_fn = _WALKERS.get(type_name)
    if walker_fn is None:
        raise ValueError(f'canonicalize: unsupported type {type_name!r}')
    if bytes(data[:2]) != b'\x00\x01':
        raise ValueError('canonicalize: expected a little-endian CDR buffer')
    w = _Walker(bytes(data))
    walker_fn(w)
    return bytes(w.out)
