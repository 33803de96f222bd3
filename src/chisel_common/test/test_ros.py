"""chisel_common.ros: latency statistics, the control loop, the rclpy glue's guards."""

import numpy as np
import pytest

from chisel_common import ros


def _nearest_rank(values, q):
    v = np.sort(values)
    return v[max(1, int(np.ceil(q * v.size))) - 1]


@pytest.mark.parametrize('scale', [3e-4, 8e-3])  # mostly in the histogram / many beyond it
def test_latency_percentiles_match_nearest_rank_within_a_bin(scale):
    values = np.random.default_rng(3).exponential(scale, 20_000)
    stats = ros.LatencyStats(range_s=0.02, bin_s=2e-6)
    for v in values:
        stats.add(float(v))
    summary = stats.summary()
    assert stats.count == values.size
    assert summary['max'] == values.max()
    for key, q in (('p50', 0.5), ('p99', 0.99), ('p99.9', 0.999)):
        exact = _nearest_rank(values, q)
        # The upper edge of the bin holding the rank: at most one bin above
        # (2 us within 20 ms, 0.1 ms beyond).
        assert exact <= summary[key] <= exact + (2e-6 if exact < 0.02 else 1e-4), key


def test_latency_stats_memory_is_constant_when_every_latency_is_long():
    # An overloaded graph: every latency beyond the fine range, some beyond 2 s.
    stats = ros.LatencyStats()
    values = np.concatenate([np.linspace(0.02, 0.5, 50_000), [3.0, 4.0]])
    for v in values:
        stats.add(float(v))
    assert not hasattr(stats, '_beyond')
    summary = stats.summary()
    for key, q in (('p50', 0.5), ('p99', 0.99), ('p99.9', 0.999)):
        exact = _nearest_rank(values, q)
        assert exact <= summary[key] <= exact + 1e-4, key
    assert summary['max'] == 4.0


def test_latency_stats_empty_and_negative():
    stats = ros.LatencyStats()
    assert stats.summary() == {}
    stats.add(-1e-6)  # a clock step backwards counts as zero latency
    assert stats.summary()['p50'] <= 2e-6


class _Executor:
    """Stands in for the EventsExecutor: spin_once advances the fake clock."""

    def __init__(self, clock):
        self.clock = clock
        self.waits = []

    def spin_once(self, timeout_sec):
        self.waits.append(timeout_sec)
        self.clock[0] += max(int(timeout_sec * 1e9), 10_000)


def test_control_loop_fires_aligned_deadlines_in_order():
    clock = [5_250_000]
    loop = ros.ControlLoop(clock_ns=lambda: clock[0])
    calls = []
    loop.create_timer(0.001, lambda: calls.append(('sensor', clock[0])), order=1)
    loop.create_timer(0.001, lambda: calls.append(('drive', clock[0])), order=0)
    loop.spin(_Executor(clock), lambda: len(calls) < 6)
    # Deadlines are multiples of the period; the drive (order 0) first, both in
    # the same wake-up.
    names = [n for n, _ in calls]
    assert names[:4] == ['drive', 'sensor', 'drive', 'sensor']
    times = [t for _, t in calls]
    assert times[0] == times[1] and times[0] % 1_000_000 == 0
    assert times[2] - times[0] == 1_000_000


def test_control_loop_runs_idle_work_before_the_deadline_only():
    clock = [0]
    loop = ros.ControlLoop(clock_ns=lambda: clock[0])
    loop.create_timer(0.001, lambda: None)
    budgets = []

    def work(until_ns):
        budgets.append(until_ns - clock[0])
        return False
    loop.add_idle_work(work)
    loop.spin(_Executor(clock), lambda: clock[0] < 5_000_000)
    assert budgets and all(b <= 1_000_000 - ros.ControlLoop.IDLE_MARGIN_NS for b in budgets)


def test_control_loop_sleeps_until_just_before_the_deadline():
    clock = [100_000]
    loop = ros.ControlLoop(clock_ns=lambda: clock[0], wake_early_ns=150_000)
    fired = []
    loop.create_timer(0.001, lambda: fired.append(clock[0]))
    executor = _Executor(clock)
    loop.spin(executor, lambda: len(fired) < 3)
    sleeps = [w for w in executor.waits if w > 0.0]
    # Each sleep ends 150 us before a deadline; the rest is polling.
    assert sleeps and max(sleeps) <= (1_000_000 - 150_000) * 1e-9
    assert all(t % 1_000_000 < 20_000 for t in fired)  # fired within a poll of it


def test_wake_early_comes_from_the_environment(monkeypatch):
    monkeypatch.delenv('CHISEL_WAKE_EARLY_US', raising=False)
    assert ros.ControlLoop().wake_early_ns == ros.ControlLoop.WAKE_EARLY_NS == 0
    monkeypatch.setenv('CHISEL_WAKE_EARLY_US', '150')
    assert ros.ControlLoop().wake_early_ns == 150_000
    for bad in ('-1', 'soon', '5000'):
        monkeypatch.setenv('CHISEL_WAKE_EARLY_US', bad)
        with pytest.raises(ros.StartupError, match='CHISEL_WAKE_EARLY_US'):
            ros.ControlLoop()


