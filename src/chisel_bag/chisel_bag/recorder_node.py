"""The ``recorder`` node: records graph topics to a rosbag2 MCAP bag.

Subscribes with ``raw=True`` (no decode), writes with
:class:`~chisel_bag.writer.BagWriter`; ``log_time`` is the receive time on the
node's clock. A topic is added to the bag on its first message, with the offered
QoS and RIHS01 type hash of its publishers (``get_publishers_info_by_topic``);
the rclpy QoS profiles are turned into the writer's plain form here
(:func:`qos_profile_dict`), so the storage side never imports rclpy. The bag is finalized on
SIGINT/SIGTERM, or by itself after ``stop_after_cycles`` cycles.

In a process with a control loop (:func:`chisel_common.process.run_nodes`:
its own process, or composed in the graph's container; the loop comes with
the node's ``process_context``) the subscription callbacks only queue ``(topic, bytes,
time)``; the MCAP work is the process's idle work, done on the executor's
thread between control cycles and stopped before the next deadline, in 32 KiB
chunks, into memory; a chunk is closed in two halves with its compression on
another thread between them (the loop's share about 0.1 ms). Every second a small
thread writes what was built to the file and fsyncs it (file I/O releases the
GIL, so the control loop never waits for the disk). Built without a loop
(a test), it writes in the callback. docs/graph.md, "Where the recorder runs".

A write error (disk full, file size limit, file gone) is reported once: one
error line naming the file and the error, and the recorder's ``/diagnostics``
status turns ERROR. From then on messages are counted, not written; the file
holds what reached it, and ``chisel bag repair`` finalizes it (the writer
cannot: its offsets no longer match the file). The graph never stops for it.
docs/bags.md, "Write errors while recording".
"""

import collections
import operator
import threading
import time

from diagnostic_msgs.msg import DiagnosticStatus

from chisel_common import process, topics
from chisel_common.context import GraphNode
from chisel_common.diagnostics import Diagnostics
from chisel_common.loop import clock_ns
from chisel_common.messages import message_class
from chisel_common.node_params import ParameterHandler, StartupError
from chisel_common.params import ParamSpec, graph_parameters
from chisel_common.qos import lockstep_qos, realtime_qos, status_qos
from chisel_common.wire import CdrError, stamp_ns

from .definitions import message_definition
from .metadata import DEFAULT_CHUNK_SIZE
from .writer import BagWriter

#: A recorder writing as idle work closes its chunks itself, in two halves
#: (``BagWriter.begin_chunk_close``, then ``finish_chunk_close`` once another
#: thread compressed the chunk; chisel_bag.chunk_close), each when the control
#: loop's next deadline leaves time for it: at IDLE_CHUNK_SIZE, or at
#: IDLE_CHUNK_FORCE whatever the deadline (a loop that never idles). Closed in
#: one call, a 32 KiB chunk took the loop 144-236 us (360 us in the 2 kHz graph)
#: and the 2 kHz container rarely had that to spare: nearly every close was
#: forced into the next cycle (docs/results.md, "Where 2 kHz's missed ticks come
#: from"). The halves take 24-32 and 64-79 us of the loop's thread, so chunks
#: are 32 KiB (fewer closes than 16 KiB, the same loop time each). Without the
#: halves (an mcap without the attributes they need) a close is one call and
#: needs CLOSE_CHUNK_NS.
IDLE_CHUNK_SIZE = 32 * 1024
IDLE_CHUNK_FORCE = 64 * 1024
IDLE_CHUNK_LIMIT = 4 * 1024 * 1024
#: Idle time [ns] needed to close a chunk in one call, and to write one message.
CLOSE_CHUNK_NS = 300_000
WRITE_NS = 30_000
#: Idle time [ns] needed for each half of a chunk close: about twice the medians
#: above (docs/results.md, "The chunk close in two halves").
BEGIN_CHUNK_NS = 60_000
FINISH_CHUNK_NS = 150_000
#: Lock-step: queued messages are written in batches (``BagWriter.write_many``,
#: the same bytes as one ``write`` each) of at least BATCH_MIN: below it the
#: batch's fixed cost makes one ``write`` per message faster (per message,
#: measured: 4.6 us one at a time, 5.0 us in batches of 12, 2.0 us in batches
#: of 60). The queue waits for that many unless a flush is due; BATCH_NS is
#: the deadline's allowance per batched message, BATCH_MAX the largest batch.
#: Realtime writes one message at a time: batches there saved 0.016 core but
#: moved the loop's p99 from 0.40 to 0.58 ms (docs/results.md, "Lock-step in
#: one process").
BATCH_MIN = 48
BATCH_MAX = 512
BATCH_NS = 4_000

