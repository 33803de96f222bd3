"""``chisel play`` over real DDS: a separate process publishes, this one subscribes raw."""

import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

WORKSPACE = Path(__file__).resolve().parents[1]
BAG_SECONDS = 1.5


@pytest.fixture(scope='module')
def dds_env():
    return dict(os.environ)   # the session's own DDS domain (conftest.py, ros_domain)


@pytest.fixture(scope='module')
def sim_bag(tmp_path_factory):
    from chisel_analysis.config import load_config
    from chisel_analysis.simulator import simulate_to_bag
    from chisel_force_sensor.scenario import Scenario

    config = load_config(WORKSPACE / 'config' / 'chisel.yaml')
    wrench = Scenario.from_yaml(WORKSPACE / 'config' / 'scenarios' / 'default.yaml').samples(
        0.001)[:int(BAG_SECONDS * 1000)]
    bag = tmp_path_factory.mktemp('play') / 'bag'
    simulate_to_bag(config, wrench, bag)
    return bag


class RawListener:
    """Subscribes serialized to the given topics in a spinning thread."""

    def __init__(self, topics_and_types):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('play_listener', context=self.context)
        self.received = {t: [] for t, _ in topics_and_types}
        qos = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
        for topic, cls in topics_and_types:
            self.node.create_subscription(
                cls, topic, lambda data, t=topic: self.received[t].append(
                    (time.monotonic(), bytes(data))), qos, raw=True)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.running = True
        self.thread.start()

    def _spin(self):
        while self.running:
            self.executor.spin_once(timeout_sec=0.05)

    def close(self):
        import rclpy
        self.running = False
        self.thread.join(timeout=5)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def run_play(env, bag, *args, timeout=60):
    return subprocess.run([sys.executable, '-m', 'chisel_cli.cli', 'play', str(bag),
                           '--wait-for-subscribers', '1', *args],
                          env=env, capture_output=True, text=True, timeout=timeout)


def expected_messages(bag, topic):
    from chisel_bag.reader import read_messages
    return [m.data for m in read_messages(bag, topics=[topic])]


# The player runs at normal priority: a test beside it (another worker) slowed a 2x
# playback of 0.75 s to 1.28 s in a fresh clone (conftest.py).
@pytest.mark.serial
@pytest.mark.parametrize('rate', [1.0, 2.0])
def test_play_publishes_every_message_with_its_timing(dds_env, sim_bag, rate):
    from sensor_msgs.msg import JointState
    from geometry_msgs.msg import WrenchStamped

    topics = [('/chisel/drive/command', JointState),
              ('/chisel/force_sensor/wrench', WrenchStamped)]
    listener = RawListener(topics)
    try:
        result = run_play(dds_env, sim_bag, '--rate', str(rate), '--topics',
                          *[t for t, _ in topics])
        time.sleep(0.5)
    finally:
        listener.close()
    assert result.returncode == 0, result.stderr
    for topic, _ in topics:
        got = listener.received[topic]
        assert [data for _, data in got] == expected_messages(sim_bag, topic), topic
    # The playback's own duration (first to last publish) is what --rate sets;
    # receive times in a Python executor arrive in batches and are too noisy.
    match = re.search(r'in ([0-9.]+) s \(bag span ([0-9.]+) s', result.stdout)
    wall, span = float(match.group(1)), float(match.group(2))
    assert span == pytest.approx(BAG_SECONDS - 0.001, abs=1e-9)
    assert wall == pytest.approx(span / rate, rel=0.05)
    received = listener.received[topics[0][0]]
    assert received[-1][0] - received[0][0] > 0.5 * span / rate  # not dumped at once


def test_remap_and_clock(dds_env, sim_bag):
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    listener = RawListener([('/replayed/command', JointState), ('/clock', Clock)])
    try:
        result = run_play(dds_env, sim_bag, '--rate', '4', '--topics', '/chisel/drive/command',
                          '--remap', '/chisel/drive/command:=/replayed/command', '--clock', '200')
        time.sleep(0.5)
    finally:
        listener.close()
    assert result.returncode == 0, result.stderr
    assert len(listener.received['/replayed/command']) == int(BAG_SECONDS * 1000)
    from rclpy.serialization import deserialize_message
    clocks = [deserialize_message(d, Clock).clock for _, d in listener.received['/clock']]
    times = [c.sec + c.nanosec * 1e-9 for c in clocks]
    assert len(times) > 10 and times == sorted(times)
    assert 0.0 <= times[0] < 0.1 and times[-1] <= BAG_SECONDS


def test_unknown_topic_is_a_one_line_error(dds_env, sim_bag):
    result = subprocess.run([sys.executable, '-m', 'chisel_cli.cli', 'play', str(sim_bag),
                             '--topics', '/nope'], env=dds_env, capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip().count('\n') == 0 and '/nope' in result.stderr


def test_play_into_the_recorder_gives_identical_bytes_and_counts(dds_env, sim_bag, tmp_path):
    from chisel_bag.reader import read_messages
    from chisel_bringup.graph import executable
    from chisel_common import topics

    out = tmp_path / 'rerecorded'
    recorder = subprocess.Popen(
        [executable('chisel_bag', 'recorder'), '--ros-args', '-p', f'output_dir:={out}',
         '-p', 'topics:=' + ','.join(topics.GRAPH_TOPICS)],
        env=dds_env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        result = run_play(dds_env, sim_bag)
        assert result.returncode == 0, result.stderr
        time.sleep(1.0)
    finally:
        recorder.send_signal(2)
        recorder.wait(20)
    assert recorder.returncode == 0, recorder.stderr.read()
    for topic in topics.GRAPH_TOPICS:
        original = [m.data for m in read_messages(sim_bag, topics=[topic])]
        again = [m.data for m in read_messages(out, topics=[topic])]
        assert again == original, topic
