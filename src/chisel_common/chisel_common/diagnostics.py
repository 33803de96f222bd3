"""A node's health: latency statistics and its status on ``/diagnostics``."""

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType

from chisel_common import topics
from chisel_common.wire import encode_diagnostic_array

__all__ = ['LatencyStats', 'Diagnostics']


class LatencyStats:
    """Latencies of a run [s] in a histogram: constant-time ``add`` and ``summary``.

    ``bin_s`` (2 us) bins up to ``range_s``; latencies beyond in ``coarse_bin_s``
    (0.1 ms) bins up to ``coarse_range_s`` (2 s; longer ones count in the last),
    so percentiles are exact to 2 us (0.1 ms beyond 20 ms) and taking them costs
    the same (~25 us) after ten seconds as after ten hours, in constant memory:
    the nodes report them on ``/diagnostics`` at 5 Hz from the 1 kHz thread,
    where sorting every value would stall a cycle longer and longer as a run
    goes on. Long latencies are binned too, not kept: in an overloaded graph
    they are not rare (docs/results.md, "Soak").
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

    In a process with a :class:`~chisel_common.loop.ControlLoop` (the
    context's ``loop``) the status is published as the loop's idle work (when
    due, and when the next deadline leaves time: a node's status takes some
    40 us to build and publish, a few times that in the loaded loop);
    without one on a steady-clock rcl timer.

    Parameters
    ----------
    node : rclpy.node.Node
    values : callable
        Returns ``(level, message, {key: value})`` with ``level`` one of
        ``DiagnosticStatus.OK/WARN/ERROR``.
    rate_hz : float
    context : ProcessContext, optional
        The node's process; ``None``: a process of its own without a loop.
    """

    #: Idle time [ns] a status needs before the next deadline.
    PUBLISH_NS = 500_000

    def __init__(self, node, values, rate_hz=5.0, context=None):
        self._node = node
        self._values = values
        self._pub = node.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        self._period_s = 1.0 / rate_hz
        self._next = time.monotonic()
        loop = context.loop if context is not None else None
        self._loop = loop
        if loop is not None:
            loop.add_idle_work(self._idle)
        else:
            # Steady clock: health must be published even while sim time stands still.
            self._timer = node.create_timer(self._period_s, self.publish,
                                            clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _idle(self, until_ns):
        now = time.monotonic()
        # Published when due and the deadline leaves time, or at the latest one
        # period late (a loop that never has 0.5 ms to spare, e.g. at 2 kHz);
        # one node's status a pass: the nodes of a process fall due together,
        # and five statuses forced out in one slot (~0.1-0.4 ms each) ran past
        # a 2 kHz deadline every time (docs/results.md, "Observers last, fewer
        # clocks, 2026-12-25 morning").
        if now >= self._next and (time.time_ns() < until_ns - self.PUBLISH_NS
                                  or now >= self._next + self._period_s) \
                and self._loop.claim_pass():
            self._next = max(self._next + self._period_s, now)
            self.publish()
        return False

    def publish(self):
        """Publish the node's status now, as CDR bytes (``wire.encode_diagnostic_array``)."""
        level, message, values = self._values()
        if isinstance(level, bytes):  # DiagnosticStatus.OK/WARN/ERROR are one byte
            level = level[0]
        node = self._node
        data = encode_diagnostic_array(
            node.get_clock().now().nanoseconds, '',
            [(level, f'chisel/{node.get_name()}', message, node.get_fully_qualified_name(),
              [(str(k), _fmt(v)) for k, v in values.items()])])
        self._pub.publish(data)


def _fmt(value):
    if isinstance(value, float):
        return f'{value:.9g}'
    return str(value)
