"""The virtual model node in this process (a real rclpy context, no graph needed)."""

import time

import numpy as np
import pytest
import rclpy
from sensor_msgs.msg import JointState

from chisel_common import topics
from chisel_common.testing import RawListener
from chisel_common.wire import WrenchLayout, graph_layouts


@pytest.fixture
def node():
    from chisel_virtual_model.virtual_model_node import VirtualModelNode
    rclpy.init(args=['--ros-args', '-p', 'timing_mode:=realtime'])
    n = VirtualModelNode()
    try:
        yield n
    finally:
        n.destroy_node()
        rclpy.try_shutdown()


def test_a_resync_moves_the_reference_onto_the_drive_and_counts_in_it(node):
    # A break longer than resync_gap_s (50 ms, here the sensor silent for
    # 80 ms) re-syncs the models to the drive: the reference of that cycle
    # sits on the drive's position and its counter says so, once.
    wire, wrench = graph_layouts(3), WrenchLayout(topics.SENSOR_FRAME)

    def cycle(x_d, fx):
        t_ns = node._now_ns()
        node._on_state(wire.joint_states.encode(t_ns, x_d, [0.0] * 3))
        node._on_wrench(wrench.encode(t_ns, [fx, 0.0, 0.0, 0.0, 0.0, 0.0]))

    with RawListener(JointState, topics.REFERENCE) as listener:
        assert listener.wait_for(lambda: node.pub_reference.get_subscription_count() == 1)
        for _ in range(100):  # 2 N on x in air: the reference moves off the drive at 0
            cycle([0.0, 0.0, 0.0], 2.0)
        time.sleep(0.08)
        for _ in range(20):   # the drive is elsewhere now
            cycle([0.003, 0.0, 0.0], 2.0)
        listener.wait_for(lambda: len(listener.messages) >= 120)
    got = listener.messages
    assert len(got) == 120
    names = topics.reference_joints(topics.AXES)
    layout = graph_layouts(3).reference
    position = np.array([layout.decode(bytes(d), 'position', names)[1] for d in got])
    count, x = position[:, -1], position[:, 0]
    assert (count[:100] == 0).all() and (count[100:] == 1).all(), count
    assert node.resyncs == 1
    assert abs(x[99]) > 1e-4, x[99]  # moved away before the break
    assert x[100] == 0.003           # the re-synced cycle: on the drive


def test_in_a_process_of_its_own_the_drive_states_are_taken_when_a_wrench_arrives():
    # A model node with a control loop and no drive beside it (one process per
    # node, as `ros2 run` starts it) keeps a DDS reader on the joint states that
    # the executor does not dispatch: the states a drive in another process
    # published are taken when a wrench arrives, each with its reception time,
    # and the cycle uses the newest.
    from rclpy.parameter import Parameter

    from chisel_common.context import ProcessContext
    from chisel_common.loop import ControlLoop
    from chisel_common.qos import qos_profile
    from chisel_virtual_model.virtual_model_node import VirtualModelNode
    here, there = rclpy.Context(), rclpy.Context()
    rclpy.init(context=here)
    rclpy.init(context=there)
    try:
        node = VirtualModelNode(process_context=ProcessContext(ControlLoop()), context=here,
                                parameter_overrides=[Parameter('timing_mode', value='realtime')])
        drive = rclpy.create_node('drive_sim', namespace='/chisel', context=there)
        pub = drive.create_publisher(JointState, topics.JOINT_STATES, qos_profile('realtime'))
        assert not [s for s in node.subscriptions if s.topic_name == topics.JOINT_STATES]
        give_up = time.monotonic() + 10.0
        while pub.get_subscription_count() < 1 and time.monotonic() < give_up:
            time.sleep(0.01)
        assert pub.get_subscription_count() == 1  # the endpoint is on the graph
        wire, wrench = graph_layouts(3), WrenchLayout(topics.SENSOR_FRAME)
        sent_ns = time.time_ns()
        for x in (0.001, 0.002):
            pub.publish(wire.joint_states.encode(node._now_ns(), [x, 0.0, 0.0], [0.0] * 3))
        time.sleep(0.2)  # delivered to the reader meanwhile; nothing dispatched
        assert node.driver._latest_state is None
        node._on_wrench(wrench.encode(node._now_ns(), [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
        assert node.driver._latest_state == [0.002, 0.0, 0.0]
        assert sent_ns <= node.driver._latest_state_rx_ns <= time.time_ns() - 100_000_000
        assert node.cycles == 1
        drive.destroy_node()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=here)
        rclpy.try_shutdown(context=there)
