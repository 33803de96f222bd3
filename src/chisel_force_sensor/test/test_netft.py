"""RDT encode/decode against hand-packed bytes, and the client against real UDP sockets."""

import socket
import struct
import time

import pytest

from chisel_force_sensor.netft import (CMD_BIAS, CMD_START_REALTIME, CMD_STOP, Calibration,
                                       NetFTClient, RdtError, RdtRecord, decode_record,
                                       decode_request, encode_record, encode_request)

# The layouts as the ATI manual prints them, packed here by hand (network order).
REQUEST = '>HHI'
RECORD = '>IIIiiiiii'


def test_requests_are_the_manuals_bytes():
    assert encode_request(CMD_START_REALTIME) == struct.pack(REQUEST, 0x1234, 0x0002, 0)
    assert encode_request(CMD_STOP) == struct.pack(REQUEST, 0x1234, 0x0000, 0)
    assert encode_request(CMD_BIAS) == struct.pack(REQUEST, 0x1234, 0x0042, 0)
    assert encode_request(CMD_START_REALTIME, 10) == b'\x12\x34\x00\x02\x00\x00\x00\x0a'
    assert decode_request(struct.pack(REQUEST, 0x1234, 0x0042, 7)) == (CMD_BIAS, 7)


@pytest.mark.parametrize('data, what', [
    (struct.pack(REQUEST, 0x4321, 2, 0), 'header'),
    (struct.pack(REQUEST, 0x1234, 0x0099, 0), 'command'),
    (struct.pack(REQUEST, 0x1234, 2, 0) + b'\0', 'bytes'),
])
def test_bad_requests_are_refused(data, what):
    with pytest.raises(RdtError, match=what):
        decode_request(data)


def test_records_are_the_manuals_bytes():
    counts = (1, -2, 2_000_000_000, -2_147_483_648, 2_147_483_647, 0)
    data = struct.pack(RECORD, 0xFFFFFFFF, 17, 0x80000001, *counts)
    record = decode_record(data)
    assert record == RdtRecord(0xFFFFFFFF, 17, 0x80000001, counts)
    assert encode_record(record) == data
    for size in (0, 35, 37):
        with pytest.raises(RdtError, match='36 bytes'):
            decode_record(bytes(size))
    with pytest.raises(RdtError):
        encode_record(RdtRecord(1, 1, 0, (2 ** 31, 0, 0, 0, 0, 0)))


def test_calibration_scales_counts_and_refuses_bad_values():
    cal = Calibration(counts_per_force=1_000_000, counts_per_torque=1_000_000_000)
    assert cal.wrench((1_500_000, -250_000, 3, 7, -1_000_000_000, 5)) == [
        1.5, -0.25, 3 / 1e6, 7 / 1e9, -1.0, 5 / 1e9]
    for bad in (0.0, -1.0, float('nan'), float('inf'), True):
        with pytest.raises(ValueError, match='counts_per_force'):
            Calibration(counts_per_force=bad)


@pytest.mark.parametrize('kwargs, what', [
    ({'address': 'netft.local'}, 'IPv4'), ({'address': '300.1.2.3'}, 'IPv4'),
    ({'address': ''}, 'IPv4'), ({'port': 0}, 'port'), ({'port': 65536}, 'port'),
    ({'max_age_s': 0.0}, 'max_age_s'), ({'status_mask': -1}, 'status_mask'),
])
def test_client_refuses_bad_arguments(kwargs, what):
    args = {'address': '127.0.0.1', 'port': 49152, **kwargs}
    with pytest.raises(ValueError, match=what):
        NetFTClient(**args)


