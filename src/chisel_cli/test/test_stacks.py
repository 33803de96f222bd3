"""``kill -USR1`` on a running ``chisel``: every thread's stack on stderr, and the run goes on."""

import signal
import subprocess
import sys
import time

from chisel_cli.cli import stacks_on_sigusr1
from chisel_common.testing import default_sigint, free_udp_port


def _wait_for(path, text, proc, timeout_s):
    deadline = time.monotonic() + timeout_s
    while text not in path.read_text():
        assert proc.poll() is None, (proc.returncode, path.read_text())
        assert time.monotonic() < deadline, path.read_text()
        time.sleep(0.05)


def test_sigusr1_writes_the_stacks_and_the_command_goes_on(tmp_path):
    out, err = tmp_path / 'out.log', tmp_path / 'err.log'
    # netft-sim runs until interrupted and needs no ROS: a long-running chisel.
    # SIGINT at its default in the child whatever this run inherited (a shell
    # without job control hands it ignored, and an ignored signal stays ignored
    # across exec): the test is of the stack dump, not of its caller.
    with open(out, 'w') as o, open(err, 'w') as e:
        proc = subprocess.Popen([sys.executable, '-m', 'chisel_cli.cli', 'netft-sim', '--port',
                                 str(free_udp_port()), '--duration', '60'], stdout=o, stderr=e,
                                preexec_fn=default_sigint)
    try:
        _wait_for(out, 'RDT on', proc, 30.0)
        proc.send_signal(signal.SIGUSR1)
        _wait_for(err, 'most recent call first', proc, 10.0)
        # The main thread's stack names where it waits: the simulator's serve loop.
        assert 'netft_sim.py' in err.read_text(), err.read_text()
        time.sleep(0.3)
        assert proc.poll() is None  # a dump, not the end
        proc.send_signal(signal.SIGINT)
        assert proc.wait(10.0) == 0, err.read_text()
        assert 'records sent' in out.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_no_real_stderr_leaves_sigusr1_alone(monkeypatch):
    monkeypatch.setattr(sys, '__stderr__', None)
    assert stacks_on_sigusr1() is False