#: Flush (close the chunk, write, fsync) at least this often [s].
FLUSH_INTERVAL_S = 1.0

#: Realtime, a topic from another process is taken from its DDS reader every
#: TAKE_PERIOD_S (ProcessContext.polled_subscription; its history of 1000
#: holds a second at 1 kHz), not one executor wake-up per message; the loop
#: timer runs after the control timers of its wake-up (TAKE_ORDER).
TAKE_PERIOD_S = 0.01
TAKE_ORDER = 100

__all__ = ['RecorderNode', 'main', 'qos_profile_dict']

_reception_time = operator.itemgetter(2)

RECORDER_PARAMETERS = graph_parameters(
    "The graph's control period [s]; the recorder does not use it (declared so that the"
    " parameter file's /** section fits every node).",
    'QoS of the graph to match (lock-step: reliable keep-all, /clock recorded).') + (
    ParamSpec('output_dir', 'bag', 'Bag directory to create (must not exist or be empty).',
              read_only=True),
    ParamSpec('topics', '',
              'Comma-separated topics to record; empty: the six graph topics, /diagnostics'
              ' and, in lockstep, /clock.', read_only=True),
    ParamSpec('stop_after_cycles', 0,
              'Finalize and exit once every signal topic (lockstep) or the wrench topic'
              ' (realtime, then after stop_linger_s) has this many messages; 0: never.',
              min=0, max=10**9, read_only=True),
    ParamSpec('custom_data', '',
              "Run facts for the bag's custom_data, 'key=value;key=value' (chisel graph"
              ' writes the controller, scenario and model facts analysis reads).',
              read_only=True),
    ParamSpec('stop_linger_s', 0.1,
              'Realtime mode: keep recording this long after the last cycle [s].',
              min=0.0, max=60.0, read_only=True),
)


def qos_profile_dict(profile):
    """Return an rclpy ``QoSProfile`` in rosbag2's plain form (:mod:`chisel_bag.qos`).

    Parameters
    ----------
    profile : rclpy.qos.QoSProfile
        A publisher's offered QoS, as ``get_publishers_info_by_topic`` reports it.

    Returns
    -------
    dict
        Policy names in lower case, the depth, durations in integer
        nanoseconds and ``avoid_ros_namespace_conventions``.
    """
    return {
        'history': profile.history.name.lower(),
        'depth': int(profile.depth),
        'reliability': profile.reliability.name.lower(),
        'durability': profile.durability.name.lower(),
        'deadline': profile.deadline.nanoseconds,
        'lifespan': profile.lifespan.nanoseconds,
        'liveliness': profile.liveliness.name.lower(),
        'liveliness_lease_duration': profile.liveliness_lease_duration.nanoseconds,
        'avoid_ros_namespace_conventions': bool(profile.avoid_ros_namespace_conventions),
    }


