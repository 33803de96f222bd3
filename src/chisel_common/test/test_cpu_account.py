"""CpuAccount: CPU per callback on the thread's clock, against independent readers."""

import time

from chisel_common.cpu_account import CpuAccount, account_from_env, parse_cpu_account


def _burn(seconds):
    end = time.process_time() + seconds
    while time.process_time() < end:
        pass


def test_a_busy_callback_is_charged_its_cpu_and_a_sleeping_one_nothing():
    account = CpuAccount()
    busy = account.wrap('busy', _burn)
    sleepy = account.wrap('sleepy', time.sleep)
    account.start()
    t0 = time.process_time()
    for _ in range(5):
        busy(0.01)
    burnt = time.process_time() - t0
    for _ in range(5):
        sleepy(0.01)
    report = account.report()
    callbacks = report['callbacks']
    assert callbacks['busy']['calls'] == 5 and callbacks['sleepy']['calls'] == 5
    # The process clock, read independently around the calls (one thread here).
    assert abs(callbacks['busy']['s'] - burnt) < 0.005
    assert callbacks['sleepy']['s'] < 0.002
    assert abs(callbacks['busy']['us_per_call'] - burnt / 5 * 1e6) < 1000
    assert report['wall_s'] >= 0.05 + burnt * 0.9
    assert -0.002 < callbacks['executor thread, outside callbacks']['s'] < 0.005


def test_the_longest_call_and_the_long_calls_are_kept_per_key():
    from chisel_common.cpu_account import LONG_NS
    account = CpuAccount()
    work = account.wrap('work', _burn)
    account.start()
    t0 = time.process_time()
    work(0.02)
    longest = time.process_time() - t0
    for _ in range(20):
        work(LONG_NS * 0.2e-9)  # a fifth of the threshold: short
    work(LONG_NS * 3e-9)
    entry = account.report()['callbacks']['work']
    assert entry['calls'] == 22
    # The longest: the 20 ms call, read on the process clock around it.
    assert abs(entry['max_us'] - longest * 1e6) < 2000, entry
    assert entry['long_calls'] == 2, entry
    other = account.report()['callbacks']['other threads']
    assert other['max_us'] is None and other['long_calls'] is None


def test_loop_steps_are_kept_apart_and_the_log_line_parses():
    account = CpuAccount()
    step = account.wrap('step', lambda: _burn(0.005), step=True)
    account.start()
    step()
    text = 'noise\n[INFO] [1.0] [chisel.x]: ' + account.log_line() + '\n'
    report = parse_cpu_account(text)
    assert report['loop']['step']['calls'] == 1 and 'step' not in report['callbacks']
    assert report['loop']['step']['s'] >= 0.004
    assert parse_cpu_account('no such line') is None


def test_account_from_env(monkeypatch):
    monkeypatch.delenv('CHISEL_CPU_ACCOUNT', raising=False)
    assert account_from_env() is None
    monkeypatch.setenv('CHISEL_CPU_ACCOUNT', '0')
    assert account_from_env() is None
    monkeypatch.setenv('CHISEL_CPU_ACCOUNT', '1')
    assert isinstance(account_from_env(), CpuAccount)
