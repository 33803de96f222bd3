"""The recorder node's idle writing: batched, in order, every message, read back by rosbags.

A recorder in a process with a control loop queues what it receives and writes
it as idle work (``_idle_write``); in lock-step in batches of at least
``BATCH_MIN`` through ``BagWriter.write_many`` (the same bytes as one ``write``
each, test_mcap_batch.py), in realtime one at a time. Here a real lock-step
``RecorderNode`` in an rclpy context, fed
through its subscription callbacks, must hold back a short queue until a flush
is due, write a long one with a topic that first appears in its middle, write
nothing past a deadline already gone, and leave a bag whose every message, in
order and byte for byte, the independent ``rosbags`` reader returns.
"""

import contextlib
from pathlib import Path
import time

from geometry_msgs.msg import WrenchStamped
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import JointState

from chisel_bag import recorder_node
from chisel_bag.recorder_node import BATCH_MIN, RecorderNode
from chisel_common import topics
from chisel_common.context import ProcessContext
from chisel_common.loop import ControlLoop


def _wrench(k):
    msg = WrenchStamped()
    msg.header.stamp.nanosec = k
    msg.wrench.force.y = 0.5 * k
    return serialize_message(msg)


def _joints(k):
    msg = JointState(name=['x', 'y', 'z'], position=[1e-3 * k] * 3)
    msg.header.stamp.nanosec = k
    return serialize_message(msg)


@contextlib.contextmanager
def _recorder(bag, mode, recorded):
    """A recorder node on a control loop in its own context; closed and shut down after."""
    context = rclpy.Context()
    rclpy.init(context=context)
    node = RecorderNode(
        process_context=ProcessContext(ControlLoop()), context=context,
        parameter_overrides=[Parameter('output_dir', value=str(bag)),
                             Parameter('timing_mode', value=mode),
                             Parameter('topics', value=recorded)])
    try:
        yield node
    finally:
        node.close()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_idle_writes_batches_in_order_and_every_message(tmp_path, monkeypatch):
    bag = tmp_path / 'bag'
    with _recorder(bag, 'lockstep', f'{topics.WRENCH},{topics.JOINT_STATES}') as node:
        wrench, joints = node._callback(topics.WRENCH), node._callback(topics.JOINT_STATES)
        far = 2**62
        batches = []
        write_many = node.writer.write_many
        monkeypatch.setattr(node.writer, 'write_many',
                            lambda names, *a: batches.append(len(names)) or write_many(names, *a))
        # A short queue waits for a batch while no flush is due.
        monkeypatch.setattr(node, '_last_flush', 1e18)
        sent = [(topics.WRENCH, _wrench(k)) for k in range(10)]
        for _, data in sent:
            wrench(data)
        assert len(sent) + 1 < BATCH_MIN  # the premise: a short queue
        assert not node._idle_write(far)
        assert len(node._queue) == 11 and node.writer.message_count == 0  # 10 and the topic
        # A long one, the second topic first appearing in its middle: written.
        for k in range(10, 200):
            topic, data = (topics.JOINT_STATES, _joints(k)) if k % 3 == 0 and k > 40 \
                else (topics.WRENCH, _wrench(k))
            (joints if topic == topics.JOINT_STATES else wrench)(data)
            sent.append((topic, data))
        # A deadline already past writes nothing.
        assert node._idle_write(0)
        assert node.writer.message_count == 0
        assert not node._idle_write(far)
        assert not node._queue and node.writer.message_count == len(sent)
        # Two batches: up to the second topic's registration, and the rest.
        first_joint = next(i for i, (topic, _) in enumerate(sent)
                           if topic == topics.JOINT_STATES)
        assert batches == [first_joint, len(sent) - first_joint], batches
        # A few more, held back, then written at the flush that is due.
        for k in range(200, 205):
            data = _wrench(k)   # one serialization: CDR's padding bytes are not defined
            wrench(data)
            sent.append((topics.WRENCH, data))
        assert not node._idle_write(far) and len(node._queue) == 5
        monkeypatch.setattr(node, '_last_flush', 0.0)
        assert not node._idle_write(far) and not node._queue
        assert node.writer.message_count == len(sent)

    with Reader(Path(bag)) as reader:
        got = [(connection.topic, bytes(data)) for connection, _, data in reader.messages()]
    assert got == sent


@pytest.mark.parametrize('mode', ['realtime', 'lockstep'])
def test_single_writes_give_the_same_messages(tmp_path, monkeypatch, mode):
    # Realtime writes each message at once, as lock-step does with the batch
    # threshold out of reach: the bag rosbags reads holds every message.
    monkeypatch.setattr(recorder_node, 'BATCH_MIN', 10**9)
    bag = tmp_path / 'single'
    with _recorder(bag, mode, topics.WRENCH) as node:
        wrench = node._callback(topics.WRENCH)
        batches = []
        monkeypatch.setattr(node.writer, 'write_many', batches.append)
        sent = [_wrench(k) for k in range(100)]
        for data in sent:
            wrench(data)
        if mode == 'lockstep':
            monkeypatch.setattr(node, '_last_flush', 0.0)  # due: written without a batch
        assert not node._idle_write(2**62) and node.writer.message_count == 100
        assert batches == []
    with Reader(Path(bag)) as reader:
        assert [bytes(d) for _, _, d in reader.messages()] == sent


