"""chisel_common.loop: deadlines, idle work and wake-up of the control loop (fake clock)."""

import pytest

from chisel_common.loop import ControlLoop
from chisel_common.node_params import StartupError


class _Executor:
    """Stands in for the EventsExecutor: spin_once advances the fake clock."""

    def __init__(self, clock):
        self.clock = clock
        self.waits = []

    def spin_once(self, timeout_sec):
        self.waits.append(timeout_sec)
        self.clock[0] += max(int(timeout_sec * 1e9), 10_000)


def test_control_loop_fires_aligned_deadlines_in_order():
    clock = [5_250_000]
    loop = ControlLoop(clock_ns=lambda: clock[0])
    calls = []
    loop.create_timer(0.001, lambda: calls.append(('sensor', clock[0])), order=1)
    loop.create_timer(0.001, lambda: calls.append(('drive', clock[0])), order=0)
    loop.spin(_Executor(clock), lambda: len(calls) < 6)
    # Deadlines are multiples of the period; the drive (order 0) first, both in
    # the same wake-up.
    names = [n for n, _ in calls]
    assert names[:4] == ['drive', 'sensor', 'drive', 'sensor']
    times = [t for _, t in calls]
    assert times[0] == times[1] and times[0] % 1_000_000 == 0
    assert times[2] - times[0] == 1_000_000


def test_control_loop_runs_idle_work_before_the_deadline_only():
    clock = [0]
    loop = ControlLoop(clock_ns=lambda: clock[0])
    loop.create_timer(0.001, lambda: None)
    budgets = []

    def work(until_ns):
        budgets.append(until_ns - clock[0])
        return False
    loop.add_idle_work(work)
    loop.spin(_Executor(clock), lambda: clock[0] < 5_000_000)
    assert budgets and all(b <= 1_000_000 - ControlLoop.IDLE_MARGIN_NS for b in budgets)


def test_control_loop_sleeps_until_just_before_the_deadline():
    clock = [100_000]
    loop = ControlLoop(clock_ns=lambda: clock[0], wake_early_ns=150_000)
    fired = []
    loop.create_timer(0.001, lambda: fired.append(clock[0]))
    executor = _Executor(clock)
    loop.spin(executor, lambda: len(fired) < 3)
    sleeps = [w for w in executor.waits if w > 0.0]
    # Each sleep ends 150 us before a deadline; the rest is polling.
    assert sleeps and max(sleeps) <= (1_000_000 - 150_000) * 1e-9
    assert all(t % 1_000_000 < 20_000 for t in fired)  # fired within a poll of it


def test_wake_early_comes_from_the_environment(monkeypatch):
    monkeypatch.delenv('CHISEL_WAKE_EARLY_US', raising=False)
    assert ControlLoop().wake_early_ns == ControlLoop.WAKE_EARLY_NS == 0
    monkeypatch.setenv('CHISEL_WAKE_EARLY_US', '150')
    assert ControlLoop().wake_early_ns == 150_000
    for bad in ('-1', 'soon', '5000'):
        monkeypatch.setenv('CHISEL_WAKE_EARLY_US', bad)
        with pytest.raises(StartupError, match='CHISEL_WAKE_EARLY_US'):
            ControlLoop()


def test_loop_timer_period_can_change():
    loop = ControlLoop(clock_ns=lambda: 0)
    timer = loop.create_timer(0.0025, lambda: None)
    timer.timer_period_ns = 1_000_000
    assert timer.timer_period_ns == 1_000_000 and timer.deadline_ns is None


def test_a_postponed_timer_skips_its_deadlines_until_then_and_stays_aligned():
    clock = [0]
    loop = ControlLoop(clock_ns=lambda: clock[0])
    fired = []
    timer = loop.create_timer(0.001, lambda: fired.append(clock[0]))
    loop.fire_due(clock[0])  # the first deadline is set: 1 ms
    timer.postpone(3_500_000)
    assert timer.deadline_ns == 4_000_000  # the first multiple of 1 ms at or after 3.5 ms
    timer.postpone(2_000_000)
    assert timer.deadline_ns == 4_000_000  # never earlier than planned
    for t in range(0, 6_000_001, 250_000):
        clock[0] = t
        loop.fire_due(t)
    assert fired == [4_000_000, 5_000_000, 6_000_000]
