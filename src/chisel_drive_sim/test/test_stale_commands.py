"""The realtime drive refuses commands older than its watchdog: a real process, real DDS.

The ``drive_sim`` executable runs in realtime; this test's node is its
``command_source``. It commands x at 0.1 m/s with fresh stamps, then lets the
stamps fall behind the clock (as the last commands of a node killed a moment
ago arrive), then sends fresh ones again. The drive must not follow the old
ones: from the refusal on its joint states decay as Eq 8 with zero input,
``v(t2) = v(t1) exp(-(t2 - t1) / T_m)`` with ``T_m`` from config/chisel.yaml; it
counts them in ``/diagnostics``, says why on ``/chisel/drive/status``, and
follows the fresh ones again.
"""

import os
import subprocess
import threading
import time

from ament_index_python.packages import get_package_prefix
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
import yaml

from chisel_common import topics
from chisel_common.qos import realtime_qos, status_qos
from chisel_common.wire import graph_layouts

WORKSPACE = os.path.abspath(os.path.join(os.path.dirname(__file__), '..', '..', '..'))
CONFIG = os.path.join(WORKSPACE, 'config', 'chisel.yaml')
#: The watchdog (and so the largest command age) of this test [s]: longer than
#: the default 3 ms, so that this Python publisher's own gaps on a loaded
#: machine do not trip the watchdog while it sends fresh commands.
TIMEOUT_S = 0.02
SPEED_M_S = 0.1


@pytest.fixture
def drive(tmp_path):
    """A realtime drive_sim process whose command source is this test's node."""
    overrides = tmp_path / 'overrides.yaml'
    overrides.write_text(yaml.safe_dump({'/chisel/drive_sim': {'ros__parameters': {
        'timing_mode': 'realtime', 'axes': 3, 'command_source': '/stale_test',
        'command_timeout_s': TIMEOUT_S}}}))
    # The drive and this process share the suite's own DDS domain (conftest.py).
    env = dict(os.environ)
    exe = os.path.join(get_package_prefix('chisel_drive_sim'), 'lib', 'chisel_drive_sim',
                       'drive_sim')
    log = open(tmp_path / 'drive_sim.log', 'w')
    proc = subprocess.Popen([exe, '--ros-args', '--params-file', CONFIG, '--params-file',
                             str(overrides)], stdout=log, stderr=subprocess.STDOUT, env=env)
    try:
        yield proc, tmp_path / 'drive_sim.log'
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.close()


