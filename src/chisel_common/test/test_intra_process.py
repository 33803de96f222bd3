"""chisel_common.intra_process and .context: delivery past DDS inside one process.

A node gets its process's delivery only through the :class:`ProcessContext` it
is handed; a context without one (a node a test builds) changes nothing.
"""

import contextlib
import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

from chisel_common import topics
from chisel_common.context import ProcessContext
from chisel_common.intra_process import IntraProcess, IntraProcessPublisher, ServedSubscription
from chisel_common.loop import ControlLoop
from chisel_common.qos import qos_profile
from chisel_common.wire import graph_layouts


def test_a_context_without_a_loop_has_no_intra_process_delivery():
    assert ProcessContext().hidden_subscribers(topics.WRENCH) == 0
    with pytest.raises(ValueError, match='intra_process'):
        ProcessContext(intra_process=IntraProcess(['force_sensor']))


@contextlib.contextmanager
def _realtime_node(name):
    """A realtime-mode rclpy node ``/chisel/<name>`` in its own context, destroyed after."""
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node(name, namespace='/chisel', context=context)
        node.mode = 'realtime'
        yield node
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_a_standalone_context_makes_plain_rclpy_endpoints():
    # No loop, no delivery: DDS publishers and subscriptions, an rcl timer.
    with _realtime_node('force_sensor') as node:
        standalone = ProcessContext()
        qos = qos_profile('realtime')
        pub = standalone.publisher(node, JointState, topics.WRENCH, qos)
        assert not isinstance(pub, IntraProcessPublisher)
        sub = standalone.subscribe(node, JointState, topics.JOINT_STATES, lambda d: None, qos,
                                   raw=True)
        assert sub.topic_name == topics.JOINT_STATES and hasattr(sub, 'get_publisher_count')
        timer = standalone.create_timer(node, 0.0025, lambda: None)
        assert timer.timer_period_ns == 2_500_000
        timer.cancel()


@pytest.mark.parametrize('with_loop', [False, True])
def test_a_released_nodes_subscription_callbacks_do_not_run(with_loop):
    # rclpy's EventsExecutor can still call a subscription's callback for a
    # message it queued before a lifecycle cleanup destroyed the subscription;
    # the node's driver is gone by then (a drive died so). The callback rclpy
    # holds is called here as the executor would call it.
    with _realtime_node('drive_sim') as node:
        loop = ControlLoop() if with_loop else None
        process = ProcessContext(loop=loop)
        got = []
        sub = process.subscribe(node, JointState, topics.COMMAND, got.append,
                                qos_profile('realtime', subscription=True), raw=True)
        sub.callback(b'first')
        process.release(node)
        sub.callback(b'after the release')
        assert got == [b'first']
        if with_loop:
            assert loop.activity == 1  # the dropped call is no activity either


def test_loop_spin_drains_the_delivery_it_is_given():
    clock = [0]
    loop = ControlLoop(clock_ns=lambda: clock[0])
    intra = IntraProcess(['drive_sim'])
    got = []
    intra.add_subscriber(topics.JOINT_STATES, got.append)
    loop.create_timer(0.001, lambda: intra.post(topics.JOINT_STATES, clock[0]))

    class _Executor:
        def spin_once(self, timeout_sec):
            clock[0] += max(int(timeout_sec * 1e9), 10_000)
    loop.spin(_Executor(), lambda: len(got) < 3, intra_process=intra)
    assert len(got) == 3 and all(t % 1_000_000 < 20_000 for t in got)  # delivered at once


def test_background_subscribers_run_after_the_cycle_in_their_order():
    # The recorder observes every topic; the cycle's callbacks (and what they
    # publish) run first, then the recorder's calls in publication order.
    intra = IntraProcess(['force_sensor', 'virtual_model', 'admittance'])
    calls = []

    def model(data):
        calls.append(('model', data))
        intra.post(topics.REFERENCE, data + 1)
        intra.post(topics.FEEDFORWARD, data + 1)

    def controller(data):
        calls.append(('controller', data))
        intra.post(topics.COMMAND, data + 1)

    def recorder(topic):
        return lambda data: calls.append(('recorder ' + topic, data))
    recorders = {t: recorder(t) for t in (topics.WRENCH, topics.REFERENCE,
                                          topics.FEEDFORWARD, topics.COMMAND)}
    for topic, callback in recorders.items():
        intra.add_subscriber(topic, callback, background=True)
    intra.add_subscriber(topics.WRENCH, model)
    intra.add_subscriber(topics.FEEDFORWARD, controller)
    intra.post(topics.WRENCH, 0)
    assert intra.drain() == 6
    assert calls == [('model', 0), ('controller', 1),
                     ('recorder ' + topics.WRENCH, 0), ('recorder ' + topics.REFERENCE, 1),
                     ('recorder ' + topics.FEEDFORWARD, 1), ('recorder ' + topics.COMMAND, 2)]
    # Removed, a background subscriber's queued calls go with it.
    intra.post(topics.WRENCH, 10)
    intra.remove_subscriber(topics.WRENCH, recorders[topics.WRENCH])
    calls.clear()
    intra.drain()
    assert ('recorder ' + topics.WRENCH, 10) not in calls
    assert calls[-1] == ('recorder ' + topics.COMMAND, 12)


