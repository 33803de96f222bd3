"""The Net F/T simulator answers RDT on loopback as the device does (read with plain sockets)."""

import errno
import socket
import struct
import threading
import time

import pytest

from chisel_force_sensor.netft import Calibration
from chisel_force_sensor.netft_sim import NetFTSimulator, constant_wrench, scenario_wrench
from chisel_force_sensor.scenario import Scenario

REQUEST = '>HHI'
RECORD = '>IIIiiiiii'


@pytest.fixture
def serve():
    """Start a simulator in a thread; yield ``(start(**kwargs) -> (sim, sock))``."""
    running = []

    def start(**kwargs):
        sim = NetFTSimulator('127.0.0.1', 0, **kwargs)
        stop = threading.Event()
        thread = threading.Thread(target=sim.serve, kwargs={'should_stop': stop.is_set})
        thread.start()
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.connect(('127.0.0.1', sim.port))
        sock.settimeout(2.0)
        running.append((sim, stop, thread, sock))
        return sim, sock

    try:
        yield start
    finally:
        for sim, stop, thread, sock in running:
            stop.set()
            thread.join()
            sim.close()
            sock.close()


def _send(sock, command, count=0):
    sock.send(struct.pack(REQUEST, 0x1234, command, count))


def _records(sock, n):
    return [struct.unpack(RECORD, sock.recv(64)) for _ in range(n)]


def _drain(sock, quiet_s=0.2):
    """Return the records that arrive until none came for ``quiet_s``."""
    out = []
    sock.settimeout(quiet_s)
    try:
        while True:
            out.append(struct.unpack(RECORD, sock.recv(64)))
    except (socket.timeout, BlockingIOError):
        return out
    finally:
        sock.settimeout(2.0)


def test_streams_the_wrench_in_counts_and_stops(serve):
    wrench = [1.25, -0.5, 3.0, 0.01, -0.02, 0.5]
    sim, sock = serve(wrench_at=constant_wrench(wrench), status=0x40,
                      calibration=Calibration(counts_per_force=1e6, counts_per_torque=2e5))
    _send(sock, 0x0002)
    records = _records(sock, 20)
    assert [r[0] for r in records] == list(range(1, 21))
    assert all(r[2] == 0x40 for r in records)
    assert records[-1][3:] == (1_250_000, -500_000, 3_000_000, 2_000, -4_000, 100_000)
    _send(sock, 0x0000)
    _drain(sock)
    assert _drain(sock) == []
    _send(sock, 0x0002, 5)  # a counted stream, numbered from 1 again
    assert [r[0] for r in _drain(sock)] == [1, 2, 3, 4, 5]


def test_bias_zeroes_the_following_records(serve):
    sim, sock = serve(wrench_at=constant_wrench([2.0, 0.0, -1.0, 0.0, 0.1, 0.0]))
    _send(sock, 0x0002)
    assert _records(sock, 1)[0][3:] == (2_000_000, 0, -1_000_000, 0, 100_000, 0)
    _send(sock, 0x0042)
    time.sleep(0.1)
    _drain(sock, 0.0)
    assert _records(sock, 5)[-1][3:] == (0,) * 6


def test_streams_a_scenario_from_its_start(serve):
    scenario = Scenario.from_dict({'scenario': {
        'name': 'step', 'description': 'A step on fy.', 'duration_s': 60.0,
        'channels': {'fy': [{'type': 'constant', 'start_s': 0.0, 'end_s': 60.0,
                             'value': -4.5}]}}})
    sim, sock = serve(wrench_at=scenario_wrench(scenario))
    _send(sock, 0x0002)
    assert _records(sock, 3)[-1][3:] == (0, -4_500_000, 0, 0, 0, 0)


def test_drops_and_swaps_records(serve):
    sim, sock = serve(drop_rate=0.2, reorder_rate=0.2, rate_hz=2000.0, seed=3)
    _send(sock, 0x0002)
    seqs = [r[0] for r in _records(sock, 300)]
    steps = [b - a for a, b in zip(seqs, seqs[1:])]
    assert any(s > 1 for s in steps)  # lost
    assert any(s < 0 for s in steps)  # reordered
    assert len(set(seqs)) == len(seqs)


def test_falls_silent_and_counts_bad_requests(serve):
    sim, sock = serve(silent_after_s=0.3)
    sock.send(b'\x12\x34\x00')
    _send(sock, 0x0002)
    assert len(_records(sock, 10)) == 10
    time.sleep(0.4)
    _drain(sock, 0.0)
    _send(sock, 0x0002)  # nobody answers any more
    assert _drain(sock, 0.3) == []
    assert sim.bad_requests == 1


def test_a_port_in_use_is_refused(serve):
    sim, _ = serve()
    with pytest.raises(OSError) as info:
        NetFTSimulator('127.0.0.1', sim.port)
    assert info.value.errno == errno.EADDRINUSE
