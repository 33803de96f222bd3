"""A Net F/T simulator speaking RDT over UDP, to run the graph without a sensor (ROS-free).

It answers the RDT requests as the device does (:mod:`chisel_force_sensor.netft`):
a start request streams records at ``rate_hz`` to the address and port it came
from, numbered from 1 (``sample_count`` records, or until a stop if 0); a stop
request ends the stream; a bias request makes the reading at that instant the
zero of every later record. The real device streams at up to 7000 Hz; the
default here is the graph's 1000 Hz, which a Python loop holds on a loaded
machine. For tests it can lose records (``drop_rate``), swap neighbours
(``reorder_rate``) and fall silent after ``silent_after_s`` (a pulled cable:
neither records nor answers from then on). It counts what it did (``sent``,
``dropped``, ``swapped``, ``last_sent``), so that a reader's loss and reorder
counts can be checked against it: a reader that got every datagram sent has
lost ``last_sent - sent`` records and seen ``swapped`` late.
"""

import random
import select
import socket
import time

from .netft import (CMD_BIAS, CMD_START_REALTIME, CMD_STOP, RDT_PORT, Calibration, RdtError,
                    RdtRecord, check_address, decode_request, encode_record)

__all__ = ['NetFTSimulator', 'constant_wrench', 'scenario_wrench']


def constant_wrench(wrench):
    """Return ``wrench_at(t_s)`` giving ``wrench`` [N, N m] at every time."""
    values = [float(v) for v in wrench]
    if len(values) != 6:
        raise ValueError(f'a wrench has 6 values (fx fy fz tx ty tz), got {len(values)}')
    return lambda t_s: values


def scenario_wrench(scenario, dt_s=0.001):
    """Return ``wrench_at(t_s)``: the operator scenario's sample at ``t_s``, zero after its end.

    Parameters
    ----------
    scenario : chisel_force_sensor.scenario.Scenario
    dt_s : float
        Period the scenario is sampled with [s].
    """
    n = scenario.num_samples(dt_s)

    def wrench_at(t_s):
        k = int(t_s / dt_s)
        return list(scenario.sample(k, dt_s)) if k < n else [0.0] * 6
    return wrench_at


