"""The ATI Net F/T's RDT protocol over UDP and a client that keeps the newest record (ROS-free).

RDT (Raw Data Transfer, ATI manual 9620-05-NET FT), every field in network
byte order:

* request, 8 bytes: ``uint16`` header ``0x1234``, ``uint16`` command, ``uint32``
  sample count (0: stream until told to stop). Commands: :data:`CMD_STOP`,
  :data:`CMD_START_REALTIME` (high-speed realtime streaming), :data:`CMD_BIAS`
  (software bias: the present reading becomes zero);
* record, 36 bytes, sent to the address and port the request came from:
  ``uint32`` rdt_sequence, ``uint32`` ft_sequence, ``uint32`` status, then six
  ``int32`` counts ``Fx Fy Fz Tx Ty Tz``. Force = counts / counts_per_force,
  torque = counts / counts_per_torque.

:class:`NetFTClient` drains its socket without blocking and keeps the newest
record; it counts lost records (gaps in ``rdt_sequence`` that no late record
filled), reordered ones (a record of a gap arriving after a newer one: counted,
not used), duplicated ones and malformed datagrams (not 36 bytes: dropped; a
record has no header of its own, its size is what can be checked), and
:meth:`NetFTClient.sample` rejects a record older than ``max_age_s`` or whose
status word has a bit of ``status_mask`` set (docs/design.md, "The Net F/T
source").
"""

from collections import deque
from dataclasses import dataclass
import ipaddress
import math
import socket
import struct
import time

__all__ = [
    'RDT_PORT', 'RDT_HEADER', 'CMD_STOP', 'CMD_START_REALTIME', 'CMD_BIAS', 'REQUEST_SIZE',
    'RECORD_SIZE', 'RdtError', 'RdtRecord', 'Calibration', 'NetFTSample', 'NetFTClient',
    'encode_request', 'decode_request', 'encode_record', 'decode_record', 'check_address',
]

#: The Net F/T's RDT port.
RDT_PORT = 49152
#: First field of every request.
RDT_HEADER = 0x1234
#: Stop streaming.
CMD_STOP = 0x0000
#: Start realtime high-speed streaming.
CMD_START_REALTIME = 0x0002
#: Set the software bias: the present reading becomes zero.
CMD_BIAS = 0x0042

_REQUEST = struct.Struct('!HHI')
_RECORD = struct.Struct('!III6i')
#: Bytes of a request.
REQUEST_SIZE = _REQUEST.size
#: Bytes of a record.
RECORD_SIZE = _RECORD.size
_SEQ_MOD = 1 << 32
_SEQ_HALF = 1 << 31
#: Gaps remembered, so that a late record is told from a duplicate.
_MISSING_KEPT = 4096
_COMMANDS = (CMD_STOP, CMD_START_REALTIME, CMD_BIAS)


class RdtError(ValueError):
    """A datagram is not a valid RDT request or record; the message is one line."""


@dataclass(frozen=True)
class RdtRecord:
    """One RDT record: sequence numbers, status word, the six raw counts."""

    rdt_sequence: int
    ft_sequence: int
    status: int
    counts: tuple


def encode_request(command, sample_count=0):
    """Return the 8 bytes of an RDT request.

    Raises
    ------
    RdtError
        If ``command`` is not one of the three commands or ``sample_count`` not a uint32.
    """
    if command not in _COMMANDS:
        raise RdtError(f'unknown RDT command 0x{command:04x}')
    if not 0 <= sample_count < _SEQ_MOD:
        raise RdtError(f'sample_count must be in [0, 2^32), got {sample_count}')
    return _REQUEST.pack(RDT_HEADER, command, sample_count)


def decode_request(data):
    """Return ``(command, sample_count)`` of an RDT request.

    Raises
    ------
    RdtError
        Wrong size, header or command.
    """
    if len(data) != REQUEST_SIZE:
        raise RdtError(f'an RDT request has {REQUEST_SIZE} bytes, got {len(data)}')
    header, command, count = _REQUEST.unpack(data)
    if header != RDT_HEADER:
        raise RdtError(f'RDT header must be 0x{RDT_HEADER:04x}, got 0x{header:04x}')
    if command not in _COMMANDS:
        raise RdtError(f'unknown RDT command 0x{command:04x}')
    return command, count


def encode_record(record):
    """Return the 36 bytes of ``record`` (:class:`RdtRecord`).

    Raises
    ------
    RdtError
        A field out of its type's range.
    """
    try:
        return _RECORD.pack(record.rdt_sequence, record.ft_sequence, record.status,
                            *record.counts)
    except struct.error as exc:
        raise RdtError(f'cannot encode RDT record: {exc}') from None


