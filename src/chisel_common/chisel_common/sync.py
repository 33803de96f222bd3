"""ROS-free timing helpers of the nodes: the stamp join, the tick schedule, the drive's halts.

:class:`StampJoin`
    Joins inputs that carry the same header stamp (``t_k`` of sensor sample
    ``k``): the model joins wrench ``k`` with drive state ``k`` in lock-step,
    the controller joins reference ``k`` and feed-forward ``k`` (and, in
    lock-step, drive state ``k``).
:class:`TickSchedule`
    Absolute deadlines ``t_0 + k dt`` of a periodic source (the sensor, the
    drive): every tick whose deadline has passed is run, late ones are
    counted, nothing drifts (docs/graph.md, "Timers that keep time").
:class:`HaltWatch`
    Since when the drive has reported itself halted on its status topic: the
    controller disengages, and the model holds on the drive, once a halt has
    lasted longer than their limits (docs/design.md, *Faults and restarts*).
"""

__all__ = ['StampJoin', 'TickSchedule', 'HaltWatch']


class StampJoin:
    """Buffers values per input and releases the stamps every input has.

    Parameters
    ----------
    inputs : sequence of str
        Input names; the first one orders the release (see :meth:`put`).
    newest_only : bool
        ``False`` (lock-step): release every complete stamp, in stamp order;
        nothing is dropped. ``True`` (realtime): release only the newest
        complete stamp and drop every older value (its partner was lost, or
        the node fell behind and must act on the newest sample).
    max_pending : int
        Realtime only: when this many values wait without a complete stamp,
        they are all dropped (an input stopped; its partners would pile up).

    Attributes
    ----------
    dropped : int
        Values dropped without being released (realtime).
    """

    def __init__(self, inputs, newest_only=False, max_pending=20):
        self.inputs = tuple(inputs)
        if len(set(self.inputs)) != len(self.inputs) or not self.inputs:
            raise ValueError(f'inputs must be distinct names, got {inputs!r}')
        self.newest_only = bool(newest_only)
        self.max_pending = int(max_pending)
        self._buffers = {name: {} for name in self.inputs}
        self.dropped = 0

    def pending(self):
        """Return the number of values waiting for their partners."""
        return sum(len(b) for b in self._buffers.values())

    def put(self, name, t_ns, value):
        """Add ``value`` of input ``name`` at stamp ``t_ns``; return what is complete.

        Returns
        -------
        list of (int, tuple)
            ``(t_ns, values in input order)`` per released stamp. Lock-step:
            every stamp complete in all inputs, in order, as long as the
            oldest stamp of the first input is complete (a joint state ``k``
            only follows command ``k - 1``, so stamps complete in order).
            Realtime: at most one, the newest complete stamp.
        """
        self._buffers[name][t_ns] = value
        if self.newest_only:
            return self._newest(t_ns)
        out = []
        first = self._buffers[self.inputs[0]]
        while first:
            t = min(first)
            if any(t not in self._buffers[n] for n in self.inputs[1:]):
                break
            out.append((t, tuple(self._buffers[n].pop(t) for n in self.inputs)))
        return out

    def _newest(self, t_ns):
        # A stamp is released the moment it completes, so none waits complete:
        # the one this value may complete is its own, t_ns, the newest there is.
        bufs = [self._buffers[n] for n in self.inputs]
        for b in bufs:
            if t_ns not in b:  # (a loop, not any(): this runs twice a cycle)
                pending = self.pending()
                if pending > self.max_pending:
                    self.dropped += pending
                    for waiting in bufs:
                        waiting.clear()
                return []
        values = tuple(b.pop(t_ns) for b in bufs)
        for b in bufs:
            if b:  # (in a steady loop every buffer is empty by now)
                for old in [s for s in b if s < t_ns]:
                    del b[old]
                    self.dropped += 1
        return [(t_ns, values)]


class TickSchedule:
    """Tick ``k`` is due at ``t_0 + k * period_ns``; late ticks are caught up and counted.

    Parameters
    ----------
    period_ns : int
        Period [ns], > 0.

    Attributes
    ----------
    next_k : int
        The next tick to run.
    late_ticks : int
        Ticks that ran one period or more after their deadline (the timer
        woke too late for them: they were caught up by a later wake-up).
    """

    def __init__(self, period_ns):
        self.period_ns = int(period_ns)
        if self.period_ns <= 0:
            raise ValueError(f'period_ns must be > 0, got {period_ns}')
        self.t0_ns = None
        self.next_k = 0
        self.late_ticks = 0

    @property
    def started(self):
        """Whether :meth:`start` was called."""
        return self.t0_ns is not None

    def start(self, t0_ns):
        """Put tick 0 at ``t0_ns``."""
        self.t0_ns = int(t0_ns)

    def time_of(self, k):
        """Deadline of tick ``k`` [ns]."""
        return self.t0_ns + k * self.period_ns

    def due(self, now_ns):
        """Return the ticks due at ``now_ns`` (a ``range``; empty if none)."""
        if self.t0_ns is None:
            raise RuntimeError('TickSchedule.due before start()')
        last = (now_ns - self.t0_ns) // self.period_ns
        ticks = range(self.next_k, last + 1)
        if ticks:
            # Every due tick but the newest ran a period or more late.
            self.late_ticks += len(ticks) - 1
            self.next_k = last + 1
        return ticks

    def next_deadline(self):
        """Deadline of the next tick [ns]."""
        return self.time_of(self.next_k)


class HaltWatch:
    """The drive's reported state: following its commands, or halted since when and why.

    Attributes
    ----------
    since_ns : int or None
        When the current halt was first reported (None while following).
    reason : str
        The drive's message for the halt ('' while following).
    """

    def __init__(self):
        self.since_ns = None
        self.reason = ''

    @property
    def halted(self):
        """Whether the drive last reported a halt."""
        return self.since_ns is not None

    def update(self, following, reason, now_ns):
        """Take a status report; return how long the halt it ends lasted [ns], else None."""
        ended = None
        if not following and self.since_ns is None:
            self.since_ns = int(now_ns)
        elif following and self.since_ns is not None:
            ended = int(now_ns) - self.since_ns
            self.since_ns = None
        self.reason = '' if following else str(reason)
        return ended

    def longer_than(self, now_ns, limit_ns):
        """Whether the drive has been halted for more than ``limit_ns`` at ``now_ns``."""
        return self.since_ns is not None and now_ns - self.since_ns > limit_ns