def test_intra_process_serves_only_the_topics_published_here():
    intra = IntraProcess(['force_sensor', 'virtual_model'])
    assert intra.topics == {topics.WRENCH, topics.REFERENCE, topics.FEEDFORWARD, topics.TISSUE}

    class _Node:
        def __init__(self, mode):
            self.mode = mode
    assert intra.serves(_Node('realtime'), topics.WRENCH)
    # Lock-step too: its ring's one DDS hop is then /clock (docs/graph.md).
    assert intra.serves(_Node('lockstep'), topics.WRENCH)
    assert not intra.serves(_Node('replay'), topics.WRENCH)  # no such mode: DDS
    assert not intra.serves(_Node('realtime'), topics.COMMAND)  # its publisher is elsewhere
    assert not intra.serves(_Node('realtime'), topics.DIAGNOSTICS)


def test_intra_process_delivers_the_bytes_in_order_and_dds_readers_still_get_them():
    # Real rclpy nodes of one process: a served subscriber gets the published
    # bytes from the loop's drain, in publication order, with no DDS reader;
    # a guarded one keeps a DDS reader that only counts publishers; a reader
    # in another context (another process, for DDS) gets every message over DDS.
    intra = IntraProcess(['drive_sim', 'virtual_model', 'admittance'])
    loop = ControlLoop()
    process = ProcessContext(loop, intra)
    here, there = rclpy.Context(), rclpy.Context()
    rclpy.init(context=here)
    rclpy.init(context=there)
    try:
        drive = rclpy.create_node('drive_sim', namespace='/chisel', context=here)
        model = rclpy.create_node('virtual_model', namespace='/chisel', context=here)
        controller = rclpy.create_node('admittance', namespace='/chisel', context=here)
        for node in (drive, model, controller):
            node.mode = 'realtime'
        qos = qos_profile('realtime')
        pub = process.publisher(drive, JointState, topics.JOINT_STATES, qos)
        assert isinstance(pub, IntraProcessPublisher)
        got_model, got_controller = [], []
        served = process.subscribe(model, JointState, topics.JOINT_STATES, got_model.append,
                                   qos, raw=True)
        assert isinstance(served, ServedSubscription)
        guarded = process.subscribe(controller, JointState, topics.JOINT_STATES,
                                    got_controller.append, qos, raw=True, guarded=True)
        assert model.count_subscribers(topics.JOINT_STATES) == 1  # the guard's reader only
        layout = graph_layouts(3).joint_states
        sent = [layout.encode(k * 1_000_000, [0.001 * k] * 3, [0.0] * 3) for k in range(5)]

        def settle(condition, spin=None):
            deadline = time.monotonic() + 10.0
            while time.monotonic() < deadline and not condition():
                if spin is not None:
                    spin.spin_once(timeout_sec=0.01)
                else:
                    time.sleep(0.01)
            return condition()
        # The guard's DDS reader sees the publisher (the intruder check's count).
        assert settle(lambda: guarded.get_publisher_count() == 1)
        before = loop.activity
        for data in sent[:2]:
            pub.publish(data)
        assert got_model == [] and got_controller == []  # delivered by the loop, not inside
        assert intra.drain() == 4

        def guard_copy():
            # The last message the guard's DDS reader holds (depth 1), or None.
            time.sleep(0.2)  # Fast DDS delivers within publish; ample either way
            with guarded.handle:
                taken = guarded.handle.take_message(JointState, True)
            return None if taken is None else taken[0]
        # Its only DDS reader a guard's: nothing goes to DDS (the guard counts
        # publishers, its copy would be dropped).
        assert intra.guard_readers(topics.JOINT_STATES) == 1
        assert guard_copy() is None
        assert got_model == sent[:2] and got_controller == sent[:2]
        assert loop.activity == before + 4
        # The barrier counts the served subscriber without a DDS reader.
        assert intra.hidden_subscribers(topics.JOINT_STATES) == 1
        assert process.hidden_subscribers(topics.JOINT_STATES) == 1
        assert pub.get_subscription_count() == 2
        # A reader elsewhere: every later message reaches it over DDS.
        outside = rclpy.create_node('observer', context=there)
        heard = []
        outside.create_subscription(JointState, topics.JOINT_STATES,
                                    lambda m: heard.append(bytes(m)), qos, raw=True)
        executor = SingleThreadedExecutor(context=there)
        executor.add_node(outside)
        assert settle(lambda: pub.get_subscription_count() == 3)
        # Reliable, volatile: published once the reader is matched, it arrives.
        time.sleep(0.2)
        for data in sent[2:]:
            pub.publish(data)
        assert settle(lambda: len(heard) == 3, executor)
        assert heard == sent[2:]
        assert guard_copy() == sent[-1]  # published to DDS now, the guard's reader gets it too
        intra.drain()
        assert got_model == sent and got_controller == sent
        executor.shutdown()
    finally:
        rclpy.try_shutdown(context=here)
        rclpy.try_shutdown(context=there)
