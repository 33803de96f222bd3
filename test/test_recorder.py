"""The recorder as a real process: finalized on SIGINT/SIGTERM, repairable after SIGKILL."""

import signal
import time

import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from chisel_common import topics

STORE = get_typestore(Stores.ROS2_JAZZY)


def _decode_all(bag_dir):
    counts = {}
    with AnyReader([bag_dir], default_typestore=STORE) as reader:
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
    return counts


def _start(processes, tmp_path, name='bag'):
    # A realtime sensor at 1 kHz and the recorder on its wrench topic.
    processes.start('force_sensor', '-p', 'timing_mode:=realtime')
    recorder = processes.start('recorder', '-p', f'output_dir:={tmp_path / name}',
                               '-p', f'topics:={topics.WRENCH}',
                               '-p', 'custom_data:=chisel.controller=two_dof;chisel.note=kill',
                               params_file=False)
    return recorder


def _wait_for_first_flush(bag_dir, timeout_s=20.0):
    mcap = bag_dir / f'{bag_dir.name}_0.mcap'
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if mcap.exists() and mcap.stat().st_size > 10_000:
            return
        time.sleep(0.05)
    raise AssertionError(f'{mcap} never grew')


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signal_finalizes_the_bag(processes, tmp_path, sig):
    recorder = _start(processes, tmp_path)
    _wait_for_first_flush(tmp_path / 'bag')
    time.sleep(1.0)
    recorder.send_signal(sig)
    assert recorder.wait(10) == 0
    assert (tmp_path / 'bag' / 'metadata.yaml').is_file()
    assert _decode_all(tmp_path / 'bag')[topics.WRENCH] > 500
    # Its topic from another process is taken from the DDS reader every 10 ms
    # (recorder_node.TAKE_PERIOD_S), not dispatched: no sample between the first
    # and the last recorded is missing (the sensor stamps sample k at t0 + k ms),
    # and each log time is the reception's, after the sample's stamp.
    stamps, receptions = [], []
    with AnyReader([tmp_path / 'bag'], default_typestore=STORE) as reader:
        for conn, log_time, raw in reader.messages():
            stamp = reader.deserialize(raw, conn.msgtype).header.stamp
            stamps.append(stamp.sec * 10**9 + stamp.nanosec)
            receptions.append(log_time)
    assert {b - a for a, b in zip(stamps, stamps[1:])} == {1_000_000}
    assert all(0 < r - s < 10**9 for s, r in zip(stamps, receptions))
    # Every channel carries the publisher's QoS and the RIHS01 type hash.
    from chisel_bag.definitions import type_description_hash
    from chisel_bag.info import bag_info
    for topic in bag_info(tmp_path / 'bag').topics:
        assert 'reliability: reliable' in topic.offered_qos_profiles, topic
        assert topic.type_hash == type_description_hash(topic.type_name)
        assert topic.type_hash.startswith('RIHS01_')


def test_sigkill_then_repair_loses_at_most_the_last_second(processes, tmp_path):
    from chisel_bag.repair import repair_bag
    recorder = _start(processes, tmp_path)
    bag_dir = tmp_path / 'bag'
    _wait_for_first_flush(bag_dir)
    t_start = time.monotonic()
    time.sleep(3.0)
    recorder.send_signal(signal.SIGKILL)
    recorder.wait(10)
    recorded_for = time.monotonic() - t_start
    assert not (bag_dir / 'metadata.yaml').exists()  # killed: never finalized
    result = repair_bag(bag_dir)
    counts = _decode_all(bag_dir)
    assert counts[topics.WRENCH] == result.message_count
    # The sensor runs at 1 kHz; the writer flushes at least once a second, so
    # everything but the last second (less a 10 % allowance for a loaded
    # machine's timer) is on disk.
    assert counts[topics.WRENCH] >= 0.9 * 1000 * (recorded_for - 1.0), counts
    # The run facts survive: they are written at the start of the file too.
    from chisel_bag.info import bag_info
    assert bag_info(bag_dir).custom_data == {'chisel.controller': 'two_dof',
                                             'chisel.note': 'kill'}
