"""Thin rclpy glue shared by every node of the graph.

* parameters: declare ROS parameters from a package's :class:`ParamSpec` list
  (with descriptors), validate them at start-up (one-line error, exit code 2)
  and on every run-time change (the node rebuilds its core from the candidate
  set; a failure rejects the change and the old value stays);
* QoS profiles of the two timing modes;
* the start barrier of a graph (every endpoint discovered, then a settle delay);
* :func:`run_nodes` / :func:`main`, the ``demo_nodes_py`` main() pattern for
  one node or the whole graph in one process, with a clean SIGINT/SIGTERM
  shutdown, the process's :class:`ControlLoop` (timers on the executor's
  thread, idle work between cycles) and SCHED_FIFO in realtime mode.

Executor decision (measured on the 2-core machine, docs/graph.md "Executor
and shutdown"): the ``rclpy.experimental.EventsExecutor`` runs the lock-step
ring about twice as fast as the ``SingleThreadedExecutor``, but its
``spin()`` holds the GIL inside C++ and neither rclpy's signal handlers nor
Python's ever get to run: the process hangs on SIGINT and on SIGTERM. Its
``spin_once(timeout)`` returns to Python, so :class:`ControlLoop` spins it with
Python signal handlers that end the loop; shutdown takes at most 0.1 s. Set
``CHISEL_EXECUTOR=single`` to use the ``SingleThreadedExecutor`` instead.

QoS decision:

* lockstep: reliable, keep-all, volatile. Nothing may be dropped and the ring
  never has more than a few messages in flight, so keep-all costs no memory.
* realtime: reliable, keep-last 100, volatile. On one machine a reliable
  sample is almost never retransmitted, so reliability costs latency only in
  the rare case where it saves a sample; the depth covers a recorder that
  falls 100 ms behind without ever blocking the 1 kHz publishers (keep-last
  never blocks the writer). Best effort would save ~100 us a hop between
  processes (docs/graph.md) but
  a lost command or wrench is a stale cycle and a gap in the recording.
"""

import collections
import gc
import os
import signal
import sys
import time

import numpy as np
import rclpy
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from chisel_common import topics
from chisel_common.node_log import NodeLog
from chisel_common.params import NAMESPACE, ParameterError

__all__ = [
    'NAMESPACE', 'StartupError', 'ParameterHandler', 'declare_parameters',
    'parameter_overrides', 'qos_profile', 'lockstep_qos', 'realtime_qos', 'graph_endpoints',
    'parse_endpoints', 'format_endpoints', 'GraphBarrier', 'PublisherGuard', 'status_qos',
    'LatencyStats', 'Diagnostics',
    'make_executor', 'realtime_scheduling', 'ControlLoop', 'LoopTimer', 'create_loop_timer',
    'control_loop', 'subscribe', 'run_nodes', 'main', 'IntraProcess', 'IntraProcessPublisher',
    'GUARD_QOS', 'publisher', 'wake_early_from_env',
]

_FLOAT_MAX = sys.float_info.max
_INT_MIN, _INT_MAX = -2 ** 63, 2 ** 63 - 1

_TYPES = {
    'bool': ParameterType.PARAMETER_BOOL,
    'int': ParameterType.PARAMETER_INTEGER,
    'double': ParameterType.PARAMETER_DOUBLE,
    'string': ParameterType.PARAMETER_STRING,
    'double_array': ParameterType.PARAMETER_DOUBLE_ARRAY,
}


class StartupError(RuntimeError):
    """The node cannot start; ``str()`` is the one-line reason (no traceback shown)."""


# ------------------------------------------------------------------ parameters
def _descriptor(spec):
    desc = ParameterDescriptor(
        name=spec.name, type=_TYPES[spec.kind], read_only=spec.read_only,
        description=f'{spec.description} Allowed: {spec.range_text()}.')
    # rclpy applies ranges to scalars only; arrays are checked by the spec.
    if spec.kind == 'double' and (spec.min is not None or spec.max is not None):
        desc.floating_point_range = [FloatingPointRange(
            from_value=-_FLOAT_MAX if spec.min is None else float(spec.min),
            to_value=_FLOAT_MAX if spec.max is None else float(spec.max), step=0.0)]
    elif spec.kind == 'int' and (spec.min is not None or spec.max is not None):
        desc.integer_range = [IntegerRange(
            from_value=_INT_MIN if spec.min is None else int(spec.min),
            to_value=_INT_MAX if spec.max is None else int(spec.max), step=0)]
    if spec.choices:
        desc.additional_constraints = 'one of: ' + ', '.join(map(str, spec.choices))
    return desc


_YAML11_WORDS = {True: ('y', 'yes', 'true', 'on'), False: ('n', 'no', 'false', 'off')}


def _yaml11_choice(spec, value):
    """Undo rcl's YAML 1.1 booleans for a string choice (``chiseling_axis: y``).

    rcl's parameter-file parser and ``-p name:=y`` read an unquoted ``y`` as
    ``true``; for a string parameter whose choices hold exactly one of the
    words YAML 1.1 reads as that boolean, the user meant that word.
    """
    if spec.kind != 'string' or not spec.choices or not isinstance(value, bool):
        return value
    words = [c for c in spec.choices if c.lower() in _YAML11_WORDS[value]]
    return words[0] if len(words) == 1 else value


def _ros_value(spec, value):
    return list(value) if spec.kind == 'double_array' else value


