"""The control loop of a process: periodic callbacks on absolute deadlines, idle work.

It runs on the executor's thread (:func:`chisel_common.process.run_nodes`),
together with the node clock helper the 1 kHz paths use.
"""

import os
import time

from chisel_common.cpu_account import account_from_env
from chisel_common.node_params import StartupError

__all__ = ['ControlLoop', 'LoopTimer', 'wake_early_from_env', 'clock_ns']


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

    def postpone(self, until_ns):
        """Call next at the first deadline at or after ``until_ns`` (never earlier than planned).

        A check that cannot find anything before ``until_ns`` (the
        controller's watchdog while its inputs are fresh) then costs its
        process no wake-up of its own; the deadlines stay multiples of the period.
        """
        period = self._period_ns
        if self.deadline_ns is not None and self.deadline_ns < until_ns:
            self.deadline_ns = -(-int(until_ns) // period) * period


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
    #: executor until the deadline [ns] (``CHISEL_WAKE_EARLY_US``). Default 0,
    #: no polling: polling spins the executor's thread for the whole margin,
    #: CPU time the cycle's other work and the DDS threads need on a loaded
    #: two-core machine (docs/results.md, "The realtime settings in chisel_common").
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
        #: Passes of :meth:`run_idle` so far; idle work that should take one
        #: slot a pass across its instances (the nodes' statuses) compares it
        #: with :attr:`claimed_pass`.
        self.idle_pass = 0
        #: The pass the last such work ran in (``claim_pass``).
        self.claimed_pass = -1
        #: Subscription callbacks run so far (see :meth:`ProcessContext.subscribe`).
        self.activity = 0
        #: CPU per callback (``CHISEL_CPU_ACCOUNT``, chisel_common.cpu_account), or None.
        self.cpu_account = account_from_env()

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
        if self.cpu_account is not None:
            work = self.cpu_account.wrap('idle work', work)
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

    def claim_pass(self):
        """Return whether this idle pass is still free for work taken one a pass; take it."""
        if self.claimed_pass == self.idle_pass:
            return False
        self.claimed_pass = self.idle_pass
        return True

    def run_idle(self, until_ns):
        """Run the idle work until ``until_ns``; return whether any remains."""
        self.idle_pass += 1
        more = False
        for work in self._idle:
            more = work(until_ns) or more
        return more

    def spin(self, executor, running, max_wait_s=0.1, intra_process=None):
        """Spin ``executor``, fire the timers and run idle work while ``running()``.

        ``running`` is checked before each wait (at least every ``max_wait_s``),
        not between the callbacks of a cycle. ``intra_process``: the process's
        :class:`~chisel_common.intra_process.IntraProcess` delivery, drained
        after the timers and after each executor callback.
        """
        clock = self._clock_ns
        busy = 0
        account = self.cpu_account
        if account is not None:
            # The loop's own steps, inclusive of the callbacks they run (not
            # added to the callbacks' sum): the executor's cost is theirs
            # minus the subscription callbacks'.
            executor = _AccountedExecutor(executor, account)
            running = account.wrap('loop: running()', running, step=True)
            self.fire_due = account.wrap('loop: fire_due (timers inclusive)', self.fire_due,
                                         step=True)
            account.start()
        drain = intra_process.drain if intra_process is not None else (lambda: 0)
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


class _AccountedExecutor:
    """An executor whose ``spin_once`` is timed: with and without a wait (CHISEL_CPU_ACCOUNT)."""

    def __init__(self, executor, account):
        self._zero = account.wrap('loop: spin_once(0) (callbacks inclusive)', executor.spin_once,
                                  step=True)
        self._wait = account.wrap('loop: spin_once(wait) (callbacks inclusive)',
                                  executor.spin_once, step=True)

    def spin_once(self, timeout_sec):
        """Spin once, timed under the key of a zero or a positive timeout."""
        return (self._zero if timeout_sec == 0.0 else self._wait)(timeout_sec=timeout_sec)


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


def clock_ns(node):
    """Return a callable giving the node's ROS time in integer nanoseconds.

    Without sim time the ROS clock is the system clock, and ``time.time_ns``
    reads it about ten times faster than ``node.get_clock().now()`` (the
    1 kHz paths read it several times a cycle). With sim time (lock-step) the
    clock's handle is read as ``Clock.now`` reads it, without the ``Time``
    that ``now`` builds: 0.9-1.7 against 2.5-4.0 us a call (docs/results.md,
    "Observers last, fewer clocks, 2026-12-25 morning"), a dozen calls a step.
    """
    if node.get_parameter('use_sim_time').value:
        handle = node.get_clock().handle

        def now_ns():
            with handle:
                return handle.get_now().nanoseconds
        return now_ns
    return time.time_ns
