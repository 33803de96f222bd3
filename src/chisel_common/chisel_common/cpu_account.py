"""Where a process's CPU goes, per callback: :class:`CpuAccount` (``CHISEL_CPU_ACCOUNT=1``).

With the environment variable set, :func:`chisel_common.process.run_nodes`
gives its control loop an account: every subscription callback and loop timer
made through the process context (:class:`~chisel_common.context.ProcessContext`)
and every idle work is timed on the executor thread's CPU clock
(``time.thread_time_ns``, about 1 us a call here); at shutdown the process
logs one ``cpu account: {json}`` line. Besides the callbacks the line carries
what the executor's thread spent outside them (rclpy's wait, take and
dispatch, the loop itself) and what the process's other threads spent (the
DDS receive and event threads), over the same span: from the first spin to
shutdown. Each key also carries its longest call and how many calls took
:data:`LONG_NS` or more of CPU: at 2 kHz a period is 500 us, and one long call
is a missed tick however small the key's sum. docs/results.md, "Where the
processes shape spends its CPU".
Off (the default) nothing is wrapped and nothing is timed.
"""

import json
import os
import time

__all__ = ['CpuAccount', 'account_from_env', 'parse_cpu_account']

_PREFIX = 'cpu account: '
#: A call of this much CPU time or more [ns] is counted as long (a fifth of the 2 kHz period).
LONG_NS = 100_000


class CpuAccount:
    """CPU time of the executor's thread per callback (``key``), and of the rest."""

    def __init__(self):
        self._ns, self._calls = {}, {}
        self._step_ns, self._step_calls = {}, {}
        #: Per key (callbacks and steps): the longest call [ns], the calls >= LONG_NS.
        self._max, self._long = {}, {}
        self._start = None

    def wrap(self, key, callback, step=False):
        """Return ``callback`` timed under ``key`` (keys made twice add up).

        ``step``: a step of the control loop that runs callbacks itself
        (timed inclusive of them, and not counted as a callback).
        """
        clock = time.thread_time_ns
        ns, calls = (self._step_ns, self._step_calls) if step else (self._ns, self._calls)
        longest, long_calls = self._max, self._long
        for table in (ns, calls, longest, long_calls):
            table.setdefault(key, 0)

        def timed(*args, **kwargs):
            t0 = clock()
            try:
                return callback(*args, **kwargs)
            finally:
                took = clock() - t0
                ns[key] += took
                calls[key] += 1
                if took > longest[key]:
                    longest[key] = took
                if took >= LONG_NS:
                    long_calls[key] += 1
        return timed

    def start(self):
        """Mark the start of the span (the first spin)."""
        self._start = (time.thread_time_ns(), time.process_time_ns(), time.monotonic_ns())

    def report(self):
        """Return ``{'wall_s', 'process_s', 'callbacks': {...}, 'loop': {...}}``.

        Each maps key -> ``{'s', 'calls', 'us_per_call', 'max_us', 'long_calls'}``
        (``long_calls``: calls of :data:`LONG_NS` or more). ``callbacks`` also
        holds ``executor thread, outside callbacks`` and ``other threads``
        (both with 0 calls); ``loop`` the loop's steps, inclusive of the
        callbacks they ran; all of it over the span since :meth:`start`.
        """
        thread, proc, wall = time.thread_time_ns(), time.process_time_ns(), time.monotonic_ns()
        t0, p0, w0 = self._start or (thread, proc, wall)
        out = self._table(self._ns, self._calls)
        loop = self._table(self._step_ns, self._step_calls)
        inside = sum(self._ns.values())
        out['executor thread, outside callbacks'] = _untimed(thread - t0 - inside)
        out['other threads'] = _untimed((proc - p0) - (thread - t0))
        return {'wall_s': round((wall - w0) * 1e-9, 3), 'process_s': round((proc - p0) * 1e-9, 4),
                'callbacks': out, 'loop': loop}

    def log_line(self):
        """Return the one log line of :meth:`report`."""
        return _PREFIX + json.dumps(self.report())

    def _table(self, ns_by_key, calls_by_key):
        out = {}
        for key, ns in sorted(ns_by_key.items(), key=lambda kv: -kv[1]):
            calls = calls_by_key[key]
            out[key] = {'s': round(ns * 1e-9, 4), 'calls': calls,
                        'us_per_call': round(ns * 1e-3 / calls, 2) if calls else None,
                        'max_us': round(self._max[key] * 1e-3, 1),
                        'long_calls': self._long[key]}
        return out


def _untimed(ns):
    """Return the report entry of ``ns`` of CPU time for which no call was timed."""
    return {'s': round(ns * 1e-9, 4), 'calls': 0, 'us_per_call': None, 'max_us': None,
            'long_calls': None}


def account_from_env():
    """Return a :class:`CpuAccount` if ``CHISEL_CPU_ACCOUNT`` is set (not ``0``), else None."""
    return CpuAccount() if os.environ.get('CHISEL_CPU_ACCOUNT', '0') not in ('', '0') else None


def parse_cpu_account(log_text):
    """Return the report of the last ``cpu account: {json}`` line of a log (None: none)."""
    found = None
    for line in log_text.splitlines():
        at = line.find(_PREFIX)
        if at >= 0:
            try:
                found = json.loads(line[at + len(_PREFIX):])
            except ValueError:
                continue
    return found