class RecorderNode(GraphNode):
    """Writes every message of the recorded topics to one bag.

    Built as ``RecorderNode(process_context=None, **kwargs)``
    (:class:`~chisel_common.context.GraphNode`).
    """

    def __init__(self, process_context=None, **kwargs):
        super().__init__('recorder', process_context, **kwargs)
        context = self.process_context
        self.params = ParameterHandler(self, RECORDER_PARAMETERS, lambda v, c: None)
        p = self.params.values
        self.mode = p['timing_mode']
        names = [t.strip() for t in p['topics'].split(',') if t.strip()]
        if not names:
            names = list(topics.GRAPH_TOPICS) + [topics.DIAGNOSTICS]
            if self.mode == 'lockstep':
                names.append(topics.CLOCK)
            else:
                names.append(topics.DRIVE_STATUS)  # when the drive halted, and why
        unknown = [t for t in names if t not in topics.TOPIC_TYPES]
        if unknown:
            raise StartupError(f"recorder: parameter 'topics': no known type for {unknown}")
        custom = {}
        for item in filter(None, (i.strip() for i in p['custom_data'].split(';'))):
            key, sep, value = item.partition('=')
            if not sep or not key:
                raise StartupError(f"recorder: parameter 'custom_data': expected"
                                   f" 'key=value;...', got {item!r}")
            custom[key.strip()] = value.strip()
        try:
            # Queued writes flush on their own schedule (_idle_write).
            queued = context.loop is not None
            self.writer = BagWriter(p['output_dir'], custom_data=custom,
                                    chunk_size=IDLE_CHUNK_LIMIT if queued else DEFAULT_CHUNK_SIZE,
                                    flush_interval_s=None if queued else 1.0,
                                    deferred_io=queued)
        except (ValueError, OSError) as exc:
            raise StartupError(f"recorder: parameter 'output_dir': {exc}") from None
        # Each topic is added to the bag at its first message, in the loop; its
        # message definition (parsed from the .msg files: 0.4-8 ms cold) is read
        # here, before the graph starts sampling.
        for topic in names:
            message_definition(topics.TOPIC_TYPES[topic])
        qos = lockstep_qos() if self.mode == 'lockstep' else realtime_qos(depth=1000)
        self.counts = {t: 0 for t in names}
        #: The first write error (one line), or None; nothing is written after it.
        self.write_error = None
        #: Messages received after the write error (not written).
        self.dropped = 0
        # The sync thread and the executor's thread may both meet the error.
        self._error_lock = threading.Lock()
        self._added = set()
        self.done = False
        self._stop_at = None
        self._stop_after = p['stop_after_cycles']
        self._queue = collections.deque()
        self._chunk_bytes = 0
        self._loop = context.loop
        self._last_flush = time.monotonic()
        self._sync_request = threading.Event()
        #: A flush is due once the chunk begun for it is written (two halves).
        self._sync_due = False
        self._closing = False
        self._syncer = None
        if self._loop is not None:
            self._loop.add_idle_work(self._idle_write)
            self._syncer = threading.Thread(target=self._sync_loop, name='bag_sync',
                                            daemon=True)
            self._syncer.start()
        #: (topic, PolledSubscription): taken every TAKE_PERIOD_S instead of one
        #: executor wake-up per message (realtime, topics from other processes).
        self._polled = []
        for topic in names:
            # /diagnostics publishers use the default QoS; keep-last 100 suffices.
            topic_qos = realtime_qos() if topic == topics.DIAGNOSTICS else \
                status_qos() if topic == topics.DRIVE_STATUS else qos
            msg_type = message_class(topics.TOPIC_TYPES[topic])
            # The drive's status keeps one message: a callback each (two a run).
            polled = context.polled_subscription(self, msg_type, topic, topic_qos) \
                if self.mode == 'realtime' and topic != topics.DRIVE_STATUS else None
            if polled is not None:
                self._polled.append((topic, polled))
            else:
                context.subscribe(self, msg_type, topic, self._callback(topic), topic_qos,
                                  raw=True, background=True)
        if self._polled:
            context.create_timer(self, TAKE_PERIOD_S, self._take, order=TAKE_ORDER)
        Diagnostics(self, self._health, context=context)

    def _callback(self, topic):
        queue = self._queue
        counts = self.counts
        now_ns = clock_ns(self)
        # Lock-step: a graph message's log time is its stamp t_k, as in the
        # simulator's bags, not the sim clock at reception (it moves only at
        # each /clock, every LOCKSTEP_CLOCK_EVERY steps; docs/graph.md, "Recorder").
        stamped = self.mode == 'lockstep' and topic in topics.GRAPH_TOPICS
        inline = self._loop is None

        def on_message(data):
            counts[topic] += 1
            if self.write_error is not None:
                self.dropped += 1
            else:
                if topic not in self._added:
                    # Once per topic, in the executor's thread (it asks the graph).
                    self._add_topic(topic)
                queue.append((topic, data, _stamp_or(data, now_ns) if stamped else now_ns()))
                if inline:
                    self._drain()
            if self._stop_after and (self.mode != 'lockstep'
                                     or counts[topic] >= self._stop_after):
                self._check_stop()  # lock-step: only this topic's count moved
        return on_message

    def _take(self):
        """Queue what the polled subscriptions hold, in reception order (a loop timer)."""
        taken = []
        for topic, polled in self._polled:
            got = polled.take()
            if got:
                self.counts[topic] += len(got)
                taken.extend((topic, data, t_ns) for data, t_ns in got)
        if not taken:
            return
        if self.write_error is not None:
            self.dropped += len(taken)
        else:
            taken.sort(key=_reception_time)
            for topic, _, _ in taken:
                if topic not in self._added:
                    self._add_topic(topic)  # queued before its first message
            self._queue.extend(taken)
        if self._stop_after:
            self._check_stop()

    def _idle_write(self, until_ns):
        """Write queued messages until ``until_ns`` (system clock); return if any remain.

        Each write stops short of the deadline by one message's time; a chunk
        is closed (and every second the file flushed, then fsynced by the
        sync thread) only when the deadline leaves time for it.
        """
        queue = self._queue
        if self.write_error is not None:
            self.dropped += len(queue)
            queue.clear()
            return False
        clock = time.time_ns
        due = time.monotonic() - self._last_flush >= FLUSH_INTERVAL_S
        batched = self.mode == 'lockstep'
        if batched and len(queue) < BATCH_MIN and not due:
            return False  # more to come: written in a batch
        while queue and clock() < until_ns - WRITE_NS:
            room = (until_ns - WRITE_NS - clock()) // BATCH_NS
            if batched and len(queue) >= BATCH_MIN and room >= BATCH_MIN:
                self._write_batch(min(len(queue), BATCH_MAX, room))
                continue
            topic, data, t_ns = queue.popleft()
            self._write(topic, data, t_ns)
            if data is not None:
                self._chunk_bytes += len(data)
        forced = self._chunk_bytes >= IDLE_CHUNK_FORCE
        writer = self.writer
        try:
            if writer.chunk_close_pending:
                # Compressed on the other thread meanwhile: written when there is time.
                if (forced or clock() < until_ns - FINISH_CHUNK_NS) \
                        and writer.finish_chunk_close(wait=forced) and self._sync_due:
                    self._sync_due = False
                    self._sync_request.set()
            elif (due or self._chunk_bytes >= IDLE_CHUNK_SIZE) and clock() < until_ns - (
                    BEGIN_CHUNK_NS if writer.closes_in_halves else CLOSE_CHUNK_NS) or forced:
                self._chunk_bytes = 0
                writer.begin_chunk_close()
                if due:
                    self._last_flush = time.monotonic()
                    if writer.chunk_close_pending:
                        self._sync_due = True
                    else:
                        self._sync_request.set()
        except (OSError, ValueError) as exc:
            self._report(exc)
        return bool(queue)

    def _sync_loop(self):
        while not self._closing:
            if self._sync_request.wait(0.5):
                self._sync_request.clear()
                try:
                    self.writer.sync()
                except OSError as exc:
                    self._report(exc)

    def _drain(self):
        queue = self._queue
        while queue and self.write_error is None:
            self._write(*queue.popleft())
        if queue:
            self.dropped += len(queue)
            queue.clear()

    def _write_batch(self, n):
        """Write up to ``n`` queued messages in one batch (up to a topic to register)."""
        queue = self._queue
        names, datas, times = [], [], []
        while queue and len(datas) < n and queue[0][1] is not None:
            topic, data, t_ns = queue.popleft()
            names.append(topic)
            datas.append(data)
            times.append(t_ns)
        if not datas:  # a topic to register first
            self._write(*queue.popleft())
            return
        try:
            self.writer.write_many(names, datas, times)
        except OSError as exc:
            self._report(exc, names[0])
        self._chunk_bytes += sum(map(len, datas))

    def _write(self, topic, data, t_ns):
        try:
            if data is None:
                profiles, type_hash = t_ns
                self.writer.add_topic(topic, topics.TOPIC_TYPES[topic],
                                      qos_profiles=profiles, type_hash=type_hash)
            else:
                self.writer.write(topic, data, t_ns)
        except OSError as exc:  # BagError: disk full, file gone...
            self._report(exc, topic)

    def _report(self, exc, topic=None):
        # The recorder is off the control path: it reports once and stops
        # writing; the graph keeps running. ``exc`` is a BagError naming the
        # file (or an OSError from the file itself), so the line names both.
        with self._error_lock:
            if self.write_error is not None:
                return
            text = ' '.join(str(exc).split())
            if str(self.writer.mcap_path) not in text:
                text = f'{self.writer.mcap_path}: {text}'
            self.write_error = text
        where = f' (writing {topic})' if topic else ''
        self.log.error(
            f'recording stopped{where}: {text}; the graph keeps running; the bag holds what'
            f' was written before, finalize it with: chisel bag repair {self.writer.bag_dir}')

    def _health(self):
        values = {'mode': self.mode, 'received': sum(self.counts.values()),
                  'written': self.writer.message_count,
                  'on_disk': self.writer.flushed_message_count, 'dropped': self.dropped,
                  'queued': len(self._queue), 'bag': str(self.writer.mcap_path)}
        if self.write_error is not None:
            return DiagnosticStatus.ERROR, f'write error: {self.write_error}', values
        return DiagnosticStatus.OK, 'recording', values

    def _add_topic(self, topic):
        infos = self.get_publishers_info_by_topic(topic)
        profiles = [qos_profile_dict(i.qos_profile) for i in infos] or None
        hashes = [str(i.topic_type_hash) for i in infos if i.topic_type_hash]
        type_hash = hashes[0] if hashes and hashes[0].startswith('RIHS01_') else None
        self._added.add(topic)
        # Queued like a message, so the writer thread registers the channel
        # before the topic's first message.
        self._queue.append((topic, None, (profiles, type_hash)))

    def _check_stop(self):
        n = self._stop_after
        if self.mode == 'lockstep':
            if all(self.counts.get(t, n) >= n for t in topics.GRAPH_TOPICS):
                self.done = True
                self.get_logger().info(f'lockstep: all {n} cycles recorded')
            return
        if self._stop_at is None and self.counts.get(topics.WRENCH, 0) >= n:
            self._stop_at = time.monotonic() + self.params.values['stop_linger_s']
        if self._stop_at is not None and time.monotonic() >= self._stop_at:
            self.done = True

    def close(self):
        """Write what is queued and finalize the bag (idempotent).

        After a write error the bag is left for ``chisel bag repair`` (one
        line says so); no exception leaves this method for a write error.
        """
        self._closing = True
        if self._syncer is not None:
            self._syncer.join()
        if self._polled:
            try:
                self._take()  # what came in since the loop's last take
            except Exception:  # noqa: BLE001 - rclpy's RCLError: the context shut down first
                pass
        self._drain()
        try:
            self.writer.close()
        except OSError as exc:
            if self.write_error is None:  # the error came with the last bytes
                self._report(exc)
            self.get_logger().error(
                f'bag not finalized: {self.writer.mcap_path}'
                f' ({self.writer.flushed_message_count} messages on disk at the last sync,'
                f' {self.dropped} received after the write error not recorded);'
                f' run: chisel bag repair {self.writer.bag_dir}')
            return
        self.get_logger().info(f'bag finalized: {self.writer.bag_dir} '
                               f'({self.writer.message_count} messages)')


def _stamp_or(data, now_ns):
    """Return the header stamp of ``data`` [ns], or ``now_ns()`` where it has none readable."""
    try:
        return stamp_ns(data)
    except CdrError:
        return now_ns()


def main(args=None):
    """Run the ``recorder`` node (``ros2 run chisel_bag recorder``)."""
    # Off the control path, with a deep history: in a process of its own it
    # runs below the control processes (composed in the container it shares
    # the loop's thread).
    return process.main(RecorderNode, args=args, name='recorder',
                        priority_below=process.OFF_PATH_PRIORITY_BELOW)


if __name__ == '__main__':
    raise SystemExit(main())
