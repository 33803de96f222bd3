"""chisel_common.loop.clock_ns: a node's ROS time in integer nanoseconds, as rclpy tells it.

Real rclpy over real DDS: with ``use_sim_time`` the node's time is what its
own TimeSource took from ``/clock`` (published by a node in another context),
and ``clock_ns`` must read it as ``node.get_clock().now()`` does, before the
first message (0) and after each. Without sim time it is the system clock.
"""

import time

from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from chisel_common import topics
from chisel_common.loop import clock_ns
from chisel_common.messages import stamp_from_ns
from chisel_common.testing import spin_until, spun_node


def test_clock_ns_reads_the_sim_time_the_node_took_from_clock():
    sim = [Parameter('use_sim_time', Parameter.Type.BOOL, True)]
    with spun_node('sim_reader', parameter_overrides=sim) as (node, rx), \
            spun_node('clock_source') as (source, tx):
        now_ns = clock_ns(node)
        assert now_ns() == node.get_clock().now().nanoseconds == 0
        pub = source.create_publisher(Clock, topics.CLOCK, 10)
        spin_until((rx, tx), 20.0, lambda: pub.get_subscription_count() >= 1)
        assert pub.get_subscription_count() >= 1
        for t_ns in (1_000_000, 2_345_678_901, 3_000_000_007):
            pub.publish(Clock(clock=stamp_from_ns(t_ns)))
            spin_until((rx, tx), 10.0, lambda t=t_ns: now_ns() == t)
            assert now_ns() == t_ns
            assert node.get_clock().now().nanoseconds == t_ns


def test_clock_ns_is_the_system_clock_without_sim_time():
    with spun_node('wall_reader') as (node, _):
        assert clock_ns(node) is time.time_ns
