"""Supervising child processes: stopping them, and signals that must not cut a clean-up short.

ROS-free. The graph's processes run in sessions of their own (a Ctrl-C in the
terminal reaches only the supervisor), so the supervisor has to stop them on
every way out: :func:`sigterm_raises` turns SIGTERM into ``SystemExit`` (the
default action would end the process without running a ``finally``), and
:func:`signals_deferred` holds SIGINT and SIGTERM back while a process is
being started and recorded, or while everything is being stopped: a second
Ctrl-C there would otherwise leave the rest running (and, on two hosts, in a
namespace nobody can name any more).
"""

import contextlib
import os
from pathlib import Path
import signal
import subprocess
import threading
import time

__all__ = ['signals_deferred', 'sigterm_raises', 'polled', 'stop_processes', 'cpu_time_s']

_DEFERRED = (signal.SIGINT, signal.SIGTERM)


def _raise_exit(signum, frame):
    raise SystemExit(128 + signum)


def _main_thread():
    # Python runs signal handlers in the main thread, and only there can they be set.
    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def sigterm_raises():
    """Inside the block SIGTERM raises ``SystemExit(143)`` if it had the default action."""
    if not _main_thread() or signal.getsignal(signal.SIGTERM) not in (signal.SIG_DFL, None):
        yield
        return
    signal.signal(signal.SIGTERM, _raise_exit)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


@contextlib.contextmanager
def signals_deferred():
    """Hold SIGINT and SIGTERM until the block is done, then act on the first one.

    The block runs to its end; a signal that came meanwhile then takes the
    effect its handler had before (``KeyboardInterrupt``, ``SystemExit``, the
    default action).
    """
    if not _main_thread():
        yield
        return
    pending = []
    old = {}
    for signum in _DEFERRED:
        old[signum] = signal.signal(signum, lambda n, frame: pending.append(n))
    try:
        yield
    finally:
        for signum, handler in old.items():
            signal.signal(signum, handler)
        if pending:
            handler = old[pending[0]]
            if callable(handler):
                handler(pending[0], None)
            elif handler in (signal.SIG_DFL, None):
                signal.raise_signal(pending[0])


def polled(proc):
    """Return ``proc.poll()`` with SIGINT and SIGTERM held until it returned.

    A signal whose handler raises (Ctrl-C's ``KeyboardInterrupt``,
    :func:`sigterm_raises`' ``SystemExit``) can land inside ``Popen.poll``
    between its taking the ``Popen``'s waitpid lock and the ``try`` that
    releases it (CPython's ``Popen._internal_poll``): the lock stays taken, and
    every later ``wait()`` of that process spins (with a timeout) or blocks
    (without). A supervising loop polls through this function, so its signals
    act between polls.
    """
    with signals_deferred():
        return proc.poll()


def stop_processes(procs, timeout_s=5.0):
    """SIGINT each running process, wait up to ``timeout_s`` in all, then SIGKILL.

    Runs to its end whatever signals come meanwhile (:func:`signals_deferred`),
    and ends even where a process cannot be reaped: after SIGKILL it waits
    ``timeout_s`` more and goes on (the process is then left with
    ``returncode`` None; see :func:`polled` for how that can happen).
    """
    with signals_deferred():
        for proc in procs:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + timeout_s
        for proc in procs:
            try:
                proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                with contextlib.suppress(subprocess.TimeoutExpired):
                    proc.wait(timeout_s)


def cpu_time_s(pid):
    """User + system CPU time of a process [s] from /proc/<pid>/stat (None if gone)."""
    try:
        text = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return None
    # Fields after the parenthesised command name; utime and stime are 14 and 15.
    fields = text.rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
