"""Shared fixtures of the workspace tests: isolated DDS, node processes, a test node.

Every test run gets its own ``ROS_DOMAIN_ID`` (one of 100-199 that no other claiming
test session on this machine holds, ``chisel_common.testing.claim_dds_domain``) and
keeps discovery on this machine; every process a test starts is stopped (SIGINT,
then SIGKILL) in the fixture's teardown. ``make test`` runs the tests two at a time
(pytest-xdist: each worker is a session of its own, with its own domain), then the
tests marked ``serial`` one at a time.
"""

from pathlib import Path
import signal
import subprocess
import time

import pytest
import yaml

from chisel_common import testing
from chisel_common.testing import claim_dds_domain

WORKSPACE = Path(__file__).resolve().parents[1]
CONFIG = WORKSPACE / 'config' / 'chisel.yaml'
SCENARIO = WORKSPACE / 'config' / 'scenarios' / 'default.yaml'

EXECUTABLES = {
    'force_sensor': ('chisel_force_sensor', 'force_sensor'),
    'virtual_model': ('chisel_virtual_model', 'virtual_model'),
    'admittance': ('chisel_admittance', 'admittance'),
    'drive_sim': ('chisel_drive_sim', 'drive_sim'),
    'recorder': ('chisel_bag', 'recorder'),
    'container': ('chisel_bringup', 'container'),
}


def pytest_configure(config):
    config.addinivalue_line(
        'markers', 'serial: the test judges timing that a test beside it (another worker)'
        ' would disturb: a realtime graph by what the test process itself receives, a'
        ' process at normal priority (chisel play), or a one-process-per-node graph\'s'
        ' delivery, which another realtime graph at the same priority would share the'
        ' cores with; make test runs them after the others, one at a time')


@pytest.fixture(scope='session', autouse=True)
def sigint_interrupts():
    """Give SIGINT Python's default handler for the run, so the processes started get the default.

    Started in the background by a shell without job control (``nohup make
    test &`` in a script), the run inherits SIGINT ignored, and so would every
    node and ``chisel`` process a test starts and stops with SIGINT.
    """
    with testing.sigint_interrupts():
        yield


@pytest.fixture(scope='session', autouse=True)
def ros_domain():
    """One DDS domain for this test run that no other claiming session holds, localhost only."""
    return claim_dds_domain()


def stop_process(proc, timeout_s=5.0):
    """SIGINT, wait, then SIGKILL; return the exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


class Processes:
    """Starts node executables (resolved as ``ros2 run`` does) and stops them all."""

    def __init__(self, tmp_path):
        self.tmp_path = tmp_path
        self.procs = {}
        self.logs = {}

    def start(self, node, *ros_args, overrides=None, params_file=True):
        """Start ``node`` with ``--ros-args [--params-file CONFIG] [OVERRIDES] ros_args``."""
        from chisel_bringup.graph import executable
        package, exe = EXECUTABLES[node]
        args = [executable(package, exe), '--ros-args']
        if params_file:
            args += ['--params-file', str(CONFIG)]
        if overrides:
            path = self.tmp_path / f'{node}_overrides.yaml'
            path.write_text(yaml.safe_dump(
                {f'/chisel/{node}': {'ros__parameters': overrides}}))
            args += ['--params-file', str(path)]
        args += list(ros_args)
        log = self.tmp_path / f'{node}.log'
        self.logs[node] = log
        # stderr (where rclpy logs) goes to a file too: a pipe nobody reads
        # would block a node that logs more than the pipe holds.
        with open(log, 'w') as out, open(self._stderr_path(node), 'w') as err:
            self.procs[node] = subprocess.Popen(args, cwd=WORKSPACE, stdout=out, stderr=err)
        return self.procs[node]

    def _stderr_path(self, node):
        return self.tmp_path / f'{node}.stderr'

    def stderr(self, node):
        """What ``node`` wrote to stderr so far."""
        return self._stderr_path(node).read_text()

    def stop_all(self):
        for proc in self.procs.values():
            stop_process(proc)


@pytest.fixture
def processes(tmp_path):
    """Node processes of one test, stopped in teardown."""
    procs = Processes(tmp_path)
    try:
        yield procs
    finally:
        procs.stop_all()


@pytest.fixture
def test_node():
    """An rclpy node in the test process (own context), destroyed in teardown."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('graph_test', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    node.executor_ = executor
    try:
        yield node
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def spin_until(node, condition, timeout_s):
    """Spin ``node`` until ``condition()`` is true; return whether it became true."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        node.executor_.spin_once(timeout_sec=0.01)
        if condition():
            return True
    return condition()
