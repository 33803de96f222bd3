"""The force sensor node applies the sensor model to what it publishes (in this process)."""

from pathlib import Path
import time

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from chisel_common import topics
from chisel_common.qos import qos_profile
from chisel_force_sensor.scenario import Scenario

DT = 0.001
DT_NS = 1_000_000
SCENARIO = Path(__file__).resolve().parents[3] / 'config' / 'scenarios' / 'default.yaml'


def _joint_states(t_ns, position, velocity):
    """A drive's joint state as rclpy builds it (an independent producer)."""
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(t_ns), 1_000_000_000)
    msg.name = list(topics.joint_names(3))
    msg.position = [float(x) for x in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [0.0] * 3
    return msg


@pytest.fixture
def graph(request):
    from chisel_force_sensor.force_sensor_node import ForceSensorNode
    params = ['timing_mode:=lockstep', 'axes:=3', f'scenario_file:={SCENARIO}',
              'lookahead_samples:=0', 'tare.window_samples:=5', *request.param]
    args = ['--ros-args'] + [a for p in params for a in ('-p', p)]
    rclpy.init(args=args)
    sensor = ForceSensorNode()
    peer = rclpy.create_node('peer', namespace='/chisel_test')
    executor = SingleThreadedExecutor()
    executor.add_node(sensor)
    executor.add_node(peer)
    received = []
    qos = qos_profile('lockstep')
    peer.create_subscription(WrenchStamped, topics.WRENCH, received.append, qos)
    states = peer.create_publisher(JointState, topics.JOINT_STATES, qos)
    client = peer.create_client(Trigger, '/chisel/force_sensor/zero')
    try:
        yield sensor, executor, received, states, client
    finally:
        executor.shutdown()
        sensor.destroy_node()
        peer.destroy_node()
        rclpy.try_shutdown()


def _spin_until(executor, done, timeout_s=5.0):
    end = time.monotonic() + timeout_s
    while not done() and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
    assert done()


def _forces(msgs):
    return np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z,
                      m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z] for m in msgs])


def _zero(executor, client):
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(Trigger.Request())
    _spin_until(executor, future.done)
    return future.result()


@pytest.mark.parametrize('graph', [['bias:=[0.0, 0.5, 0.0, 0.0, 0.0, 0.25]']], indirect=True)
def test_published_samples_carry_the_bias(graph):
    sensor, executor, received, _, client = graph
    assert sensor.operator is None       # scripted, no inertial force: samples run ahead
    sensor.driver._publish_when_matched()
    sensor.driver._send_ahead(9)
    _spin_until(executor, lambda: len(received) >= 10)
    scripted = Scenario.from_yaml(SCENARIO).samples(DT)[:10]
    np.testing.assert_array_equal(_forces(received[:10]),
                                  scripted + [0.0, 0.5, 0.0, 0.0, 0.0, 0.25])
    # Without the drive's motion the zeroing cannot check for rest.
    answer = _zero(executor, client)
    assert not answer.success and 'not measured' in answer.message


@pytest.mark.parametrize('graph', [['inertial_mass_kg:=0.5']], indirect=True)
def test_inertial_force_follows_the_drive_and_zeroing_at_rest(graph):
    sensor, executor, received, states, client = graph
    assert sensor.operator is not None   # samples wait for the drive's state
    _spin_until(executor, lambda: sensor.driver._matched and states.get_subscription_count() > 0)
    velocities = [0.0, 0.0, 0.002, 0.004, 0.004] + [0.0] * 6
    for k, v in enumerate(velocities):
        states.publish(_joint_states(k * DT_NS, [0.0] * 3, [0.0, v, 0.0]))
        _spin_until(executor, lambda: len(received) > k)
    scripted = Scenario.from_yaml(SCENARIO).samples(DT)[:len(velocities)]
    accel = np.diff([velocities[0]] + velocities) / DT
    expected = scripted.copy()
    expected[:, 1] -= 0.5 * accel
    np.testing.assert_allclose(_forces(received), expected, rtol=1e-12, atol=1e-12)
    answer = _zero(executor, client)     # the last 5 samples at rest
    assert answer.success, answer.message
    np.testing.assert_allclose(sensor.sensor.offset, scripted[-5:].mean(axis=0), rtol=1e-12)
    states.publish(_joint_states(len(velocities) * DT_NS, [0.0] * 3, [0.0, 0.02, 0.0]))
    _spin_until(executor, lambda: len(received) > len(velocities))
    for k in range(len(velocities) + 1, len(velocities) + 5):
        states.publish(_joint_states(k * DT_NS, [0.0] * 3, [0.0, 0.02, 0.0]))
        _spin_until(executor, lambda: len(received) > k)
    answer = _zero(executor, client)
    assert not answer.success and 'moves' in answer.message


@pytest.mark.parametrize('mode', ['realtime', 'lockstep'])
def test_a_realtime_sensor_evaluates_its_scenario_before_it_samples(mode, monkeypatch):
    # Realtime: every block of the run and one past it, evaluated at start
    # (Scenario.prefetch), so that none is evaluated in a control period.
    from chisel_force_sensor.force_sensor_node import ForceSensorNode
    from chisel_force_sensor.scenario import BLOCK_SIZE
    asked = []
    prefetch = Scenario.prefetch
    monkeypatch.setattr(Scenario, 'prefetch',
                        lambda self, dt, n: asked.append((dt, n)) or prefetch(self, dt, n))
    rclpy.init(args=['--ros-args', '-p', f'timing_mode:={mode}', '-p', 'axes:=3',
                     '-p', f'scenario_file:={SCENARIO}'])
    try:
        sensor = ForceSensorNode()
        n = sensor.num_samples
        sensor.destroy_node()
    finally:
        rclpy.try_shutdown()
    assert asked == ([(DT, n + BLOCK_SIZE)] if mode == 'realtime' else [])