def declare_parameters(node, specs):
    """Declare every spec on ``node``; return ``{name: validated value}``.

    The value comes from the parameter overrides (``--params-file``, ``-p``)
    when given, else the spec's default. It is validated by the spec *before*
    declaring (so an integer ``-p x:=10`` for a double is accepted and a bad
    value gets the spec's one-line message, not an rclpy traceback).

    Raises
    ------
    StartupError
        One line naming the node and the parameter.
    """
    overrides = parameter_overrides(node)
    values = {}
    for spec in specs:
        raw = overrides[spec.name].value if spec.name in overrides else spec.default
        raw = _yaml11_choice(spec, raw)
        try:
            value = spec.validate(raw)
        except ParameterError as exc:
            raise StartupError(f'{node.get_name()}: {exc}') from None
        node.declare_parameter(spec.name, _ros_value(spec, value), _descriptor(spec),
                               ignore_override=True)
        values[spec.name] = value
    known = {s.name for s in specs} | {'use_sim_time', 'start_type_description_service'}
    unknown = sorted(n for n in overrides if n not in known and not n.startswith('qos_overrides'))
    if unknown:
        # A parameter file's /** section may hold other nodes' names, so this
        # warns instead of failing; a typo in the node's own section shows here.
        node.get_logger().warning(f'ignoring unknown parameters: {", ".join(unknown)}')
    return values


def parameter_overrides(node):
    """Return ``{name: Parameter}`` given to ``node`` by ``--params-file`` and ``-p``.

    rclpy 7.1.6 keeps them in the private ``Node._parameter_overrides`` (the
    public API only applies them while declaring, which would bypass the
    spec's validation and its one-line message). If a later rclpy renames it,
    every parameter file would be silently ignored: fail loudly instead.

    Raises
    ------
    StartupError
        If this rclpy has no such attribute.
    """
    try:
        overrides = node._parameter_overrides
    except AttributeError:
        raise StartupError(
            f'{node.get_name()}: this rclpy has no Node._parameter_overrides; chisel cannot'
            ' read --params-file values (tested with rclpy 7.1.6)') from None
    return overrides


class ParameterHandler:
    """Declared parameters plus the run-time change callback of one node.

    Parameters
    ----------
    node : rclpy.node.Node
    specs : sequence of ParamSpec
    rebuild : callable
        ``rebuild(values, changed)`` with the full candidate ``{name: value}``
        and the set of changed names. It must raise ``ValueError`` (or
        ``ParameterError``) if the set is inconsistent, and otherwise apply it
        (rebuild the core, keep its states). Also called once at start-up with
        ``changed=None``; a failure there is a :class:`StartupError`.

    Attributes
    ----------
    values : dict
        The current, validated parameter values.
    """

    def __init__(self, node, specs, rebuild):
        self._node = node
        self._specs = {s.name: s for s in specs}
        self._rebuild = rebuild
        self.values = declare_parameters(node, specs)
        try:
            rebuild(dict(self.values), None)
        except ValueError as exc:
            raise StartupError(f'{node.get_name()}: {_strip_prefix(exc, node)}') from None
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, parameters):
        candidate = dict(self.values)
        changed = set()
        for param in parameters:
            spec = self._specs.get(param.name)
            if spec is None:
                continue  # use_sim_time and other rclpy-owned parameters
            if spec.read_only:
                return SetParametersResult(
                    successful=False, reason=f"parameter '{spec.name}' is read-only")
            try:
                candidate[spec.name] = spec.validate(_yaml11_choice(spec, param.value))
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            changed.add(spec.name)
        if not changed:
            return SetParametersResult(successful=True)
        try:
            self._rebuild(candidate, changed)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=_strip_prefix(exc, self._node))
        self.values = candidate
        self._node.get_logger().info(
            'parameters changed: ' + ', '.join(f'{n}={candidate[n]!r}' for n in sorted(changed)))
        return SetParametersResult(successful=True)


def _strip_prefix(exc, node):
    text = str(exc)
    prefix = f'{node.get_name()}: '
    return text[len(prefix):] if text.startswith(prefix) else text


