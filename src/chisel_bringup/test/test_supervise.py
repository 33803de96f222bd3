"""Stopping child processes, and signals held back while a clean-up runs (real signals)."""

import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

import pytest

from chisel_common.testing import default_sigint

from chisel_bringup.supervise import (cpu_time_s, polled, signals_deferred, sigterm_raises,
                                      stop_processes)


def test_a_signal_in_the_block_acts_after_it():
    done = []
    with pytest.raises(KeyboardInterrupt):
        with signals_deferred():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)  # the handler would have run by now
            done.append(True)
    assert done == [True]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_nested_blocks_hand_the_signal_outwards():
    done = []
    with pytest.raises(KeyboardInterrupt):
        with signals_deferred():
            with signals_deferred():
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.05)
            done.append('inner ended')
            time.sleep(0.05)
            done.append('outer ended')
    assert done == ['inner ended', 'outer ended']


def test_sigterm_raises_system_exit_143_inside_only():
    with pytest.raises(SystemExit) as info:
        with sigterm_raises():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1.0)
    assert info.value.code == 128 + signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL


def test_stop_processes_interrupts_then_kills():
    # SIGINT at its default in the polite child whatever this process inherited
    # (a shell without job control hands it ignored, and an ignored signal stays
    # ignored across exec): the test is of stop_processes, not of its caller.
    polite = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'],
                              preexec_fn=default_sigint)
    deaf = subprocess.Popen([sys.executable, '-c', 'import signal, time\n'
                             'signal.signal(signal.SIGINT, signal.SIG_IGN)\n'
                             'print("ready", flush=True)\ntime.sleep(60)'],
                            stdout=subprocess.PIPE, text=True)
    assert deaf.stdout.readline().strip() == 'ready'
    t0 = time.monotonic()
    stop_processes([polite, deaf], timeout_s=1.0)
    assert time.monotonic() - t0 < 5.0
    assert polite.returncode != 0 and polite.returncode != -signal.SIGKILL
    assert deaf.returncode == -signal.SIGKILL


def test_stop_processes_ends_where_a_signal_left_the_waitpid_lock_taken():
    # What a KeyboardInterrupt or SystemExit landing between Popen.poll's taking
    # of its waitpid lock and the try that releases it leaves (CPython's
    # Popen._internal_poll): the lock taken, by nobody. Seen once as a
    # `chisel graph --netns` that never ended after SIGTERM.
    child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'],
                             preexec_fn=default_sigint)
    assert child._waitpid_lock.acquire(False)
    done = threading.Event()

    def stop():
        stop_processes([child], timeout_s=0.3)
        done.set()
    worker = threading.Thread(target=stop, daemon=True)
    worker.start()
    try:
        # Before: SIGKILL, then a wait() without a timeout, on that lock, forever.
        worker.join(10.0)
        assert done.is_set()
        assert child.returncode is None  # nobody could reap it
        # ... but it was stopped: a zombie, or already gone.
        stat = Path(f'/proc/{child.pid}/stat')
        assert not stat.exists() or stat.read_text().rsplit(')', 1)[1].split()[0] == 'Z'
    finally:
        child._waitpid_lock.release()
        worker.join(10.0)
        child.kill()
        child.wait(10.0)
    assert child.returncode == -signal.SIGINT


class _SlowPoll:
    """A process handle whose poll() takes 50 ms, as if a signal came in the middle."""

    def __init__(self):
        self.finished = False

    def poll(self):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)  # the handler would have run by now
        self.finished = True
        return 3


def test_polled_acts_on_a_signal_once_the_poll_returned():
    handle = _SlowPoll()
    with pytest.raises(KeyboardInterrupt):
        polled(handle)
    assert handle.finished  # the poll ran to its end: its lock would be released
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    child = subprocess.Popen([sys.executable, '-c', 'raise SystemExit(4)'])
    deadline = time.monotonic() + 10.0
    while polled(child) is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert child.returncode == 4


def test_cpu_time_of_a_busy_child_and_of_none():
    busy = subprocess.Popen([sys.executable, '-c',
                             'import time\nt = time.process_time()\n'
                             'while time.process_time() - t < 0.3: pass\n'
                             'print("done", flush=True)\ntime.sleep(30)'],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert busy.stdout.readline().strip() == 'done'
        assert cpu_time_s(busy.pid) >= 0.29  # /proc counts in clock ticks (10 ms)
    finally:
        busy.kill()
        busy.wait()
    assert cpu_time_s(busy.pid) is None
