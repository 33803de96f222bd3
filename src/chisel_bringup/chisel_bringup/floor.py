"""The floor of the realtime benchmark: the graph's bare chain, no computation.

``container --floor`` runs four nodes with the names, topics, message types,
QoS, serialized (raw) messages, executor and control loop of the real graph's
realtime mode, but no model, no controller, no plant and no recording: the
sensor publishes a constant wrench stamped ``t_k`` on the loop's deadline, the
"model" answers each wrench with its three outputs, the "controller" answers
each feed-forward with a command of the same stamp, and the "drive" publishes
its state on the loop's deadline and measures sensor sample -> command arrival,
as the real drive does. What the real graph costs beyond this is what its own
code costs (``chisel bench`` prints both, and the ratio).

At shutdown each node logs one ``floor <node>: {json}`` line with its counts,
late ticks and (drive) latency percentiles; ``chisel bench`` reads them.
"""

import json
import time

from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from chisel_common import topics
from chisel_common.context import GraphNode
from chisel_common.diagnostics import LatencyStats
from chisel_common.graph_endpoints import GraphBarrier, graph_endpoints
from chisel_common.loop import clock_ns
from chisel_common.qos import qos_profile, realtime_qos
from chisel_common.sync import TickSchedule
from chisel_common.wire import WrenchLayout, graph_layouts, stamp_ns

__all__ = ['FLOOR_NODES', 'floor_factories', 'parse_floor_reports']

_ZERO3 = [0.0] * 3
_ZERO6 = [0.0] * 6
#: The floor runs the graph's three-axis layouts.
_LAYOUTS = graph_layouts(3)
#: A reference of zeros: the axes, their next state and the re-sync counter.
_ZERO_REFERENCE = [0.0] * len(_LAYOUTS.reference.names)


class _FloorNode(GraphNode):
    def __init__(self, name, process_context):
        super().__init__(name, process_context)
        self._now_ns = clock_ns(self)
        self.mode = 'realtime'
        self.stats = {}

    def close(self):
        """Log this node's figures as one JSON line."""
        self.get_logger().info(f'floor {self.get_name()}: {json.dumps(self.report())}')

    def report(self):
        """Return the node's figures."""
        return dict(self.stats)


class FloorSensor(_FloorNode):
    """Publishes a constant wrench stamped with each loop deadline.

    Like the real sensor it starts once the graph is discovered (plus 0.5 s),
    and it ends the run (``done``) after ``num_samples`` and a 0.1 s linger.
    """

    def __init__(self, num_samples, period_s, process_context=None):
        super().__init__('force_sensor', process_context)
        self._pub = self.process_context.publisher(self, WrenchStamped, topics.WRENCH,
                                                   qos_profile('realtime'))
        self._layout = WrenchLayout(topics.SENSOR_FRAME)
        self._schedule = TickSchedule(int(round(period_s * 1e9)))
        self._barrier = GraphBarrier(self, graph_endpoints(recorder=False, lockstep=False), 0.5,
                                     context=self.process_context)
        self._num_samples = int(num_samples)
        self.done = False
        self._timer = self.process_context.create_timer(self, period_s, self._tick, order=1)

    def _tick(self):
        now = self._now_ns()
        if not self._schedule.started:
            if not self._barrier.ready():
                return
            self._schedule.start(self._timer.current_deadline_ns(now))
            self.get_logger().info('realtime: sampling started')
        for k in self._schedule.due(now):
            if k < self._num_samples:
                self._pub.publish(self._layout.encode(self._schedule.time_of(k), _ZERO6))
        self.done = self._schedule.next_k >= self._num_samples + 100

    def report(self):
        """Return samples and late ticks."""
        return {'samples': min(self._schedule.next_k, self._num_samples),
                'late_ticks': self._schedule.late_ticks}


class FloorModel(_FloorNode):
    """Answers each wrench with reference, feed-forward and tissue of its stamp."""

    def __init__(self, process_context=None):
        super().__init__('virtual_model', process_context)
        context = self.process_context
        qos = qos_profile('realtime')
        self._pubs = [context.publisher(self, JointState, t, qos)
                      for t in (topics.REFERENCE, topics.FEEDFORWARD, topics.TISSUE)]
        context.subscribe(self, WrenchStamped, topics.WRENCH, self._on_wrench,
                          realtime_qos(20), raw=True, guarded=True)
        context.subscribe(self, JointState, topics.JOINT_STATES, lambda data: None,
                          qos_profile('realtime', subscription=True), raw=True)
        self.stats['cycles'] = 0
        # Wall time [ms] this process spent in gaps of more than _STALL_S between
        # two wrenches: samples published meanwhile beyond the subscription's 20
        # are overwritten (docs/graph.md, "realtime"), so this bounds the loss a
        # stall of this process causes.
        self.stats['stalled_ms'] = 0.0
        self._last_arrival = None

    _STALL_S = 0.02

    def _on_wrench(self, data):
        now = time.monotonic()
        if self._last_arrival is not None and now - self._last_arrival > self._STALL_S:
            self.stats['stalled_ms'] += (now - self._last_arrival) * 1e3
        self._last_arrival = now
        t_ns = stamp_ns(data)
        reference, feedforward, tissue = self._pubs
        reference.publish(_LAYOUTS.reference.encode(t_ns, _ZERO_REFERENCE, _ZERO_REFERENCE,
                                                    _ZERO_REFERENCE))
        feedforward.publish(_LAYOUTS.feedforward.encode(t_ns, _ZERO6, _ZERO6, _ZERO6))
        tissue.publish(_LAYOUTS.tissue.encode(t_ns, _ZERO3, _ZERO3))
        self.stats['cycles'] += 1