def decode_record(data):
    """Return the :class:`RdtRecord` of a 36-byte datagram.

    Raises
    ------
    RdtError
        If it has another size.
    """
    if len(data) != RECORD_SIZE:
        raise RdtError(f'an RDT record has {RECORD_SIZE} bytes, got {len(data)}')
    seq, ft_seq, status, *counts = _RECORD.unpack(data)
    return RdtRecord(seq, ft_seq, status, tuple(counts))


def check_address(address):
    """Return ``address`` if it is an IPv4 address literal (the Net F/T's), else raise.

    Raises
    ------
    ValueError
        With a message naming the value.
    """
    try:
        ipaddress.IPv4Address(address)
    except ValueError:
        raise ValueError(f'expected an IPv4 address such as 192.168.1.1, got {address!r}') \
            from None
    return address


@dataclass(frozen=True)
class Calibration:
    """Counts per unit of the sensor's calibration (ATI's defaults: 1 000 000 each).

    Attributes
    ----------
    counts_per_force : float
        Counts per N.
    counts_per_torque : float
        Counts per N m.
    """

    counts_per_force: float = 1e6
    counts_per_torque: float = 1e6

    def __post_init__(self):
        for name in ('counts_per_force', 'counts_per_torque'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value <= 0.0:
                raise ValueError(f'{name} must be a finite number > 0, got {value!r}')

    def wrench(self, counts):
        """Return ``[fx, fy, fz, tx, ty, tz]`` [N, N m] of six counts."""
        cf, ct = float(self.counts_per_force), float(self.counts_per_torque)
        return [counts[0] / cf, counts[1] / cf, counts[2] / cf,
                counts[3] / ct, counts[4] / ct, counts[5] / ct]

    def counts(self, wrench):
        """Return the six counts nearest ``wrench`` [N, N m] (the simulator's inverse)."""
        scale = (self.counts_per_force,) * 3 + (self.counts_per_torque,) * 3
        return tuple(int(round(w * s)) for w, s in zip(wrench, scale))


@dataclass(frozen=True)
class NetFTSample:
    """What :meth:`NetFTClient.sample` makes of the newest record.

    Attributes
    ----------
    wrench : list of float or None
        ``fx fy fz tx ty tz`` [N, N m]; None if rejected.
    reason : str or None
        Why it was rejected: ``'no record'``, ``'stale'`` or ``'status'``.
    age_ns : int or None
        Time since the newest record was received [ns].
    record : RdtRecord or None
    """

    wrench: list
    reason: str
    age_ns: int
    record: RdtRecord


class NetFTClient:
    """A Net F/T's RDT stream: requests sent, records drained, the newest kept.

    The socket is connected to the sensor, so the kernel drops datagrams from
    anyone else. Nothing here blocks or raises on what the network delivers: a
    malformed datagram, a lost, late or duplicated record and a refused send
    are counted.

    Parameters
    ----------
    address : str
        The sensor's IPv4 address.
    port : int
        Its RDT port (:data:`RDT_PORT`).
    calibration : Calibration
    max_age_s : float
        :meth:`sample` rejects a record received longer ago than this [s].
    status_mask : int
        :meth:`sample` rejects a record whose status word has one of these bits
        set (0: use every record whatever its status).
    receive_buffer_bytes : int
        The socket's receive buffer; what arrives beyond it while nobody drains is lost.

    Raises
    ------
    ValueError
        A bad address, port, age or mask (the message names it).
    OSError
        If the socket cannot be made.
    """

    def __init__(self, address, port=RDT_PORT, calibration=Calibration(), max_age_s=0.003,
                 status_mask=0xFFFFFFFF, receive_buffer_bytes=1 << 16):
        self.address = check_address(address)
        if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
            raise ValueError(f'port must be an integer in [1, 65535], got {port!r}')
        self.port = port
        if not (isinstance(max_age_s, (int, float)) and math.isfinite(max_age_s)
                and max_age_s > 0.0):
            raise ValueError(f'max_age_s must be a finite number > 0, got {max_age_s!r}')
        if isinstance(status_mask, bool) or not isinstance(status_mask, int) \
                or not 0 <= status_mask < _SEQ_MOD:
            raise ValueError(f'status_mask must be an integer in [0, 2^32), got {status_mask!r}')
        self.calibration = calibration
        self.max_age_ns = int(round(max_age_s * 1e9))
        self.status_mask = status_mask
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, receive_buffer_bytes)
        self._sock.setblocking(False)
        self._sock.connect((address, port))
        self._buffer = bytearray(RECORD_SIZE + 1)  # one more: a longer datagram shows
        #: The newest record, or None before the first.
        self.newest = None
        #: When it was received [ns], on the clock :meth:`poll` was given.
        self.newest_rx_ns = None
        self._new_stream = False
        self._missing = set()  # sequence numbers of the gaps, the newest _MISSING_KEPT
        self._missing_order = deque()
        #: Datagrams of the right size received (whether used or not).
        self.records = 0
        #: Sequence numbers skipped and not (yet) received late.
        self.lost = 0
        #: Records of a gap that arrived after a newer one (not used: older).
        self.reordered = 0
        #: Records received twice, or too late to be told from a duplicate.
        self.duplicates = 0
        #: Datagrams of another size than a record's (dropped).
        self.malformed = 0
        self.send_errors = 0
        self.rejected = {'no record': 0, 'stale': 0, 'status': 0}

    @property
    def peer(self):
        """``'address:port'`` of the sensor."""
        return f'{self.address}:{self.port}'

    def start(self, sample_count=0):
        """Ask for realtime streaming of ``sample_count`` records (0: until stopped).

        The next record's sequence starts anew. Return whether the request was sent.
        """
        # The device numbers a new stream's records from 1: the gap and order
        # checks restart with it (the newest record stays, and keeps ageing).
        self._new_stream = True
        return self._send(CMD_START_REALTIME, sample_count)

    def stop(self):
        """Ask the sensor to stop streaming."""
        return self._send(CMD_STOP)

    def bias(self):
        """Send the software-bias command (the reading at that instant becomes zero)."""
        return self._send(CMD_BIAS)

    def _send(self, command, sample_count=0):
        try:
            self._sock.send(encode_request(command, sample_count))
        except OSError:
            self.send_errors += 1  # e.g. an ICMP refusal of an earlier datagram
            return False
        return True

    def poll(self, now_ns=None):
        """Drain every datagram waiting; return how many records were taken as newest.

        Parameters
        ----------
        now_ns : int, optional
            The receive time to stamp them with (default: ``time.monotonic_ns()``).
        """
        now_ns = time.monotonic_ns() if now_ns is None else now_ns
        taken = 0
        while True:
            try:
                n = self._sock.recv_into(self._buffer)
            except BlockingIOError:
                return taken
            except OSError:
                # An ICMP "port unreachable" from an earlier send: nobody listens there.
                self.send_errors += 1
                continue
            if n != RECORD_SIZE:
                self.malformed += 1
                continue
            record = decode_record(bytes(self._buffer[:RECORD_SIZE]))
            if self._take(record):
                self.newest = record
                self.newest_rx_ns = now_ns
                taken += 1

    def _take(self, record):
        self.records += 1
        last = self.newest
        if last is None or self._new_stream:
            self._new_stream = False
            self._missing.clear()
            self._missing_order.clear()
            return True
        seq = record.rdt_sequence
        step = (seq - last.rdt_sequence) % _SEQ_MOD
        if step == 0 or step >= _SEQ_HALF:
            # Older than the newest: a late record fills its gap; not used either way.
            if seq in self._missing:
                self._missing.discard(seq)
                self.lost -= 1
                self.reordered += 1
            else:
                self.duplicates += 1
            return False
        self.lost += step - 1
        for k in range(max(1, step - _MISSING_KEPT), step):
            self._remember_missing((last.rdt_sequence + k) % _SEQ_MOD)
        return True

    def _remember_missing(self, seq):
        self._missing.add(seq)
        self._missing_order.append(seq)
        if len(self._missing_order) > _MISSING_KEPT:
            self._missing.discard(self._missing_order.popleft())

    def age_ns(self, now_ns):
        """Time since the newest record arrived [ns], or None before the first."""
        return None if self.newest_rx_ns is None else now_ns - self.newest_rx_ns

    def sample(self, now_ns):
        """Return the newest record as a :class:`NetFTSample`: scaled, or rejected and counted."""
        record, age = self.newest, self.age_ns(now_ns)
        if record is None:
            reason = 'no record'
        elif age > self.max_age_ns:
            reason = 'stale'
        elif record.status & self.status_mask:
            reason = 'status'
        else:
            return NetFTSample(self.calibration.wrench(record.counts), None, age, record)
        self.rejected[reason] += 1
        return NetFTSample(None, reason, age, record)

    def close(self):
        """Close the socket (send :meth:`stop` first to end the stream)."""
        self._sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
