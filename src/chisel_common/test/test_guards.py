"""chisel_common.guards: the publisher guard on real rclpy nodes of one context."""

import time

import rclpy
from sensor_msgs.msg import JointState

from chisel_common.guards import PublisherGuard


def test_publisher_guard_names_a_foreign_publisher_and_clears_when_it_leaves():
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        listener = rclpy.create_node('drive_sim', namespace='/chisel', context=context)
        source = rclpy.create_node('admittance', namespace='/chisel', context=context)
        topic = '/chisel/test_guard/command'
        sub = listener.create_subscription(JointState, topic, lambda m: None, 10)
        guard = PublisherGuard(listener, sub, '/chisel/admittance', recheck_s=0.0)

        def settle(condition):
            deadline = time.monotonic() + 10.0
            while time.monotonic() < deadline and not condition():
                time.sleep(0.01)
            return condition()
        source.create_publisher(JointState, topic, 10)
        assert settle(lambda: sub.get_publisher_count() == 1)
        assert guard.check(time.monotonic_ns()) and guard.foreign == ()
        intruder = rclpy.create_node('intruder', context=context)
        intruder.create_publisher(JointState, topic, 10)
        assert settle(lambda: not guard.check(time.monotonic_ns())
                      and guard.foreign == ('/intruder',)), guard.foreign
        assert guard.detections == 1
        intruder.destroy_node()
        assert settle(lambda: guard.check(time.monotonic_ns())), guard.foreign
        assert guard.foreign == () and guard.detections == 1
    finally:
        rclpy.try_shutdown(context=context)