class FloorController(_FloorNode):
    """Answers each feed-forward with a zero command of its stamp."""

    def __init__(self, process_context=None):
        super().__init__('admittance', process_context)
        context = self.process_context
        sub_qos = qos_profile('realtime', subscription=True)
        self._pub = context.publisher(self, JointState, topics.COMMAND,
                                      qos_profile('realtime'))
        context.subscribe(self, JointState, topics.REFERENCE, lambda data: None, sub_qos,
                          raw=True)
        context.subscribe(self, JointState, topics.FEEDFORWARD, self._on_feedforward, sub_qos,
                          raw=True)
        context.subscribe(self, JointState, topics.JOINT_STATES, lambda data: None, sub_qos,
                          raw=True)
        self.stats['commands'] = 0

    def _on_feedforward(self, data):
        self._pub.publish(_LAYOUTS.command.encode(stamp_ns(data), _ZERO3))
        self.stats['commands'] += 1


class FloorDrive(_FloorNode):
    """Publishes a constant state on each deadline; measures command arrival."""

    def __init__(self, period_s, process_context=None):
        super().__init__('drive_sim', process_context)
        context = self.process_context
        self._pub = context.publisher(self, JointState, topics.JOINT_STATES,
                                      qos_profile('realtime'))
        context.subscribe(self, JointState, topics.COMMAND, self._on_command,
                          qos_profile('realtime', subscription=True), raw=True, guarded=True)
        self._schedule = TickSchedule(int(round(period_s * 1e9)))
        self._timer = context.create_timer(self, period_s, self._tick, order=0)
        self.applied = LatencyStats()

    def _tick(self):
        now = self._now_ns()
        if not self._schedule.started:
            self._schedule.start(self._timer.current_deadline_ns(now))
        for k in self._schedule.due(now):
            self._pub.publish(_LAYOUTS.joint_states.encode(self._schedule.time_of(k), _ZERO3,
                                                           _ZERO3))

    def _on_command(self, data):
        self.applied.add((self._now_ns() - stamp_ns(data)) * 1e-9)

    def report(self):
        """Return steps, late ticks and the sample -> command latency [s]."""
        return {'steps': self._schedule.next_k, 'late_ticks': self._schedule.late_ticks,
                'commands': self.applied.count, 'latency_s': self.applied.summary()}


#: The floor's nodes, in the container's construction order.
FLOOR_NODES = ('virtual_model', 'admittance', 'force_sensor', 'drive_sim')


def floor_factories(duration_s, period_s=0.001, nodes=FLOOR_NODES):
    """Return the factories of the floor's ``nodes``, in the container's construction order.

    Each is called as ``factory(process_context=...)``, as
    :func:`chisel_common.process.run_nodes` calls it. Two hosts run the
    sensor on one side and the other three on the other (``chisel bench
    --netns``), as the graph is split.
    """
    unknown = set(nodes) - set(FLOOR_NODES)
    if unknown:
        raise ValueError(f'nodes: the floor has {", ".join(FLOOR_NODES)}, not'
                         f' {", ".join(sorted(unknown))}')
    factories = {'virtual_model': FloorModel, 'admittance': FloorController,
                 'force_sensor': lambda process_context=None: FloorSensor(
                     int(round(duration_s / period_s)), period_s, process_context),
                 'drive_sim': lambda process_context=None: FloorDrive(period_s, process_context)}
    return [factories[n] for n in FLOOR_NODES if n in nodes]


def parse_floor_reports(log_text):
    """Return ``{node: report}`` from the ``floor <node>: {json}`` lines of a log."""
    out = {}
    for line in log_text.splitlines():
        marker = line.find('floor ')
        if marker < 0 or ': {' not in line[marker:]:
            continue
        name, _, payload = line[marker + len('floor '):].partition(': ')
        try:
            out[name] = json.loads(payload)
        except ValueError:
            continue
    return out
