"""chisel_common.context.PolledSubscription: messages taken on the loop, not dispatched.

Real rclpy over real DDS: a publisher in one context, a node with a polled
subscription in another, both spun by rclpy's EventsExecutor (the processes'
executor). The subscription must be on the DDS graph as the node's, the
executor must never dispatch it (``dispatched`` stays 0), and one ``take`` must
return every message published, in order, each with a reception time between
its send and the take.
"""

import time

import rclpy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from chisel_common import topics
from chisel_common.context import GraphNode, ProcessContext
from chisel_common.loop import ControlLoop
from chisel_common.qos import realtime_qos
from chisel_common.testing import spin_until, spun_node


def test_a_polled_subscription_is_the_nodes_endpoint_and_is_taken_not_dispatched():
    with spun_node('recorder', '/chisel') as (node, rx), \
            spun_node('drive_sim', '/chisel') as (sender, tx):
        process = ProcessContext(loop=ControlLoop())
        # Built after the node was added to its executor, as a node's
        # subscriptions are (the executor reads the node's list on each update).
        polled = process.polled_subscription(node, JointState, topics.JOINT_STATES,
                                             realtime_qos(depth=1000))
        assert polled is not None and polled.topic_name == topics.JOINT_STATES
        pub = sender.create_publisher(JointState, topics.JOINT_STATES, realtime_qos())
        spin_until((rx, tx), 20.0, lambda: pub.get_subscription_count() == 1)
        assert pub.get_subscription_count() == 1
        infos = node.get_subscriptions_info_by_topic(topics.JOINT_STATES)
        assert [(i.node_name, i.node_namespace) for i in infos] == [('recorder', '/chisel')]

        sent, sent_ns = [], []
        for k in range(50):
            # Published serialized (CDR's padding bytes are not defined twice alike).
            sent.append(serialize_message(JointState(name=['x', 'y', 'z'],
                                                     position=[0.001 * k] * 3)))
            sent_ns.append(time.time_ns())
            pub.publish(sent[-1])
        # The executor spins meanwhile: it must not dispatch the subscription,
        # so the reader keeps every message.
        spin_until((rx, tx), 1.0)
        assert polled.dispatched == 0
        before_take = time.time_ns()
        got = polled.take()
        assert [d for d, _ in got] == sent
        assert all(s <= t <= before_take for s, (_, t) in zip(sent_ns, got))
        assert polled.take() == []
        process.release(node)  # destroys it: its endpoint leaves the graph
        spin_until((rx, tx), 20.0, lambda: pub.get_subscription_count() == 0)
        assert pub.get_subscription_count() == 0
        assert polled.take() == []  # destroyed: nothing, no error


def test_no_polled_subscription_without_a_loop():
    with spun_node('recorder', '/chisel') as (node, _):
        assert ProcessContext().polled_subscription(
            node, JointState, topics.JOINT_STATES, realtime_qos()) is None


def test_a_polled_subscription_is_destroyed_with_its_node():
    # Not in rclpy's list of the node's subscriptions: GraphNode.destroy_node
    # destroys it (ProcessContext.release) before rclpy destroys the node.
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        process = ProcessContext(loop=ControlLoop())
        node = GraphNode('recorder', process, context=context)
        polled = process.polled_subscription(node, JointState, topics.JOINT_STATES,
                                             realtime_qos())
        # Its QoS event handlers stay the node's (their warnings are logged) ...
        handlers = list(polled._sub.event_handlers)
        assert handlers and all(h in list(node.waitables) for h in handlers)
        assert not polled.destroyed
        node.destroy_node()
        assert polled.destroyed and polled.take() == []
        # ... until it is destroyed.
        assert not any(h in list(node.waitables) for h in handlers)
    finally:
        rclpy.try_shutdown(context=context)
