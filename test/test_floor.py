"""The benchmark's floor of the processes shape: one process per node, the graph's topics.

The reference is the real graph: the four node executables started as ``ros2
run`` starts them, in realtime; the floor's processes (``run_floor(...,
shape='processes')``) must show the same signal-topic endpoints per node
(topic, publisher or subscriber, type, reliability, durability) on the DDS
graph; and at 1 kHz for a short run no sample is lost (every wrench answered
by the model, whose subscription keeps 20; ``lost`` as ``chisel bench`` counts
it). The controller's and the drive's subscriptions keep the newest two
(docs/graph.md, "realtime"): a feed-forward or command overwritten there is a
stale cycle, which the contract allows, so only a bound a broken chain fails
by far is asserted (the drive receives 90 % of the commands; a lost subscription
or a chain that drops every other command is far below it). The 1 % stale share
is a benchmark target, reported by ``chisel bench --shape processes``. Both
hold while the sensor keeps its deadlines: a machine that stalls the processes
(other jobs on two cores) makes the sensor catch up in bursts, and then no more
samples are lost than it had late ticks. No timing is asserted.
"""

import threading

import pytest

from conftest import SCENARIO, spin_until

from chisel_bringup.floor import parse_floor_reports
from chisel_bringup.floor_run import run_floor
from chisel_common import topics

NODE_NAMES = ('force_sensor', 'virtual_model', 'admittance', 'drive_sim')


def _endpoints(node):
    """``{(node, 'pub'|'sub', topic, type, reliability, durability)}`` of the signal topics."""
    out = set()
    for topic in topics.GRAPH_TOPICS:
        for kind, infos in (('pub', node.get_publishers_info_by_topic(topic)),
                            ('sub', node.get_subscriptions_info_by_topic(topic))):
            for info in infos:
                if info.node_namespace == '/chisel' and info.node_name in NODE_NAMES:
                    out.add((info.node_name, kind, topic, info.topic_type,
                             info.qos_profile.reliability, info.qos_profile.durability))
    return out


def _settled(node, want=None):
    """Spin until the endpoint set stops growing (or equals ``want``); return it."""
    seen = [set()]

    def done():
        now = _endpoints(node)
        same = now == seen[0]
        seen[0] = now
        return now == want if want is not None else (same and len(now) > 0)
    spin_until(node, done, 15.0 if want is not None else 3.0)
    if want is None:
        # Grown no further over a second: discovery of four processes is done.
        spin_until(node, lambda: False, 1.0)
    return _endpoints(node)


# A one-process-per-node graph at SCHED_FIFO: another realtime graph beside it (another
# worker) shares the same priority and the two cores (a fresh clone: the drive received
# 5822 commands of 6000 with 2 late ticks). Run alone (conftest.py).
@pytest.mark.serial
def test_processes_floor_has_one_process_per_node_and_the_graphs_endpoints(
        tmp_path, processes, test_node):
    overrides = {'timing_mode': 'realtime'}
    for name in NODE_NAMES:
        extra = {'scenario_file': str(SCENARIO)} if name == 'force_sensor' else {}
        processes.start(name, overrides=dict(overrides, **extra))
    spin_until(test_node, lambda: {e[0] for e in _endpoints(test_node)} == set(NODE_NAMES),
               30.0)
    graph = _settled(test_node)
    processes.stop_all()
    assert {e[0] for e in graph} == set(NODE_NAMES)
    # Every signal topic has its one publisher, the node topics.PUBLISHER_NODE names.
    for topic in topics.GRAPH_TOPICS:
        assert {(e[0], e[2]) for e in graph if e[1] == 'pub' and e[2] == topic} == \
            {(topics.PUBLISHER_NODE[topic].rsplit('/', 1)[1], topic)}
    spin_until(test_node, lambda: not _endpoints(test_node), 15.0)

    result = {}
    runner = threading.Thread(target=lambda: result.update(floor=run_floor(
        6.0, tmp_path / 'floor', shape='processes')))
    runner.start()
    try:
        floor = _settled(test_node, want=graph)
    finally:
        runner.join(60.0)
    assert floor == graph
    run = result['floor']
    # One process per node, each reporting its own node and nothing else.
    assert set(run.steady_cpu_s_per_process) == set(NODE_NAMES)
    for name in NODE_NAMES:
        log = tmp_path / 'floor' / f'floor_{name}.log'
        assert set(parse_floor_reports(log.read_text())) == {name}
    # 6 s at 1 kHz: every sample went through the chain, over DDS between processes.
    samples = run.reports['force_sensor']['samples']
    assert samples == 6000
    # No sample lost while the sensor kept its deadlines and the model's process ran.
    # A machine that stalls the sensor's process makes it catch up in bursts (late
    # ticks); one that stalls the model's process for more than 20 ms lets the
    # newer samples overwrite the oldest of its 20-deep history (stalled_ms: the
    # wall time of its gaps over 20 ms). Both lose samples as the contract allows
    # (docs/graph.md, "realtime"), never more than the late ticks and the stalled
    # milliseconds (a 1 ms period); on a quiet machine both are 0 and so is the loss.
    lost = samples - run.reports['virtual_model']['cycles']
    late = run.reports['force_sensor']['late_ticks']
    stalled = run.reports['virtual_model']['stalled_ms']
    assert 0 <= lost <= late + stalled, (lost, late, stalled)
    commands = run.reports['admittance']['commands']
    received = run.reports['drive_sim']['commands']
    assert received <= commands <= samples
    # The share is a benchmark figure (1 % stale is issue 18's target, which this
    # machine met and missed in runs minutes apart: 98.6 % alone with 6 late ticks);
    # the test asserts only what a broken chain fails by far.
    share = received / samples
    print(f'drive received {received} of {samples} commands ({share:.1%}), '
          f'{late} late ticks')
    if late < 0.01 * samples:
        assert share >= 0.90, (received, samples, late)
    assert 0 < run.steady_wall_s and all(c > 0 for c in run.steady_cpu_s_per_process.values())