@pytest.fixture
def sensor():
    """A UDP socket on loopback playing the sensor, the client connected to it."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(('127.0.0.1', 0))
    sock.settimeout(2.0)
    client = NetFTClient('127.0.0.1', sock.getsockname()[1],
                         Calibration(counts_per_force=1e6, counts_per_torque=1e3),
                         max_age_s=0.005)
    try:
        yield sock, client
    finally:
        client.close()
        sock.close()


def _request(sock):
    # The kernel's pick of a port may be one DDS discovery of some domain sends
    # to: only the client's 8-byte datagrams are requests.
    while True:
        data, peer = sock.recvfrom(2048)
        if len(data) == 8 and data[:2] == b'\x12\x34':
            return struct.unpack(REQUEST, data), peer


def _poll_until(client, records, timeout_s=2.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        client.poll()
        seen = client.records + client.malformed
        if seen >= records:
            return
        time.sleep(0.001)
    raise AssertionError(f'only {seen} of {records} datagrams arrived')


def _record(seq, counts=(0,) * 6, status=0):
    return struct.pack(RECORD, seq, seq // 2, status, *counts)


def test_client_requests_and_counts_what_arrives(sensor):
    sock, client = sensor
    assert client.start() and client.bias() and client.stop()
    (start, peer), (bias, _), (stop, _) = _request(sock), _request(sock), _request(sock)
    assert start == (0x1234, 0x0002, 0)
    assert bias == (0x1234, 0x0042, 0)
    assert stop == (0x1234, 0x0000, 0)
    # 1 2 3 | 5 (4 missing) | 4 late: fills its gap, not used | 5 again: a duplicate |
    # three malformed (35, 37 bytes; a request's 8 bytes) | 8 (6, 7 lost).
    for seq in (1, 2, 3, 5, 4, 5):
        sock.sendto(_record(seq, (seq, 0, 0, 0, 0, 0)), peer)
    sock.sendto(_record(6)[:35], peer)
    sock.sendto(_record(6) + b'\0', peer)
    sock.sendto(struct.pack(REQUEST, 0x1234, 0x0002, 0), peer)
    sock.sendto(_record(8, (1_234_567, -2, 3, 4_000, -5, 6), status=0), peer)
    _poll_until(client, 10)
    assert (client.records, client.lost, client.reordered, client.duplicates,
            client.malformed) == (7, 2, 1, 1, 3)
    assert client.newest.rdt_sequence == 8
    sample = client.sample(client.newest_rx_ns)
    assert sample.reason is None
    assert sample.wrench == [1_234_567 / 1e6, -2 / 1e6, 3 / 1e6, 4_000 / 1e3, -5 / 1e3, 6 / 1e3]


def test_datagrams_from_elsewhere_never_arrive(sensor):
    sock, client = sensor
    client.start()
    _, peer = _request(sock)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
        other.sendto(_record(1, (9, 9, 9, 9, 9, 9)), peer)
    sock.sendto(_record(1, (1, 0, 0, 0, 0, 0)), peer)
    _poll_until(client, 1)
    time.sleep(0.05)
    client.poll()
    assert client.records == 1 and client.newest.counts[0] == 1


def test_the_sequence_wraps_around(sensor):
    sock, client = sensor
    client.start()
    _, peer = _request(sock)
    for seq in (0xFFFFFFFE, 0xFFFFFFFF, 0, 2):
        sock.sendto(_record(seq), peer)
    _poll_until(client, 4)
    assert (client.lost, client.reordered, client.newest.rdt_sequence) == (1, 0, 2)
    for seq in (1, 0xFFFFFFFF):  # late across the wrap: 1 filled its gap, the other twice
        sock.sendto(_record(seq), peer)
    _poll_until(client, 6)
    assert (client.lost, client.reordered, client.duplicates) == (0, 1, 1)
    assert client.newest.rdt_sequence == 2


def test_a_stale_or_failing_record_is_rejected(sensor):
    sock, client = sensor
    assert client.sample(0).reason == 'no record'
    client.start()
    _, peer = _request(sock)
    sock.sendto(_record(1, (1_000_000, 0, 0, 0, 0, 0)), peer)
    _poll_until(client, 1)
    rx = client.newest_rx_ns
    assert client.sample(rx + 5_000_000).wrench == [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    stale = client.sample(rx + 5_000_001)
    assert stale.wrench is None and stale.reason == 'stale' and stale.age_ns == 5_000_001
    sock.sendto(_record(2, status=0x20000000), peer)
    _poll_until(client, 2)
    assert client.sample(client.newest_rx_ns).reason == 'status'
    client.status_mask = 0
    assert client.sample(client.newest_rx_ns).wrench == [0.0] * 6
    assert client.rejected == {'no record': 1, 'stale': 1, 'status': 1}


def test_sending_to_nobody_is_counted_not_raised():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(('127.0.0.1', 0))
        port = probe.getsockname()[1]
    with NetFTClient('127.0.0.1', port) as client:
        client.start()
        time.sleep(0.05)
        client.poll()  # the ICMP refusal of the start request
        client.start()
        assert client.send_errors >= 1
        assert client.records == 0 and client.sample(time.monotonic_ns()).reason == 'no record'


def test_a_new_stream_starts_its_numbering_anew(sensor):
    sock, client = sensor
    client.start()
    _, peer = _request(sock)
    for seq in (1, 2, 3):
        sock.sendto(_record(seq), peer)
    _poll_until(client, 3)
    client.start()  # the device numbers the records of the new stream from 1
    sock.sendto(_record(1, (5, 0, 0, 0, 0, 0)), peer)
    _poll_until(client, 4)
    assert (client.lost, client.reordered, client.newest.counts[0]) == (0, 0, 5)


def test_the_counts_match_what_the_simulator_did():
    """Against the simulator's own tally: every datagram it sent, its drops and late sends."""
    import threading

    from chisel_force_sensor.netft_sim import NetFTSimulator, constant_wrench
    wrench = [1.5, -2.25, 0.125, 0.002, -0.0035, 0.5]
    cal = Calibration(counts_per_force=1e6, counts_per_torque=1e5)
    with NetFTSimulator('127.0.0.1', 0, constant_wrench(wrench), cal, rate_hz=2000.0,
                        drop_rate=0.05, reorder_rate=0.05, seed=11) as sim:
        stop = threading.Event()
        thread = threading.Thread(target=sim.serve, kwargs={'should_stop': stop.is_set})
        thread.start()
        try:
            with NetFTClient('127.0.0.1', sim.port, cal, receive_buffer_bytes=1 << 20) as client:
                n = 2000  # a counted stream: 2000 records
                assert client.start(n)
                end = time.monotonic() + 20.0
                while not (sim.sent and not sim.streaming and client.records >= sim.sent) \
                        and time.monotonic() < end:
                    client.poll()
                    time.sleep(0.0005)
                time.sleep(0.05)
                client.poll()
        finally:
            stop.set()
            thread.join()
    assert sim.dropped > 0 and sim.swapped > 0
    print(f'simulator: {sim.sent} sent of {n}, {sim.dropped} dropped, {sim.swapped} late;'
          f' client: {client.records} records, {client.lost} lost, {client.reordered}'
          f' reordered, {client.duplicates} duplicates')
    assert client.records == sim.sent
    assert client.newest.rdt_sequence == sim.last_sent
    # A drop after the last record sent is no gap the client can see.
    assert client.lost == sim.last_sent - sim.sent == sim.dropped - (n - sim.last_sent)
    assert client.reordered == sim.swapped and client.duplicates == 0
    assert client.sample(client.newest_rx_ns).wrench == [
        round(w * s) / s for w, s in zip(wrench, [1e6] * 3 + [1e5] * 3)]
