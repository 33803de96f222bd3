"""chisel_common.diagnostics: latency statistics against nearest-rank percentiles."""

import time

import numpy as np
import pytest

from chisel_common.diagnostics import LatencyStats


def _nearest_rank(values, q):
    v = np.sort(values)
    return v[max(1, int(np.ceil(q * v.size))) - 1]


@pytest.mark.parametrize('scale', [3e-4, 8e-3])  # mostly in the histogram / many beyond it
def test_latency_percentiles_match_nearest_rank_within_a_bin(scale):
    values = np.random.default_rng(3).exponential(scale, 20_000)
    stats = LatencyStats(range_s=0.02, bin_s=2e-6)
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
    stats = LatencyStats()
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
    stats = LatencyStats()
    assert stats.summary() == {}
    stats.add(-1e-6)  # a clock step backwards counts as zero latency
    assert stats.summary()['p50'] <= 2e-6


def test_the_statuses_of_one_process_are_published_one_an_idle_pass():
    # Five nodes of one process fall due together; with no slot that has the
    # 0.5 ms a status asks for (2 kHz), each is forced out one period late,
    # one status a pass of the loop's idle work, not five in one slot. Read
    # back by a real /diagnostics subscriber.
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.serialization import deserialize_message

    from chisel_common import topics
    from chisel_common.context import ProcessContext
    from chisel_common.diagnostics import Diagnostics
    from chisel_common.loop import ControlLoop
    from chisel_common.testing import RawListener
    rclpy.init()
    try:
        loop = ControlLoop()
        context = ProcessContext(loop)
        nodes = [rclpy.create_node(f'node{i}', namespace='/chisel') for i in range(5)]
        statuses = [Diagnostics(n, lambda: (DiagnosticStatus.OK, 'ok', {}), rate_hz=0.5,
                                context=context) for n in nodes]
        with RawListener(DiagnosticArray, topics.DIAGNOSTICS) as listener:
            assert listener.wait_for(lambda: all(
                s._pub.get_subscription_count() == 1 for s in statuses))
            for status in statuses:
                status._next -= 2 * status._period_s  # due, and a period late
            no_time = time.time_ns()  # the next deadline is now: no slot to spare
            published = []
            for _ in range(5):
                before = len(listener.messages)
                loop.run_idle(no_time)
                listener.wait_for(lambda: len(listener.messages) > before, timeout_s=2.0)
                listener.wait_for(lambda: False, timeout_s=0.1)  # and any others of this pass
                published.append(len(listener.messages) - before)
            assert published == [1, 1, 1, 1, 1]
            # Each published is due again in a period (2 s): two more passes now, nothing.
            loop.run_idle(no_time)
            loop.run_idle(no_time)
            assert not listener.wait_for(lambda: len(listener.messages) > 5, timeout_s=0.3)
            names = [deserialize_message(bytes(m), DiagnosticArray).status[0].name
                     for m in listener.messages]
            assert sorted(names) == [f'chisel/node{i}' for i in range(5)]
        for node in nodes:
            node.destroy_node()
    finally:
        rclpy.try_shutdown()