# ------------------------------------------------------------------ QoS
def lockstep_qos():
    """Reliable, keep-all, volatile: no sample of a lock-step run is ever dropped."""
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def realtime_qos(depth=100):
    """Reliable, keep-last ``depth``, volatile (module docstring says why)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def qos_profile(timing_mode, subscription=False):
    """Return the graph's QoS for ``'lockstep'`` or ``'realtime'``.

    In realtime a control node's *subscriptions* keep only the latest
    ``REALTIME_SUBSCRIPTION_DEPTH`` samples: when a node falls behind (two
    cores, five Python processes) it must act on the newest sample, not work
    through a backlog that makes every later command late. A sample
    overwritten that way is a stale cycle, counted in the diagnostics. The
    publishers keep a deep history for the recorder.
    """
    if timing_mode == 'lockstep':
        return lockstep_qos()
    return realtime_qos(REALTIME_SUBSCRIPTION_DEPTH if subscription else 100)


REALTIME_SUBSCRIPTION_DEPTH = 2


# ------------------------------------------------------------------ start barrier
def graph_endpoints(recorder=False, lockstep=True):
    """Return the expected ``{topic: (publishers, subscriptions)}`` of the standard graph.

    Parameters
    ----------
    recorder : bool
        The recorder subscribes to every signal topic and ``/diagnostics``
        (and ``/clock`` in lock-step).
    lockstep : bool
        In lock-step every node uses sim time (one ``/clock`` subscription
        each, plus the sensor's own) and the drive publishes ``/clock``.
    """
    r = 1 if recorder else 0
    ends = {
        topics.WRENCH: (1, 1 + r),
        topics.REFERENCE: (1, 1 + r),
        topics.FEEDFORWARD: (1, 1 + r),
        topics.TISSUE: (1, 0 + r),
        topics.COMMAND: (1, 1 + r),
        topics.JOINT_STATES: (1, 2 + r),
    }
    if lockstep:
        # Time sources of the four nodes and the sensor's trigger; the recorder
        # has a time source and records /clock.
        ends[topics.CLOCK] = (1, 5 + 2 * r)
    return ends


def format_endpoints(ends):
    """``'topic=pubs/subs,...'``: the form of the ``start_barrier`` parameter."""
    return ','.join(f'{t}={p}/{s}' for t, (p, s) in ends.items())


def parse_endpoints(text):
    """Inverse of :func:`format_endpoints`; ``'graph'`` and ``'graph+recorder'`` too.

    Raises
    ------
    ValueError
        If the text is malformed.
    """
    text = text.strip()
    if text in ('graph', 'graph+recorder'):
        return graph_endpoints(recorder=text.endswith('recorder'))
    if text in ('', 'none'):
        return {}
    ends = {}
    for item in text.split(','):
        try:
            topic, counts = item.split('=')
            pubs, subs = counts.split('/')
            ends[topic.strip()] = (int(pubs), int(subs))
        except ValueError:
            raise ValueError(f"start_barrier: expected 'topic=pubs/subs,...', got {item!r}") \
                from None
    return ends


class GraphBarrier:
    """Polls the ROS graph until every expected endpoint is discovered.

    Parameters
    ----------
    node : rclpy.node.Node
    endpoints : dict
        ``{topic: (publishers, subscriptions)}`` minimum counts.
    settle_s : float
        Extra wait after discovery, so that every reader is matched by every
        writer (discovery of an endpoint precedes matching by a little).
    """

    def __init__(self, node, endpoints, settle_s=0.5, publishers=()):
        self._node = node
        self._endpoints = dict(endpoints)
        self._settle_s = float(settle_s)
        # The node's own publishers must also be *matched* with as many
        # subscriptions as the graph has (discovery precedes matching; a
        # volatile sample sent before a reader is matched never reaches it).
        self._publishers = [p for p in publishers if p.topic_name in self._endpoints]
        self._seen_at = None
        self.started_at = time.monotonic()

    def missing(self):
        """Return ``[(topic, have_pubs, want_pubs, have_subs, want_subs)]`` not yet met."""
        out = []
        intra = _INTRA
        for topic, (pubs, subs) in self._endpoints.items():
            have_p = self._node.count_publishers(topic)
            have_s = self._node.count_subscribers(topic)
            if intra is not None:
                have_s += intra.hidden_subscribers(topic)
            if have_p < pubs or have_s < subs:
                out.append((topic, have_p, pubs, have_s, subs))
        for pub in self._publishers:
            want = self._endpoints[pub.topic_name][1]
            matched = pub.get_subscription_count()
            if matched < want:
                out.append((pub.topic_name, 'matched', want, matched, want))
        return out

    def ready(self):
        """Return true once every endpoint was seen and the settle time has passed."""
        if self._seen_at is None:
            if self.missing():
                return False
            self._seen_at = time.monotonic()
        return time.monotonic() - self._seen_at >= self._settle_s


# ------------------------------------------------------------------ health
# ------------------------------------------------------------------ intruders
class PublisherGuard:
    """Tells whether every publisher on a topic is the node expected to publish it.

    A second tool publishing on the command (or wrench) topic must not be
    followed (docs/design.md, *Faults and restarts*). A message does not say
    which writer sent it (rclpy's message info has no publisher id, and the
    EventsExecutor gives none), so the guard judges the topic: the
    subscription's matched-publisher count is read on every message (about
    2 us) and, when it changes, the graph says which nodes the publishers
    belong to. A publisher whose node is not yet known (a new participant's
    name arrives some 100 ms after its first match) counts as foreign until
    the graph names it; while the topic is not clean the graph is asked again
    every ``recheck_s``. A SIGKILLed publisher stays matched until DDS's
    liveliness lease ends (about 20 s with Fast DDS's defaults): one of the
    expected node is harmless, a foreign one holds the topic unclean that long.

    Parameters
    ----------
    node : rclpy.node.Node
    subscription : rclpy.subscription.Subscription
    expected : str
        Fully qualified name of the one node whose publishers are trusted.
    recheck_s : float
        While the topic is not clean, the graph is asked again this often.
    clear_s : float
        An unclean topic counts as clean again only once the graph has shown
        no foreign publisher for this long: quick to stop, slow to resume (a
        graph cache that briefly loses an endpoint must not let it through).
    """

    def __init__(self, node, subscription, expected, recheck_s=0.01, clear_s=0.1):
        self._node = node
        self._log = NodeLog(node.get_logger())
        self._sub = subscription
        self._topic = subscription.topic_name
        self.expected = expected
        self._recheck_ns = int(recheck_s * 1e9)
        self._clear_ns = int(clear_s * 1e9)
        self._count = 0
        self._next_ns = 0
        self._clean_since_ns = None
        self.clean = True
        #: Foreign publishers at the last check, e.g. ``('/intruder',)``.
        self.foreign = ()
        #: How many times the topic turned unclean.
        self.detections = 0

    def check(self, now_ns):
        """Return whether the topic is clean now (``now_ns``: any monotonic clock)."""
        count = self._sub.get_publisher_count()
        if count == self._count and (self.clean or now_ns < self._next_ns):
            return self.clean
        self._count = count
        self._next_ns = now_ns + self._recheck_ns
        foreign = []
        for info in self._node.get_publishers_info_by_topic(self._topic):
            name = _qualified(info.node_namespace, info.node_name)
            if name != self.expected:
                if info.node_name.startswith('_NODE_NAME_UNKNOWN'):
                    name = 'an unidentified node (gid ' + ''.join(
                        f'{b:02x}' for b in info.endpoint_gid[:12]) + ')'
                foreign.append(name)
        foreign = tuple(sorted(foreign))
        if foreign:
            self._clean_since_ns = None
            if foreign != self.foreign:
                if self.clean:
                    self.detections += 1
                self._log.warning(
                    f"{self._topic}: publisher from {', '.join(foreign)}, expected only"
                    f' {self.expected}: its messages are not used')
            self.clean = False
            self.foreign = foreign
        elif not self.clean:
            if self._clean_since_ns is None:
                self._clean_since_ns = now_ns
            if now_ns - self._clean_since_ns >= self._clear_ns:
                self._log.info(
                    f'{self._topic}: only {self.expected} publishes again')
                self.clean = True
                self.foreign = ()
        return self.clean


def _qualified(namespace, name):
    return f"{namespace.rstrip('/')}/{name}"


def status_qos():
    """Reliable, transient-local, depth 1: a state published when it changes."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


class LatencyStats:
    """Latencies of a run [s] in a histogram: constant-time ``add`` and ``summary``.

    ``bin_s`` (2 us) bins up to ``range_s``; latencies beyond in ``coarse_bin_s``
    (0.1 ms) bins up to ``coarse_range_s`` (2 s; longer ones count in the last),
    so percentiles are exact to 2 us (0.1 ms beyond 20 ms) and taking them costs
    the same (~25 us) after ten seconds as after ten hours, in constant memory:
    the nodes report them on ``/diagnostics`` at 5 Hz from the 1 kHz thread,
    where sorting every value would stall a cycle longer and longer as a run
    goes on. (Latencies beyond the fine range were once kept exactly as "rare";
    in an overloaded graph they are not: ``chisel soak --shape processes`` saw the
    drive grow by 0.5 MB a minute.)
    """

    def __init__(self, range_s=0.02, bin_s=2e-6, coarse_range_s=2.0, coarse_bin_s=1e-4):
        self._scale = 1.0 / bin_s
        self._bin_s = bin_s
        self._bins = np.zeros(int(round(range_s / bin_s)), dtype=np.int64)
        self._size = self._bins.size
        self._coarse_scale = 1.0 / coarse_bin_s
        self._coarse_bin_s = coarse_bin_s
        self._coarse = np.zeros(int(round(coarse_range_s / coarse_bin_s)), dtype=np.int64)
        self._coarse_last = self._coarse.size - 1
        self._n = 0
        self._max = 0.0

    def add(self, value_s):
        """Record one latency [s] (negative values count as 0)."""
        i = int(value_s * self._scale)
        if i < self._size:
            self._bins[i if i > 0 else 0] += 1
        else:
            j = int(value_s * self._coarse_scale)
            self._coarse[j if j < self._coarse_last else self._coarse_last] += 1
        self._n += 1
        if value_s > self._max:
            self._max = value_s

    @property
    def count(self):
        """Number of latencies recorded."""
        return self._n

    def summary(self):
        """``{'p50': ..., 'p99': ..., 'p99.9': ..., 'max': ...}`` in seconds (empty if none).

        Nearest-rank percentiles; within the histogram, the upper edge of the
        bin holding the rank (capped at the maximum).
        """
        if self._n == 0:
            return {}
        cumulative = np.cumsum(self._bins)
        in_bins = int(cumulative[-1])
        coarse = None
        out = {}
        for key, q in (('p50', 0.5), ('p99', 0.99), ('p99.9', 0.999)):
            rank = max(1, int(np.ceil(q * self._n)))
            if rank <= in_bins:
                i = int(np.searchsorted(cumulative, rank))
                out[key] = min((i + 1) * self._bin_s, self._max)
            else:
                if coarse is None:
                    coarse = np.cumsum(self._coarse)
                j = int(np.searchsorted(coarse, rank - in_bins))
                out[key] = self._max if j == self._coarse_last else min(
                    (j + 1) * self._coarse_bin_s, self._max)
        out['max'] = self._max
        return out


class Diagnostics:
    """Publishes one node's health on ``/diagnostics`` at ``rate_hz`` (steady clock).

    Under :func:`run_nodes` the status is published as the control loop's
    idle work (when due, and when the next deadline leaves time: building a
    ``DiagnosticArray`` takes a few hundred microseconds in the loaded
    loop); elsewhere on a steady-clock rcl timer.

    Parameters
    ----------
    node : rclpy.node.Node
    values : callable
        Returns ``(level, message, {key: value})`` with ``level`` one of
        ``DiagnosticStatus.OK/WARN/ERROR``.
    rate_hz : float
    """

    #: Idle time [ns] a status needs before the next deadline.
    PUBLISH_NS = 500_000

    def __init__(self, node, values, rate_hz=5.0):
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        from rclpy.clock import Clock, ClockType
        self._classes = (DiagnosticArray, DiagnosticStatus, KeyValue)
        self._node = node
        self._values = values
        self._pub = node.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        self._period_s = 1.0 / rate_hz
        self._next = time.monotonic()
        loop = control_loop()
        if loop is not None:
            loop.add_idle_work(self._idle)
        else:
            # Steady clock: health must be published even while sim time stands still.
            self._timer = node.create_timer(self._period_s, self.publish,
                                            clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _idle(self, until_ns):
        now = time.monotonic()
        # Published when due and the deadline leaves time, or at the latest one
        # period late (a loop that never has 0.5 ms to spare, e.g. at 2 kHz).
        if now >= self._next and (time.time_ns() < until_ns - self.PUBLISH_NS
                                  or now >= self._next + self._period_s):
            self._next = max(self._next + self._period_s, now)
            self.publish()
        return False

    def publish(self):
        """Publish the node's status now."""
        array_cls, status_cls, kv_cls = self._classes
        level, message, values = self._values()
        status = status_cls(level=level, name=f'chisel/{self._node.get_name()}',
                            message=message, hardware_id=self._node.get_fully_qualified_name())
        status.values = [kv_cls(key=str(k), value=_fmt(v)) for k, v in values.items()]
        msg = array_cls(status=[status])
        msg.header.stamp = self._node.get_clock().now().to_msg()
        self._pub.publish(msg)


def _fmt(value):
    if isinstance(value, float):
        return f'{value:.9g}'
    return str(value)


# ------------------------------------------------------------------ helpers
def make_executor():
    """Return the executor of every node process (module docstring: why this one)."""
    if os.environ.get('CHISEL_EXECUTOR', 'events') == 'single':
        return SingleThreadedExecutor()
    from rclpy.experimental import EventsExecutor
    return EventsExecutor()


class _RclTimer:
    """An rcl timer with the :class:`LoopTimer` interface (a node outside run_nodes)."""

    def __init__(self, node, period_s, callback):
        self._timer = node.create_timer(period_s, callback)

    @property
    def timer_period_ns(self):
        """Period [ns]; assigning changes it."""
        return self._timer.timer_period_ns

    @timer_period_ns.setter
    def timer_period_ns(self, value):
        self._timer.timer_period_ns = int(value)

    def current_deadline_ns(self, now_ns):
        """Deadline [ns] of the call in progress (the one before the next)."""
        return now_ns + (self._timer.time_until_next_call() or 0) - self._timer.timer_period_ns

    def cancel(self):
        """Stop calling."""
        self._timer.cancel()


class LoopTimer:
    """A periodic callback of a :class:`ControlLoop`, on absolute deadlines.

    Deadlines are the multiples of the period on the system clock (the ROS
    clock of a realtime node), so timers of the same period in one process
    fire in the same wake-up, in their ``order``.
    """

    def __init__(self, period_ns, callback, order):
        self._period_ns = int(period_ns)
        self.callback = callback
        self.order = order
        self.deadline_ns = None
        self.cancelled = False

    @property
    def timer_period_ns(self):
        """Period [ns]; assigning changes it from the next deadline on."""
        return self._period_ns

    @timer_period_ns.setter
    def timer_period_ns(self, value):
        self._period_ns = int(value)
        self.deadline_ns = None

    def current_deadline_ns(self, now_ns):
        """Deadline [ns] of the call in progress."""
        return self.deadline_ns

    def cancel(self):
        """Stop calling."""
        self.cancelled = True


class ControlLoop:
    """The periodic callbacks and the idle work of a process, on the executor's thread.

    Why not rcl timers: the ``EventsExecutor`` runs its timers on a thread of
    their own that hands each expiry to the executor's thread, two context
    switches per tick, and each costs tens of microseconds on a virtual
    machine. Here the executor's thread sleeps in ``spin_once`` exactly until
    the next deadline and calls the due timers itself: one wake-up per period
    for the sensor and the drive together (docs/graph.md, "Timers that keep
    time").

    Idle work (the recorder's disk writes) runs on the same thread when no
    subscription callback is ready, and stops before the next deadline: no
    second Python thread competes for the GIL with the control loop. The
    thread may wake :attr:`WAKE_EARLY_NS` before a deadline and poll until it.
    """

    #: Idle work stops this long before the next timer deadline [ns].
    IDLE_MARGIN_NS = 100_000
    #: The thread sleeps until this long before a deadline, then polls the
    #: executor until the deadline [ns] (``CHISEL_WAKE_EARLY_US``; default 0,
    #: no polling). Polling the last 150 us once halved the floor's median
    #: latency, before the CPU wake-up latency request; on the slower machine
    #: of 2026-12-17, with intra-process delivery, it cost the realtime graph
    #: 0.25 core that its other work and the DDS threads needed: without it
    #: p50 0.52 -> 0.38 ms, p99 2.27 -> 1.29 ms, stale cycles 1.6 -> 0.44 %
    #: (``chisel bench``, medians of 3; docs/results.md, "A slower machine").
    WAKE_EARLY_NS = 0
    #: Without timers (lock-step), idle work gets this slice [ns] ...
    IDLE_SLICE_NS = 2_000_000
    #: ... at the latest after this many callbacks in a row.
    IDLE_EVERY = 100

    def __init__(self, clock_ns=time.time_ns, wake_early_ns=None):
        self._clock_ns = clock_ns
        if wake_early_ns is None:
            wake_early_ns = wake_early_from_env()
        self.wake_early_ns = int(wake_early_ns)
        self._timers = []
        self._idle = []
        #: Subscription callbacks run so far (see :func:`subscribe`).
        self.activity = 0

    def create_timer(self, period_s, callback, order=0):
        """Add a :class:`LoopTimer` calling ``callback()`` every ``period_s``."""
        timer = LoopTimer(int(round(period_s * 1e9)), callback, order)
        self._timers.append(timer)
        self._timers.sort(key=lambda t: t.order)
        return timer

    def add_idle_work(self, work):
        """Call ``work(until_ns)`` when idle; it returns whether work remains.

        ``work`` should stop at ``until_ns`` (on this loop's clock).
        """
        self._idle.append(work)

    def fire_due(self, now_ns):
        """Call every timer whose deadline has passed; return the next deadline [ns]."""
        nxt = None
        for timer in self._timers:
            if timer.cancelled:
                continue
            if timer.deadline_ns is None:
                timer.deadline_ns = (now_ns // timer.timer_period_ns + 1) * timer.timer_period_ns
            elif timer.deadline_ns <= now_ns:
                timer.callback()
                period = timer.timer_period_ns
                # The next deadline after now; the ones slept through are the
                # callback's to catch up (TickSchedule).
                timer.deadline_ns += period * ((now_ns - timer.deadline_ns) // period + 1)
            if timer.deadline_ns is not None and (nxt is None or timer.deadline_ns < nxt):
                nxt = timer.deadline_ns
        return nxt

    def run_idle(self, until_ns):
        """Run the idle work until ``until_ns``; return whether any remains."""
        more = False
        for work in self._idle:
            more = work(until_ns) or more
        return more

    def spin(self, executor, running, max_wait_s=0.1):
        """Spin ``executor``, fire the timers and run idle work while ``running()``.

        ``running`` is checked before each wait (at least every ``max_wait_s``),
        not between the callbacks of a cycle.
        """
        clock = self._clock_ns
        busy = 0
        drain = _INTRA.drain if _INTRA is not None else (lambda: 0)
        while True:
            nxt = self.fire_due(clock())
            before = self.activity
            drain()  # what the timers published to this process's subscribers
            executor.spin_once(timeout_sec=0.0)
            drain()  # ... and what that callback published
            if self.activity != before and (nxt is not None or busy < self.IDLE_EVERY):
                busy += 1
                continue  # callbacks are flowing: the cycle is not done yet
            busy = 0
            if self._idle:
                until = clock() + self.IDLE_SLICE_NS if nxt is None else \
                    nxt - self.IDLE_MARGIN_NS
                if self.run_idle(until) and nxt is None:
                    continue
            if not running():
                return
            wait = max_wait_s if nxt is None else (nxt - clock() - self.wake_early_ns) * 1e-9
            if wait > 0.0:
                executor.spin_once(timeout_sec=min(wait, max_wait_s))
            # else: poll (spin_once without waiting) until the deadline passes.


class IntraProcess:
    """Delivery of the graph's signal topics between the nodes of one process, past DDS.

    rclpy has no intra-process communication. In the container every link
    between two of its nodes was a Fast DDS intra-process delivery: inside
    ``publish`` the reliable writer hands the sample to each local reader,
    and the executor then calls the reader's callback through its event
    queue. On the slow 2-core machine that machinery, twelve deliveries a
    cycle, was about a third of the container's thread, and the thread was
    saturated (docs/graph.md, "Intra-process delivery"). Here, as rclcpp's
    intra-process manager does, a publisher of this process posts the
    serialized message to the process's subscribers of its topic, and the
    :class:`ControlLoop` calls them in order on the executor's thread: the
    same bytes, the same callbacks, no copy through DDS.

    Scope: realtime mode, raw (serialized) subscriptions, the topics in
    :data:`chisel_common.topics.GRAPH_TOPICS` whose publishing node
    (:data:`chisel_common.topics.PUBLISHER_NODE`) runs in this process.
    Lock-step keeps DDS throughout (its bit-exact runs are judged against
    the simulator). A served subscriber has no DDS reader, so DDS readers
    elsewhere (a recorder process, a test, ``ros2 topic echo``) still get
    every message, and the publisher skips DDS when it has none; a
    subscriber that guards its topic against intruders (:class:`PublisherGuard`)
    keeps a DDS reader that only counts the topic's publishers (best effort,
    depth 1; every message on it is either this process's own copy or an
    intruder's, neither used). :class:`GraphBarrier` counts the served
    subscribers that have no DDS reader as present.

    Parameters
    ----------
    local_nodes : iterable of str
        Names of the nodes this process runs (``'force_sensor'``, ...).
    """

    def __init__(self, local_nodes):
        local = {f'/chisel/{n}' for n in local_nodes}
        self.topics = frozenset(t for t in topics.GRAPH_TOPICS
                                if topics.PUBLISHER_NODE[t] in local)
        self._subscribers = {t: [] for t in self.topics}
        self._hidden = collections.Counter()
        self._queue = collections.deque()

    def serves(self, node, topic):
        """Return whether ``topic`` goes past DDS for ``node`` (realtime, published here)."""
        return topic in self.topics and getattr(node, 'mode', None) == 'realtime'

    def add_subscriber(self, topic, callback, hidden=True):
        """Deliver ``topic`` to ``callback(data)``; ``hidden``: it has no DDS reader."""
        self._subscribers[topic].append(callback)
        if hidden:
            self._hidden[topic] += 1

    def hidden_subscribers(self, topic):
        """Return how many served subscribers of ``topic`` DDS does not see."""
        return self._hidden[topic]

    def post(self, topic, data):
        """Queue ``data`` for every subscriber of ``topic`` in this process."""
        for callback in self._subscribers[topic]:
            self._queue.append((callback, data))

    def drain(self):
        """Call the queued subscribers in order (and what they publish); return how many."""
        queue = self._queue
        n = 0
        while queue:
            callback, data = queue.popleft()
            callback(data)
            n += 1
        return n


class IntraProcessPublisher:
    """A publisher of a served topic: posts to this process's subscribers, DDS for the rest.

    Has what the nodes and :class:`GraphBarrier` use of an rclpy publisher:
    ``publish(data)``, ``topic_name``, ``get_subscription_count()`` and
    ``handle`` (the DDS publisher's).
    """

    def __init__(self, publisher, intra):
        self._pub = publisher
        self._intra = intra
        self.topic_name = publisher.topic_name
        self.handle = publisher.handle

    def publish(self, data):
        """Post the serialized ``data`` here; publish it to DDS if DDS has readers."""
        self._intra.post(self.topic_name, data)
        if self._pub.get_subscription_count():
            self._pub.publish(data)

    def get_subscription_count(self):
        """DDS readers matched, plus this process's served subscribers without one."""
        return self._pub.get_subscription_count() + \
            self._intra.hidden_subscribers(self.topic_name)


class _ServedSubscription:
    """What a served subscriber without a DDS reader returns: its topic name."""

    def __init__(self, topic):
        self.topic_name = topic


#: Best effort, depth 1: the DDS reader a guarded served subscriber keeps to
#: count the topic's publishers (it matches reliable writers too).
GUARD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)


def publisher(node, msg_type, topic, qos):
    """``node.create_publisher`` of the hot path: intra-process where :class:`IntraProcess` serves.

    The nodes publish serialized messages (``chisel_common.wire``) on it.
    """
    pub = node.create_publisher(msg_type, topic, qos)
    if _INTRA is not None and _INTRA.serves(node, topic):
        return IntraProcessPublisher(pub, _INTRA)
    return pub


_INTRA = None


def wake_early_from_env():
    """Return ``CHISEL_WAKE_EARLY_US`` in ns (unset: :attr:`ControlLoop.WAKE_EARLY_NS`).

    Raises
    ------
    StartupError
        If it is not a number of microseconds in [0, 1000].
    """
    text = os.environ.get('CHISEL_WAKE_EARLY_US')
    if text is None:
        return ControlLoop.WAKE_EARLY_NS
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not 0.0 <= value <= 1000.0:
        raise StartupError(f'CHISEL_WAKE_EARLY_US must be microseconds in [0, 1000],'
                           f' got {text!r}')
    return int(value * 1000)


_LOOP = None


def control_loop():
    """Return the :class:`ControlLoop` of this process (None outside :func:`run_nodes`)."""
    return _LOOP


def clock_ns(node):
    """Return a callable giving the node's ROS time in integer nanoseconds.

    Without sim time the ROS clock is the system clock, and ``time.time_ns``
    reads it about ten times faster than ``node.get_clock().now()`` (the
    1 kHz paths read it several times a cycle).
    """
    if node.get_parameter('use_sim_time').value:
        clock = node.get_clock()
        return lambda: clock.now().nanoseconds
    return time.time_ns


def subscribe(node, msg_type, topic, callback, qos, raw=False, guarded=False):
    """``node.create_subscription`` whose calls the process's control loop counts.

    The loop runs idle work only when no subscription callback is ready; a
    callback made here tells it one ran. A raw subscription to a topic that
    this process publishes is served by :class:`IntraProcess` in realtime;
    ``guarded``: the caller guards the topic with a :class:`PublisherGuard`,
    which needs a DDS reader to count the publishers (returned).
    """
    loop = _LOOP
    if loop is None:
        return node.create_subscription(msg_type, topic, callback, qos, raw=raw)

    def counted(msg):
        loop.activity += 1
        callback(msg)
    if raw and _INTRA is not None and _INTRA.serves(node, topic):
        _INTRA.add_subscriber(topic, counted, hidden=not guarded)
        if not guarded:
            return _ServedSubscription(topic)
        return node.create_subscription(msg_type, topic, lambda data: None, GUARD_QOS, raw=True)
    return node.create_subscription(msg_type, topic, counted, qos, raw=raw)


def create_loop_timer(node, period_s, callback, order=0):
    """Create a periodic callback: on the process's :class:`ControlLoop` under run_nodes.

    Outside :func:`run_nodes` (a node built by a test) it is an rcl timer.
    Both have ``cancel()``, ``timer_period_ns`` and ``current_deadline_ns(now)``.
    """
    if _LOOP is not None:
        return _LOOP.create_timer(period_s, callback, order)
    return _RclTimer(node, period_s, callback)


#: SCHED_FIFO priority of a realtime control process (``CHISEL_RT_PRIORITY``
#: overrides it; 0 keeps normal scheduling). Below the kernel's own threads
#: (50 for interrupt threads on PREEMPT_RT), as ros2_control's controller
#: manager does.
DEFAULT_RT_PRIORITY = 40

#: CPython's GIL switch interval in a realtime process [s] (run_nodes).
REALTIME_SWITCH_INTERVAL_S = 1e-4

_MCL_CURRENT, _MCL_FUTURE, _MCL_ONFAULT = 1, 2, 4


def realtime_scheduling(priority=None):
    """Run the calling thread under SCHED_FIFO with memory locked, where permitted.

    Parameters
    ----------
    priority : int, optional
        SCHED_FIFO priority (1-99); ``None`` reads ``CHISEL_RT_PRIORITY``
        (default :data:`DEFAULT_RT_PRIORITY`); 0 leaves scheduling alone.

    Returns
    -------
    str
        One line saying what was set, or why normal scheduling stays.
    """
    if priority is None:
        try:
            priority = int(os.environ.get('CHISEL_RT_PRIORITY', DEFAULT_RT_PRIORITY))
        except ValueError:
            return ('CHISEL_RT_PRIORITY must be an integer 0-99:'
                    ' normal scheduling')
    if priority <= 0:
        return 'realtime scheduling off (priority 0): normal scheduling'
    parts = []
    try:
        # pid 0 is the calling thread: the executor's. Threads started later
        # (a recorder's writer) inherit it unless they lower themselves.
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(min(priority, 99)))
        parts.append(f'SCHED_FIFO {min(priority, 99)}')
    except (PermissionError, OSError, AttributeError) as exc:
        parts.append(f'SCHED_FIFO not permitted ({exc.__class__.__name__}): normal scheduling')
    try:
        import ctypes
        libc = ctypes.CDLL(None, use_errno=True)
        # Everything mapped now is faulted in and locked (code, heap); later
        # allocations are locked as they are touched (MCL_ONFAULT): populating
        # each new mapping at once (plain MCL_FUTURE) stalled a cycle by
        # ~27 ms when the recorder's first chunk was allocated.
        for flags in (_MCL_CURRENT, _MCL_CURRENT | _MCL_FUTURE | _MCL_ONFAULT):
            if libc.mlockall(flags) != 0:
                raise OSError(ctypes.get_errno(), os.strerror(ctypes.get_errno()))
        parts.append('memory locked')
    except (OSError, AttributeError) as exc:
        parts.append(f'memory not locked ({exc})')
    parts.append(_hold_cpu_wakeup_latency())
    return ', '.join(parts)


_CPU_LATENCY_FD = []


def _hold_cpu_wakeup_latency():
    """Ask the kernel for idle CPUs that wake at once, as long as this process runs.

    Writing a latency to ``/dev/cpu_dma_latency`` (and keeping it open) is the
    kernel's PM QoS request that cyclictest and tuned's latency-performance
    profile make: idle CPUs then poll instead of halting. On this virtual
    machine a halted virtual CPU woke 60 us to several ms late; holding 0 us
    took the graph's median latency from ~0.42 to ~0.28 ms and its p99 from
    ~1.2 to ~0.6 ms (docs/results.md). The cost: idle CPUs spin (the host sees
    them busy); the process's own CPU time is unchanged. ``CHISEL_CPU_LATENCY_US``
    sets the request (``off``: none).
    """
    setting = os.environ.get('CHISEL_CPU_LATENCY_US', '0')
    if setting == 'off':
        return 'CPU wake-up latency not requested'
    try:
        latency_us = int(setting)
        fd = os.open('/dev/cpu_dma_latency', os.O_WRONLY)
        os.write(fd, latency_us.to_bytes(4, sys.byteorder, signed=True))
    except (OSError, ValueError) as exc:
        return f'CPU wake-up latency not requested ({exc})'
    _CPU_LATENCY_FD.append(fd)  # the request lasts while the file is open
    return f'CPU wake-up latency {latency_us} us requested'


def main(node_factory, args=None, name='node'):
    """Run one node until SIGINT/SIGTERM: the ``demo_nodes_py`` pattern.

    Parameters
    ----------
    node_factory : callable
        Builds the node (after ``rclpy.init``). A :class:`StartupError` (or
        ``ParameterError``) it raises is printed as one line on stderr and the
        process exits with code 2.
    args : list of str, optional
        Command-line arguments (``--ros-args ...``); ``None`` means ``sys.argv``.
    name : str
        Prefix of the one-line start-up error when the node has none.

    Returns
    -------
    int
        Exit code: 0 after a clean shutdown, 2 after a start-up error.
    """
    return run_nodes([node_factory], args=args, name=name)


def run_nodes(node_factories, args=None, name='node', realtime=True, before_spin=None,
              intra_process=None):
    """Run several nodes in one process under one executor until SIGINT/SIGTERM.

    A node process (:func:`main`) runs one; the container
    (``chisel_bringup.container``) runs the whole graph, as a ROS 2 component
    container does. The run ends on a signal, or when any node sets
    ``done = True``; a node that also sets ``fatal`` to a one-line reason
    makes the process print it and exit with code 2.

    Parameters
    ----------
    node_factories : sequence of callable
        Each builds one node after ``rclpy.init``, in order.
    args : list of str, optional
        ``--ros-args ...``; ``None`` means ``sys.argv``.
    name : str
        Prefix of a start-up error that names no node.
    realtime : bool
        If any node runs in realtime mode (``node.mode == 'realtime'``), put
        the executor's thread under SCHED_FIFO with memory locked
        (:func:`realtime_scheduling`). Lock-step runs are batch jobs and keep
        normal scheduling.
    before_spin : callable, optional
        ``before_spin(nodes)`` once every node is built.
    intra_process : iterable of str, optional
        Names of the nodes built here: links between them go past DDS in
        realtime (:class:`IntraProcess`). ``None``: DDS for every link.

    Returns
    -------
    int
        0 after a clean shutdown, 2 after a start-up error.
    """
    # rclpy's own handlers only shut the context down, which an EventsExecutor
    # never notices; Python handlers end the spin loop below instead.
    global _LOOP, _INTRA
    try:
        loop = ControlLoop()
    except StartupError as exc:
        print(str(exc), file=sys.stderr, flush=True)
        return 2
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    _INTRA = IntraProcess(intra_process) if intra_process is not None else None
    _LOOP = loop
    stop = []

    def request_stop(signum, frame):
        stop.append(signum)

    previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    nodes = []
    executor = None
    code = 0
    try:
        for factory in node_factories:
            nodes.append(factory())
        if realtime and any(getattr(n, 'mode', None) == 'realtime' for n in nodes):
            nodes[0].get_logger().info(realtime_scheduling())
            # Another Python thread (the recorder's sync thread) holding the
            # GIL hands it over within this interval (CPython's default: 5 ms).
            sys.setswitchinterval(REALTIME_SWITCH_INTERVAL_S)
        if before_spin is not None:
            before_spin(nodes)
        executor = make_executor()
        for node in nodes:
            executor.add_node(node)
        # Everything built so far lives as long as the process: keep it out of
        # the cyclic collector, so a full collection never stalls a 1 kHz
        # cycle; the young generation is collected rarely (the 1 kHz path
        # allocates no reference cycles).
        gc.collect()
        gc.freeze()
        gc.set_threshold(50_000, 50, 100)
        # spin_once returns to Python at least every 0.1 s, where the signal
        # handlers run.
        loop.spin(executor, lambda: not stop and rclpy.ok()
                  and not any(getattr(n, 'done', False) for n in nodes))
    except StartupError as exc:
        print(str(exc), file=sys.stderr, flush=True)
        code = 2
    except ParameterError as exc:
        print(f'{name}: {exc}', file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if nodes:
            nodes[0].get_logger().info(f'cpu time {time.process_time():.3f} s')
        try:
            for node in nodes:
                close = getattr(node, 'close', None)
                if close is not None:
                    close()
        finally:
            if executor is not None:
                executor.shutdown(timeout_sec=1.0)
            for node in nodes:
                node.destroy_node()
        rclpy.try_shutdown()
        _LOOP = None
        _INTRA = None
        fatal = [n.fatal for n in nodes if getattr(n, 'fatal', None)]
        if fatal:
            # A node found at run time that it cannot go on: its one-line
            # reason is the last thing the process prints.
            print('\n'.join(fatal), file=sys.stderr, flush=True)
            code = 2
        for s, handler in previous.items():
            signal.signal(s, handler)
    return code
