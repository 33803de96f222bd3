"""chisel_common.process: realtime scheduling says what it set, or why not; teardown."""

import pytest

from chisel_common.process import realtime_scheduling


def test_realtime_scheduling_off_says_so():
    assert 'normal scheduling' in realtime_scheduling(0)


def test_realtime_scheduling_rejects_a_bad_environment(monkeypatch):
    monkeypatch.setenv('CHISEL_RT_PRIORITY', 'high')
    assert 'must be an integer' in realtime_scheduling()


# A node whose teardown outlasts TEARDOWN_DUMP_S, run in its own process: its
# close() sleeps past the (shortened) bound.
_SLOW_TEARDOWN = '''
import sys, time
import rclpy.node
from chisel_common import process

process.TEARDOWN_DUMP_S = 0.3


class SlowClose(rclpy.node.Node):
    done = True

    def __init__(self, process_context):
        super().__init__('slow_close')

    def close(self):
        time.sleep(float(sys.argv[1]))


sys.exit(process.run_nodes([SlowClose], args=[], realtime=False))
'''


def _run_slow_teardown(sleep_s):
    import os
    import subprocess
    import sys
    env = dict(os.environ)   # the suite's own DDS domain (conftest.py)
    return subprocess.run([sys.executable, '-c', _SLOW_TEARDOWN, str(sleep_s)], env=env,
                          capture_output=True, text=True, timeout=60)


def test_a_hung_teardown_leaves_every_threads_stack_in_the_log():
    # docs/design.md, "Faults and restarts": past TEARDOWN_DUMP_S the process writes
    # where it is (here: in the node's close) and goes on to exit normally.
    slow = _run_slow_teardown(1.0)
    assert slow.returncode == 0, slow.stderr
    assert 'Timeout (0:00:00.300000)!' in slow.stderr, slow.stderr
    assert 'in close' in slow.stderr
    # A teardown within the bound writes nothing of the kind.
    quick = _run_slow_teardown(0.0)
    assert quick.returncode == 0, quick.stderr
    assert 'Timeout' not in quick.stderr, quick.stderr


# A node whose destroy_node never returns (as rclpy's did once, waiting for its
# handle after the EventsExecutor's shutdown), run in its own process.
_HUNG_DESTROY = '''
import sys, threading
import rclpy.node
from chisel_common import process

process.DESTROY_LIMIT_S = 0.5


class HungDestroy(rclpy.node.Node):
    done = True
    fatal = sys.argv[1] or None

    def __init__(self, process_context):
        super().__init__('hung_destroy')

    def destroy_node(self):
        threading.Event().wait()


sys.exit(process.run_nodes([HungDestroy], args=[], realtime=False))
'''


@pytest.mark.parametrize('fatal', ['', 'hung_destroy: a reason it could not go on'])
def test_a_hung_destroy_node_ends_the_process_with_its_code_and_says_where(fatal):
    import os
    import subprocess
    import sys
    import time
    t0 = time.monotonic()
    run = subprocess.run([sys.executable, '-c', _HUNG_DESTROY, fatal], env=dict(os.environ),
                         capture_output=True, text=True, timeout=60)
    assert time.monotonic() - t0 < 30.0
    assert run.returncode == (2 if fatal else 0), run.stderr
    lines = run.stderr.rstrip().splitlines()
    assert 'in destroy_node' in run.stderr  # every thread's stack: where it hung
    done = [i for i, line in enumerate(lines) if 'did not finish destroying the nodes' in line]
    assert len(done) == 1, run.stderr
    if fatal:
        assert lines[-1] == fatal  # the reason stays the last line