@pytest.mark.parametrize('mode', ['realtime', 'lockstep'])
def test_log_time_is_the_stamp_in_lockstep_and_the_reception_in_realtime(tmp_path, mode):
    # Lock-step: a graph message is logged at its stamp t_k (the simulator's
    # bags do the same), whatever the node's clock says (sim time in the graph,
    # which moves only at each /clock; the system clock here); a message
    # without a readable stamp, and the other topics, at the node's clock.
    # Realtime: every message at its reception.
    from diagnostic_msgs.msg import DiagnosticArray
    bag = tmp_path / 'bag'
    recorded = f'{topics.WRENCH},{topics.DIAGNOSTICS}'
    stamps = [5_000_000 + k for k in range(3)]
    before = time.time_ns()
    with _recorder(bag, mode, recorded) as node:
        wrench, diagnostics = node._callback(topics.WRENCH), node._callback(topics.DIAGNOSTICS)
        for stamp in stamps:
            wrench(_wrench(stamp))
        wrench(b'\x00\x01\x00')  # too short for a stamp: still recorded
        diagnostics(serialize_message(DiagnosticArray()))
        node._last_flush = 0.0  # a flush is due: everything is written
        node._idle_write(2**62)
    after = time.time_ns()
    with Reader(Path(bag)) as reader:
        logged = [(c.topic, t) for c, t, _ in reader.messages()]
    assert [topic for topic, _ in logged] == [topics.WRENCH] * 4 + [topics.DIAGNOSTICS]
    received = [t for _, t in logged]
    if mode == 'lockstep':
        assert received[:3] == stamps
        received = received[3:]
    assert all(before <= t <= after for t in received), logged


def test_chunks_close_in_two_halves_when_the_deadline_leaves_time(tmp_path):
    # A realtime recorder begins a chunk's close in one idle call (the
    # compression then runs on another thread) and writes it in a later one,
    # each only when the deadline leaves that half's time, unless the chunk
    # reached IDLE_CHUNK_FORCE; every message is in the bag rosbags reads.
    bag = tmp_path / 'halves'
    far = 2**62
    with _recorder(bag, 'realtime', topics.WRENCH) as node:
        writer, wrench = node.writer, node._callback(topics.WRENCH)
        assert writer.closes_in_halves
        sent = []

        def send(nbytes):
            """Receive messages of ``nbytes`` in all; write them (one idle call)."""
            total = 0
            while total < nbytes:
                sent.append(_wrench(len(sent)))
                wrench(sent[-1])
                total += len(sent[-1])
            node._idle_write(far)

        def soon(ns):
            return time.time_ns() + ns

        send(recorder_node.IDLE_CHUNK_SIZE - 500)
        assert not writer.chunk_close_pending  # below the size
        send(1000)
        assert writer.chunk_close_pending  # begun at the size
        give_up = time.monotonic() + 30.0
        while not writer._closer.ready and time.monotonic() < give_up:
            time.sleep(1e-3)
        node._idle_write(soon(recorder_node.FINISH_CHUNK_NS // 2))
        assert writer.chunk_close_pending  # compressed, but no time to write it
        node._idle_write(far)
        assert not writer.chunk_close_pending
        # A begin waits for BEGIN_CHUNK_NS too.
        send(100)
        node._chunk_bytes = recorder_node.IDLE_CHUNK_SIZE
        node._idle_write(soon(recorder_node.BEGIN_CHUNK_NS // 2))
        assert not writer.chunk_close_pending
        node._idle_write(far)
        assert writer.chunk_close_pending
        assert writer.finish_chunk_close(wait=True)
        # Past IDLE_CHUNK_FORCE, both halves whatever the deadline.
        send(100)
        node._chunk_bytes = recorder_node.IDLE_CHUNK_FORCE
        node._idle_write(0)
        assert writer.chunk_close_pending
        node._chunk_bytes = recorder_node.IDLE_CHUNK_FORCE
        node._idle_write(0)
        assert not writer.chunk_close_pending
    with Reader(Path(bag)) as reader:
        assert [bytes(d) for _, _, d in reader.messages()] == sent


def test_message_definitions_are_read_before_the_first_message(tmp_path):
    # A topic's definition is parsed from the .msg files (0.4-8 ms cold), which
    # at the first message would be late ticks; the recorder reads them when built.
    from chisel_bag.definitions import message_definition
    message_definition.cache_clear()
    recorded = f'{topics.WRENCH},{topics.JOINT_STATES},{topics.DIAGNOSTICS}'
    with _recorder(tmp_path / 'bag', 'realtime', recorded):
        assert message_definition.cache_info().currsize == 3
        misses = message_definition.cache_info().misses
        for topic in recorded.split(','):
            message_definition(topics.TOPIC_TYPES[topic])
        assert message_definition.cache_info().misses == misses


def test_lockstep_is_done_when_the_last_graph_topic_has_every_cycle(tmp_path):
    n = 3
    recorded = ','.join(topics.GRAPH_TOPICS + (topics.DIAGNOSTICS,))
    with _recorder(tmp_path / 'bag', 'lockstep', recorded) as node:
        node._stop_after = n
        callbacks = {topic: node._callback(topic) for topic in recorded.split(',')}
        wrench, joints = _wrench(1), _joints(1)

        def send(topic, times):
            for _ in range(times):
                callbacks[topic](wrench if topic == topics.WRENCH else joints)
        # Every graph topic but the last reaches n (one of them past it); the
        # diagnostics past n too: not done.
        for topic in topics.GRAPH_TOPICS[:-1]:
            send(topic, n + (topic == topics.REFERENCE))
        send(topics.DIAGNOSTICS, 2 * n)
        send(topics.GRAPH_TOPICS[-1], n - 1)
        assert not node.done
        send(topics.GRAPH_TOPICS[-1], 1)
        assert node.done