class Commander:
    """The test's node: publishes commands, keeps joint states, status, diagnostics."""

    def __init__(self):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('stale_test', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.states, self.status, self.values = [], [], {}
        self._layout = graph_layouts(3).joint_states
        self.pub = self.node.create_publisher(JointState, topics.COMMAND, realtime_qos())
        self.node.create_subscription(JointState, topics.JOINT_STATES, self._on_state,
                                      realtime_qos(1000), raw=True)
        self.node.create_subscription(DiagnosticStatus, topics.DRIVE_STATUS,
                                      lambda m: self.status.append(m.message), status_qos())
        self.node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_diag, 50)
        # Received on a thread of their own: the publishing loop never waits for them.
        self._spinner = threading.Thread(target=self._spin_forever, daemon=True)
        self._spinner.start()

    def _spin_forever(self):
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.01)
            except Exception:  # noqa: BLE001 - the context shut down meanwhile
                return

    def _on_state(self, data):
        t, v = self._layout.decode(data, 'velocity', topics.AXES)
        self.states.append((t, np.array(v)))

    def _on_diag(self, msg):
        for s in msg.status:
            if s.hardware_id == '/chisel/drive_sim':
                self.values = {kv.key: kv.value for kv in s.values}

    def close(self):
        rclpy.try_shutdown(context=self.context)
        self._spinner.join(5.0)
        self.executor.shutdown()
        self.node.destroy_node()

    def spin(self, seconds, until=None):
        """Wait up to ``seconds`` for ``until()`` (or just wait)."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            time.sleep(0.005)
            if until is not None and until():
                return True
        return until is not None and until()

    def command(self, seconds, speed, stamp_of):
        """Publish ``speed`` on x every millisecond or so for ``seconds``; return the last stamp.

        Each command is stamped ``stamp_of(now)`` (integer ns).
        """
        end = time.time_ns() + int(seconds * 1e9)
        msg = JointState(name=list(topics.AXES), velocity=[speed, 0.0, 0.0])
        while (now := time.time_ns()) < end:
            t = stamp_of(now)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
            self.pub.publish(msg)
            time.sleep(0.0008)
        return t

    def speed_after(self, t_ns):
        return [abs(v[0]) for t, v in list(self.states) if t > t_ns]


def test_realtime_drive_refuses_old_commands_and_follows_fresh_ones(drive):
    proc, log = drive
    t_m = yaml.safe_load(open(CONFIG))['/chisel/drive_sim']['ros__parameters'][
        'time_constant_s'][0]
    cmd = Commander()
    try:
        assert cmd.spin(30.0, lambda: len(cmd.states) > 50 and cmd.node.count_subscribers(
            topics.COMMAND) > 0), f'no drive: {log.read_text()}'
        cmd.spin(0.5)  # the drive's guard learns who publishes
        # Fresh: the drive follows. (Once the commands stop, its watchdog may
        # already have said 'no command' by the time this reads the status.)
        seen = len(cmd.status)
        last = cmd.command(0.4, SPEED_M_S, lambda now: now)
        assert max(cmd.speed_after(last - 100_000_000)) > 0.9 * SPEED_M_S, \
            (cmd.status, cmd.values)
        fresh = cmd.status[seen:] or cmd.status[-1:]
        assert 'following /stale_test' in fresh, cmd.status
        assert not any(m.startswith('halted: command ') for m in fresh), cmd.status
        # Falling behind: each stamp advances a tenth of the clock's step, so the
        # age grows by 0.9 ms a millisecond and passes TIMEOUT_S after ~22 ms;
        # they arrive every millisecond, so the watchdog never trips. They ask
        # for three times the speed.
        t_lag = time.time_ns()
        cmd.command(0.5, 3 * SPEED_M_S, lambda now: last + (now - t_lag) // 10)
        # Every command published older than the limit is refused (its arrival
        # is later still): from then on, plus delivery, the input is zero.
        t_refused = t_lag + int(TIMEOUT_S / 0.9 * 1e9) + 10_000_000
        t_fresh = time.time_ns()
        cmd.spin(0.05)
        decay = [(t, v[0]) for t, v in cmd.states if t_refused <= t <= t_fresh]
        assert len(decay) > 300
        (t1, v1), (t2, v2) = decay[0], decay[-1]
        for (ta, va), (tb, vb) in zip(decay, decay[1:]):
            np.testing.assert_allclose(vb, va * np.exp(-(tb - ta) * 1e-9 / t_m),
                                       rtol=1e-6, atol=1e-12)
        assert abs(v2) < 1e-4 and max(abs(v) for _, v in decay) <= abs(v1)
        assert any(m.startswith('halted: command ') and m.endswith(' ms old')
                   for m in cmd.status), cmd.status
        assert cmd.spin(2.0, lambda: float(cmd.values.get('stale_commands', 0)) > 300), \
            cmd.values
        stale = int(cmd.values['stale_commands'])
        # Fresh again: followed at once.
        cmd.command(0.4, SPEED_M_S, lambda now: now)
        cmd.spin(0.05)
        assert max(cmd.speed_after(t_fresh + 200_000_000)) > 0.9 * SPEED_M_S
        last_refusal = max(i for i, m in enumerate(cmd.status) if m.endswith(' ms old'))
        assert 'following /stale_test' in cmd.status[last_refusal:], cmd.status
        print(f'\n{stale} stale commands refused; x decayed from {v1 * 1e3:.1f} mm/s to'
              f' {v2 * 1e3:.2g} mm/s over {(t2 - t1) * 1e-6:.0f} ms')
    finally:
        cmd.close()
    assert proc.poll() is None, log.read_text()
