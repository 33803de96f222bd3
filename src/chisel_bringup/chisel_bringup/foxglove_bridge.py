"""The ``foxglove_bridge`` node: the graph's topics live in Foxglove (docs/design.md, "Live view").

``ros2 run chisel_bringup foxglove_bridge --ros-args --params-file config/chisel.yaml``
(or ``container --nodes ...,foxglove_bridge``, or ``chisel graph --live``) serves
the signal topics, ``/diagnostics`` and the drive status on a Foxglove
WebSocket server (:class:`~chisel_bringup.live.LiveServer`, ``ws://127.0.0.1:8765``):
``ros2msg`` schemas, and the serialized CDR bytes as they arrive
(``raw=True``), never decoded or re-encoded.

Off the control path: a subscription callback only queues ``(topic, bytes,
receive time)``, and only while a client is subscribed to the topic; handing
the queue to the server is the process's idle work (as the recorder's writes),
on the executor's thread between control cycles and stopped before the next
deadline; the server sends from threads of its own. In realtime the queue
keeps the newest ``queue_limit`` messages (the oldest are dropped and counted),
and each client's outbox in the server ``message_backlog``: a slow client loses
messages, the loop never waits for it. Its subscriptions are best effort, so
over DDS (lock-step) it never holds a reliable publisher back either.
"""

import collections
import logging
import time

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from chisel_common import process, topics
from chisel_common.context import GraphNode
from chisel_common.diagnostics import Diagnostics
from chisel_common.loop import clock_ns
from chisel_common.messages import message_class
from chisel_common.node_params import ParameterHandler, StartupError
from chisel_common.params import ParamSpec, graph_parameters
from chisel_common.qos import status_qos

from .live import DEFAULT_BACKLOG, DEFAULT_HOST, DEFAULT_PORT, LIVE_TOPICS, LiveError, LiveServer

__all__ = ['FoxgloveBridgeNode', 'BRIDGE_PARAMETERS', 'main']

#: Idle time [ns] left before the next deadline when handing one message to the server.
SEND_NS = 50_000

BRIDGE_PARAMETERS = graph_parameters(
    "The graph's control period [s]; the bridge does not use it (declared so that the"
    " parameter file's /** section fits every node).",
    'Realtime: the served topics come past DDS in the container; lock-step: over DDS.') + (
    ParamSpec('port', DEFAULT_PORT, 'TCP port of the Foxglove WebSocket server (0: any free'
              ' port, logged).', min=0, max=65535, read_only=True),
    ParamSpec('host', DEFAULT_HOST, "Address the server binds to ('0.0.0.0': every"
              ' interface).', read_only=True),
    ParamSpec('message_backlog', DEFAULT_BACKLOG, 'Messages buffered per client; a client'
              ' that falls behind loses messages.', min=1, max=1_000_000, read_only=True),
    ParamSpec('queue_limit', 5000, 'Messages queued for the server between control cycles;'
              ' beyond, the oldest are dropped (counted on /diagnostics).', min=1,
              max=1_000_000, read_only=True),
)


def _live_qos(topic):
    if topic == topics.DRIVE_STATUS:
        return status_qos()  # transient local: a client sees the drive's current state
    # Best effort: a reader that never holds a reliable (keep-all) publisher back.
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                      reliability=ReliabilityPolicy.BEST_EFFORT)


class FoxgloveBridgeNode(GraphNode):
    """Streams :data:`~chisel_bringup.live.LIVE_TOPICS` to Foxglove clients.

    Built as ``FoxgloveBridgeNode(process_context=None, **kwargs)``
    (:class:`~chisel_common.context.GraphNode`).

    Raises
    ------
    StartupError
        If the server cannot start (the port is in use: one line, exit code 2).
    """

    def __init__(self, process_context=None, **kwargs):
        super().__init__('foxglove_bridge', process_context, **kwargs)
        context = self.process_context
        self.params = ParameterHandler(self, BRIDGE_PARAMETERS, lambda v, c: None)
        p = self.params.values
        self.mode = p['timing_mode']
        logger = self.get_logger()

        def emit_line(level, text):
            # One call site a severity: rclpy refuses a site whose severity changes.
            if level >= logging.ERROR:
                logger.error(text)
            elif level >= logging.WARNING:
                logger.warning(text)
            else:
                logger.info(text)
        try:
            self.server = LiveServer({t: topics.TOPIC_TYPES[t] for t in LIVE_TOPICS},
                                     port=p['port'], host=p['host'],
                                     message_backlog=p['message_backlog'],
                                     name='chisel foxglove_bridge', emit_line=emit_line)
        except LiveError as exc:
            raise StartupError(f'foxglove_bridge: {exc}') from None
        self._queue = collections.deque()
        self._limit = p['queue_limit']
        #: Messages handed to the server, and dropped because the queue was full.
        self.sent = 0
        self.dropped = 0
        self._loop = context.loop
        if self._loop is not None:
            self._loop.add_idle_work(self._idle_send)
        for topic in LIVE_TOPICS:
            context.subscribe(self, message_class(topics.TOPIC_TYPES[topic]), topic,
                              self._callback(topic), _live_qos(topic), raw=True,
                              background=True)
        Diagnostics(self, self._health, rate_hz=1.0, context=context)
        logger.info(f'live view on {self.server.url} ({len(LIVE_TOPICS)} topics): in the'
                    ' Foxglove app, Open connection > Foxglove WebSocket > this URL')

    def _callback(self, topic):
        queue = self._queue
        subscribed = self.server.channels[topic].has_sinks
        now_ns = clock_ns(self)
        inline = self._loop is None

        def on_message(data):
            if not subscribed():
                return
            if len(queue) >= self._limit:
                queue.popleft()
                self.dropped += 1
            queue.append((topic, data, now_ns()))
            if inline:
                self._idle_send(None)
        return on_message

    def _idle_send(self, until_ns):
        """Hand queued messages to the server until ``until_ns``; return whether any remain."""
        queue = self._queue
        log = self.server.log
        clock = time.time_ns
        while queue and (until_ns is None or clock() < until_ns - SEND_NS):
            log(*queue.popleft())
            self.sent += 1
        return bool(queue)

    def _health(self):
        guard = self.server.guard
        values = {'url': self.server.url, 'sent': self.sent, 'dropped': self.dropped,
                  'queued': len(self._queue),
                  'bad_clients_disconnected': len(guard.disconnected) if guard else 0}
        if self.dropped:
            return DiagnosticStatus.WARN, 'serving; messages dropped between cycles', values
        return DiagnosticStatus.OK, 'serving', values

    def close(self):
        """Stop the server (idempotent)."""
        self._queue.clear()
        self.server.close()


def main(args=None):
    """Run the ``foxglove_bridge`` node (``ros2 run chisel_bringup foxglove_bridge``)."""
    return process.main(FoxgloveBridgeNode, args=args, name='foxglove_bridge')


if __name__ == '__main__':
    raise SystemExit(main())