def test_loop_timer_period_can_change():
    loop = ros.ControlLoop(clock_ns=lambda: 0)
    timer = loop.create_timer(0.0025, lambda: None)
    timer.timer_period_ns = 1_000_000
    assert timer.timer_period_ns == 1_000_000 and timer.deadline_ns is None


class _NodeWithoutOverrides:
    def get_name(self):
        return 'virtual_model'


def test_missing_private_overrides_is_a_loud_startup_error():
    with pytest.raises(ros.StartupError, match='_parameter_overrides'):
        ros.parameter_overrides(_NodeWithoutOverrides())


def test_realtime_scheduling_off_says_so():
    assert 'normal scheduling' in ros.realtime_scheduling(0)


def test_realtime_scheduling_rejects_a_bad_environment(monkeypatch):
    monkeypatch.setenv('CHISEL_RT_PRIORITY', 'high')
    assert 'must be an integer' in ros.realtime_scheduling()


def test_endpoints_round_trip():
    ends = ros.graph_endpoints(recorder=True, lockstep=False)
    assert ros.parse_endpoints(ros.format_endpoints(ends)) == ends
    with pytest.raises(ValueError, match='start_barrier'):
        ros.parse_endpoints('/a=1')


def test_publisher_guard_names_a_foreign_publisher_and_clears_when_it_leaves():
    import os
    import random
    import time

    import rclpy
    from sensor_msgs.msg import JointState
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(150, 199)))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        listener = rclpy.create_node('drive_sim', namespace='/chisel', context=context)
        source = rclpy.create_node('admittance', namespace='/chisel', context=context)
        topic = '/chisel/test_guard/command'
        sub = listener.create_subscription(JointState, topic, lambda m: None, 10)
        guard = ros.PublisherGuard(listener, sub, '/chisel/admittance', recheck_s=0.0)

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


def test_intra_process_serves_only_the_topics_published_here():
    from chisel_common import topics
    intra = ros.IntraProcess(['force_sensor', 'virtual_model'])
    assert intra.topics == {topics.WRENCH, topics.REFERENCE, topics.FEEDFORWARD, topics.TISSUE}

    class _Node:
        def __init__(self, mode):
            self.mode = mode
    assert intra.serves(_Node('realtime'), topics.WRENCH)
    assert not intra.serves(_Node('lockstep'), topics.WRENCH)  # lock-step keeps DDS
    assert not intra.serves(_Node('realtime'), topics.COMMAND)  # its publisher is elsewhere
    assert not intra.serves(_Node('realtime'), topics.DIAGNOSTICS)


def test_intra_process_delivers_the_bytes_in_order_and_dds_readers_still_get_them(monkeypatch):
    # Real rclpy nodes of one process: a served subscriber gets the published
    # bytes from the loop's drain, in publication order, with no DDS reader;
    # a guarded one keeps a DDS reader that only counts publishers; a reader
    # in another context (another process, for DDS) gets every message over DDS.
    import os
    import random
    import time

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    from chisel_common import topics
    from chisel_common.wire import graph_layouts
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(150, 199)))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    intra = ros.IntraProcess(['drive_sim', 'virtual_model', 'admittance'])
    loop = ros.ControlLoop()
    monkeypatch.setattr(ros, '_INTRA', intra)
    monkeypatch.setattr(ros, '_LOOP', loop)
    here, there = rclpy.Context(), rclpy.Context()
    rclpy.init(context=here)
    rclpy.init(context=there)
    try:
        drive = rclpy.create_node('drive_sim', namespace='/chisel', context=here)
        model = rclpy.create_node('virtual_model', namespace='/chisel', context=here)
        controller = rclpy.create_node('admittance', namespace='/chisel', context=here)
        for node in (drive, model, controller):
            node.mode = 'realtime'
        qos = ros.qos_profile('realtime')
        pub = ros.publisher(drive, JointState, topics.JOINT_STATES, qos)
        assert isinstance(pub, ros.IntraProcessPublisher)
        got_model, got_controller = [], []
        served = ros.subscribe(model, JointState, topics.JOINT_STATES, got_model.append, qos,
                               raw=True)
        assert isinstance(served, ros._ServedSubscription)
        guarded = ros.subscribe(controller, JointState, topics.JOINT_STATES,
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
        assert got_model == sent[:2] and got_controller == sent[:2]
        assert loop.activity == before + 4
        # The barrier counts the served subscriber without a DDS reader.
        assert intra.hidden_subscribers(topics.JOINT_STATES) == 1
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
        intra.drain()
        assert got_model == sent and got_controller == sent
        executor.shutdown()
    finally:
        rclpy.try_shutdown(context=here)
        rclpy.try_shutdown(context=there)
