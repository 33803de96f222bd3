"""Thin rclpy glue shared by every node of the graph.

* parameters: declare ROS parameters from a package's :class:`ParamSpec` list
  (with descriptors), validate them at start-up (one-line error, exit code 2)
  and on every run-time change (the node rebuilds its core from the candidate
  set; a failure rejects the change and the old value stays);
* QoS profiles of the two timing modes;
* the start barrier of a graph (every endpoint discovered, then a settle delay);
* :func:`main`, the ``demo_nodes_py`` main() pattern with a clean SIGINT/SIGTERM
  shutdown for the executor chosen here.

Executor decision (measured on the 2-core machine, SPEC section 7): the
``rclpy.experimental.EventsExecutor`` runs the lock-step ring about twice as
fast as the ``SingleThreadedExecutor``, but its ``spin()`` holds the GIL inside
C++ and neither rclpy's signal handlers nor Python's ever get to run: the
process hangs on SIGINT and on SIGTERM. ``spin_until_future_complete(f,
timeout)`` returns to Python after the timeout, so :func:`main` spins in such a
loop (on a future that never completes) with Python signal handlers that end
it; shutdown then takes at most one timeout (0.1 s). Set
``CHISEL_EXECUTOR=single`` to use the ``SingleThreadedExecutor`` instead.

QoS decision:

* lockstep: reliable, keep-all, volatile. Nothing may be dropped and the ring
  never has more than a few messages in flight, so keep-all costs no memory.
* realtime: reliable, keep-last 100, volatile. On one machine a reliable
  sample is almost never retransmitted, so reliability costs latency only in
  the rare case where it saves a sample; the depth covers a recorder that
  falls 100 ms behind without ever blocking the 1 kHz publishers (keep-last
  never blocks the writer). Best effort would save ~100 us a hop (SPEC 7) but
  a lost command or wrench is a stale cycle and a gap in the recording.
"""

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
from rclpy.task import Future

from chisel_common import topics
from chisel_common.params import NAMESPACE, ParameterError

__all__ = [
    'NAMESPACE', 'StartupError', 'ParameterHandler', 'declare_parameters', 'qos_profile',
    'lockstep_qos', 'realtime_qos', 'graph_endpoints', 'parse_endpoints', 'format_endpoints',
    'GraphBarrier', 'LatencyStats', 'Diagnostics', 'make_executor', 'main',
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
        desc.additional_constraints = 'one of: ' + ', '.join(spec.choices)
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
    overrides = getattr(node, '_parameter_overrides', {})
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

    def __init__(self, node, endpoints, settle_s=0.5):
        self._node = node
        self._endpoints = dict(endpoints)
        self._settle_s = float(settle_s)
        self._seen_at = None
        self.started_at = time.monotonic()

    def missing(self):
        """Return ``[(topic, have_pubs, want_pubs, have_subs, want_subs)]`` not yet met."""
        out = []
        for topic, (pubs, subs) in self._endpoints.items():
            have_p = self._node.count_publishers(topic)
            have_s = self._node.count_subscribers(topic)
            if have_p < pubs or have_s < subs:
                out.append((topic, have_p, pubs, have_s, subs))
        return out

    def ready(self):
        """Return true once every endpoint was seen and the settle time has passed."""
        if self._seen_at is None:
            if self.missing():
                return False
            self._seen_at = time.monotonic()
        return time.monotonic() - self._seen_at >= self._settle_s


# ------------------------------------------------------------------ health
class LatencyStats:
    """Latencies of a run [s]; percentiles for the diagnostics.

    Keeps every value up to ``capacity`` (10 min at 1 kHz by default), then the
    latest ``capacity``: the bench wants figures over the whole run.
    """

    def __init__(self, capacity=600_000):
        self._values = np.zeros(capacity)
        self._n = 0

    def add(self, value_s):
        """Record one latency [s]."""
        self._values[self._n % self._values.size] = value_s
        self._n += 1

    @property
    def count(self):
        """Number of latencies recorded."""
        return self._n

    def summary(self):
        """``{'p50': ..., 'p99': ..., 'p99.9': ..., 'max': ...}`` in seconds (empty if none)."""
        if self._n == 0:
            return {}
        v = self._values[:min(self._n, self._values.size)]
        p50, p99, p999 = np.percentile(v, [50.0, 99.0, 99.9])
        return {'p50': float(p50), 'p99': float(p99), 'p99.9': float(p999),
                'max': float(v.max())}


class Diagnostics:
    """Publishes one node's health on ``/diagnostics`` at ``rate_hz`` (steady clock).

    Parameters
    ----------
    node : rclpy.node.Node
    values : callable
        Returns ``(level, message, {key: value})`` with ``level`` one of
        ``DiagnosticStatus.OK/WARN/ERROR``.
    rate_hz : float
    """

    def __init__(self, node, values, rate_hz=5.0):
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        from rclpy.clock import Clock, ClockType
        self._classes = (DiagnosticArray, DiagnosticStatus, KeyValue)
        self._node = node
        self._values = values
        self._pub = node.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        # Steady clock: health must be published even while sim time stands still.
        self._timer = node.create_timer(1.0 / rate_hz, self.publish,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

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
    # rclpy's own handlers only shut the context down, which an EventsExecutor
    # never notices; Python handlers end the spin_once loop below instead.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = []

    def request_stop(signum, frame):
        stop.append(signum)

    previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    node = None
    executor = None
    code = 0
    try:
        node = node_factory()
        executor = make_executor()
        executor.add_node(node)
        # Everything built so far lives as long as the process: keep it out of
        # the cyclic collector, so a full collection never stalls a 1 kHz cycle.
        gc.collect()
        gc.freeze()
        # A future that never completes: spin_until_future_complete then runs
        # the executor's own loop (in C++ for the EventsExecutor) for the
        # timeout and returns to Python, where the signal handlers run.
        never = Future()
        while not stop and rclpy.ok() and not getattr(node, 'done', False):
            executor.spin_until_future_complete(never, timeout_sec=0.1)
    except StartupError as exc:
        print(str(exc), file=sys.stderr, flush=True)
        code = 2
    except ParameterError as exc:
        print(f'{name}: {exc}', file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.get_logger().info(f'cpu time {time.process_time():.3f} s')
            try:
                close = getattr(node, 'close', None)
                if close is not None:
                    close()
            finally:
                if executor is not None:
                    executor.shutdown(timeout_sec=1.0)
                node.destroy_node()
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return code