class NetFTSimulator:
    """Serve RDT on ``address:port`` from :meth:`serve`.

    Parameters
    ----------
    address : str
        IPv4 address to bind (``127.0.0.1``: loopback only).
    port : int
        UDP port (:data:`~chisel_force_sensor.netft.RDT_PORT`).
    wrench_at : callable
        ``wrench_at(t_s)`` [N, N m] at ``t_s`` since the stream started.
    calibration : Calibration
        Converts it to counts.
    rate_hz : float
        Records per second while streaming.
    status : int
        Status word of every record (0: healthy).
    drop_rate, reorder_rate : float
        Probability that a record is not sent (its sequence number is used up),
        that it is sent after the next one.
    silent_after_s : float, optional
        Send and answer nothing once this long after the first start request.
    seed : int
        Of the random drops and swaps.

    Raises
    ------
    ValueError
        A bad argument (named in the message).
    OSError
        If the port cannot be bound (in use, or an address not on this host).
    """

    def __init__(self, address='127.0.0.1', port=RDT_PORT, wrench_at=None,
                 calibration=Calibration(), rate_hz=1000.0, status=0, drop_rate=0.0,
                 reorder_rate=0.0, silent_after_s=None, seed=0):
        check_address(address)
        if not 0 <= port <= 65535:
            raise ValueError(f'port must be in [0, 65535], got {port}')
        if not 0.0 < rate_hz <= 100000.0:
            raise ValueError(f'rate_hz must be in (0, 100000], got {rate_hz}')
        for name, p in (('drop_rate', drop_rate), ('reorder_rate', reorder_rate)):
            if not 0.0 <= p < 1.0:
                raise ValueError(f'{name} must be in [0, 1), got {p}')
        if silent_after_s is not None and not silent_after_s >= 0.0:
            raise ValueError(f'silent_after_s must be >= 0, got {silent_after_s}')
        if not 0 <= status < 1 << 32:
            raise ValueError(f'status must be a uint32, got {status}')
        self.wrench_at = wrench_at or constant_wrench([0.0] * 6)
        self.calibration = calibration
        self.period_s = 1.0 / rate_hz
        self.status = status
        self.drop_rate = drop_rate
        self.reorder_rate = reorder_rate
        self.silent_after_s = silent_after_s
        self._random = random.Random(seed)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((address, port))
        except OSError:
            self._sock.close()
            raise
        self.address, self.port = self._sock.getsockname()
        self._peer = None
        self._remaining = 0  # records left in a counted stream; None: until stopped
        self._sequence = 0
        self._ft_sequence = 0
        self._t0 = None
        self._first_start = None
        self._bias = (0,) * 6
        self._held = None
        self.requests = 0
        self.bad_requests = 0
        #: Records sent, not sent (``drop_rate``), sent after their successor.
        self.sent = 0
        self.dropped = 0
        self.swapped = 0
        #: The highest sequence number sent in the present stream.
        self.last_sent = 0

    @property
    def streaming(self):
        """A stream is on."""
        return self._peer is not None

    def silent(self, now=None):
        """Whether the simulated sensor has fallen silent."""
        now = time.monotonic() if now is None else now
        return (self.silent_after_s is not None and self._first_start is not None
                and now - self._first_start >= self.silent_after_s)

    def _raw_counts(self, now):
        t = 0.0 if self._t0 is None else now - self._t0
        return self.calibration.counts(self.wrench_at(t))

    def handle(self, data, peer, now=None):
        """Answer one request datagram ``data`` from ``peer``; a bad one is counted."""
        now = time.monotonic() if now is None else now
        try:
            command, count = decode_request(data)
        except RdtError:
            self.bad_requests += 1
            return
        self.requests += 1
        if command == CMD_START_REALTIME:
            self._peer = peer
            self._remaining = count or None
            self._sequence = 0
            self._held = None
            self.last_sent = 0
            self._t0 = now
            if self._first_start is None:
                self._first_start = now
        elif command == CMD_STOP:
            self._peer = None
        elif command == CMD_BIAS:
            self._bias = self._raw_counts(now)

    def _record(self, now):
        self._sequence = (self._sequence + 1) % (1 << 32)
        self._ft_sequence = (self._ft_sequence + 1) % (1 << 32)
        counts = tuple(c - b for c, b in zip(self._raw_counts(now), self._bias))
        return RdtRecord(self._sequence, self._ft_sequence, self.status, counts)

    def _send_one(self, now):
        record = self._record(now)
        peer = self._peer
        last = False
        if self._remaining is not None:
            self._remaining -= 1
            if self._remaining <= 0:
                self._peer, last = None, True  # the counted stream is complete
        if self._random.random() < self.drop_rate:
            self.dropped += 1
            # A held record waits for the next one sent (the end of a counted
            # stream sends it: in order, then).
            out, self._held = ([self._held], None) if last and self._held else ([], self._held)
        elif self._held is None and not last and self._random.random() < self.reorder_rate:
            self._held = record  # sent after the next record
            return
        else:
            out = [record]
            if self._held is not None:
                out.append(self._held)
                self._held = None
                self.swapped += 1
        for r in out:
            try:
                self._sock.sendto(encode_record(r), peer)
                self.sent += 1
                self.last_sent = max(self.last_sent, r.rdt_sequence)
            except OSError:
                pass  # nobody listens there (yet): a real sensor does not care either

    def serve(self, duration_s=None, should_stop=None):
        """Answer requests and stream until ``duration_s`` has passed or ``should_stop()``."""
        end = None if duration_s is None else time.monotonic() + duration_s
        next_send = time.monotonic()
        while should_stop is None or not should_stop():
            now = time.monotonic()
            if end is not None and now >= end:
                return
            if self.streaming and now >= next_send and not self.silent(now):
                self._send_one(now)
                next_send += self.period_s
                if now - next_send > 0.05:
                    next_send = now  # stalled: no burst of records to catch up
            wait = max(0.0, next_send - now) if self.streaming else 0.05
            readable, _, _ = select.select([self._sock], [], [], min(wait, 0.05))
            if readable:
                try:
                    data, peer = self._sock.recvfrom(64)
                except OSError:
                    continue
                if self.silent():
                    continue
                was_streaming = self.streaming
                self.handle(data, peer)
                if self.streaming and not was_streaming:
                    next_send = time.monotonic()

    def close(self):
        """Close the socket."""
        self._sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
