"""The ``drive_sim`` node: the servo drives (paper Eq 8), the plant of the loop.

realtime
    A wall timer at the control rate. Each tick publishes the measured state
    (stamped with the drive's own sample time), then applies the latest command
    over the next period; a command older than ``command_timeout_s`` is
    replaced by zero, so the drive decelerates on its own when commands stop.
lockstep
    The drive owns the clock. After the start barrier (every endpoint of the
    graph discovered, then a settle delay) it publishes ``/clock`` and the
    joint states of step ``k`` at ``t_k = k dt`` (``/clock`` at every
    ``clock_every_steps``-th step only, if so set), waits for the command stamped
    ``t_k``, steps, and goes on with ``k + 1``. After ``max_steps`` steps it
    stays idle (still answering parameter and diagnostics requests) until it is
    stopped: exiting would destroy its writers while the recorder may still be
    reading their last samples.
"""

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from chisel_common import ros, topics
from chisel_common.messages import joint_field, ns_from_stamp, stamp_from_ns
from chisel_common.params import ParamSpec

from .messages import joint_states_msg
from .parameters import DRIVE_PARAMETERS, make_drive

__all__ = ['DriveSimNode', 'main']

NODE_PARAMETERS = DRIVE_PARAMETERS + (
    ParamSpec('start_barrier', 'graph',
              "Lockstep mode: endpoints to wait for before step 0: 'graph' (the four"
              " nodes), 'graph+recorder', 'none', or 'topic=pubs/subs,...'.", read_only=True),
    ParamSpec('settle_s', 0.5, 'Lockstep mode: wait after the barrier is met [s].',
              min=0.0, max=60.0, read_only=True),
    ParamSpec('clock_every_steps', 1,
              'Lockstep mode: publish /clock at every n-th step. Each /clock message wakes'
              ' every sim-time node; n > 1 trades sim-clock resolution for speed. The'
              " sensor's lookahead_samples must be >= n - 1.", min=1, max=1000,
              read_only=True),
)


class DriveSimNode(Node):
    """Servo drives per axis, stepping on a timer (realtime) or on commands (lockstep)."""

    def __init__(self, **kwargs):
        super().__init__('drive_sim', namespace=kwargs.pop('namespace', ros.NAMESPACE),
                         **kwargs)
        self.drive = None
        self.params = ros.ParameterHandler(self, NODE_PARAMETERS, self._rebuild)
        p = self.params.values
        self.mode = p['timing_mode']
        self.dt_ns = int(round(p['control_period_s'] * 1e9))
        self.max_steps = p['max_steps']
        qos = ros.qos_profile(self.mode)
        sub_qos = ros.qos_profile(self.mode, subscription=True)
        self.pub_state = self.create_publisher(JointState, topics.JOINT_STATES, qos)
        self.sub_cmd = self.create_subscription(JointState, topics.COMMAND, self._on_command,
                                                sub_qos)
        self.k = 0
        self.steps = 0
        self.rejected_commands = 0
        self.timeouts = 0
        self.missed_ticks = 0
        self.arrival = ros.LatencyStats()
        self.applied = ros.LatencyStats()
        self._command = np.zeros(self.drive.num_axes)
        self._command_stamp = None
        self._command_rx_ns = None
        self._command_applied = True
        self._pending = {}
        self.finished = False
        if self.mode == 'lockstep':
            try:
                ends = ros.parse_endpoints(p['start_barrier'])
            except ValueError as exc:
                raise ros.StartupError(f'drive_sim: {exc}') from None
            self.pub_clock = self.create_publisher(Clock, topics.CLOCK, qos)
            self.barrier = ros.GraphBarrier(self, ends, p['settle_s'])
            self.started = False
            self._wait_timer = self.create_timer(0.02, self._try_start, clock=_steady())
        else:
            self._t0_ns = None
            self._timer = self.create_timer(p['control_period_s'], self._tick)
        ros.Diagnostics(self, self._health)

    # ---------------------------------------------------------------- parameters
    def _rebuild(self, values, changed):
        drive = make_drive(values)
        if self.drive is not None:
            # Keep the carriage where it is: only the dynamics change.
            drive.position = self.drive.position.copy()
            drive.velocity = self.drive.velocity.copy()
        self.drive = drive

    # ---------------------------------------------------------------- commands
    def _on_command(self, msg):
        t_ns = ns_from_stamp(msg.header.stamp)
        try:
            u = joint_field(msg, 'velocity', topics.AXES)
        except ValueError:
            u = np.full(self.drive.num_axes, np.nan)
        if not np.all(np.isfinite(u)):
            # The core zeroes non-finite entries as well; count it here.
            self.rejected_commands += 1
        if self.mode == 'lockstep':
            self._pending[t_ns] = u
            self._advance_lockstep()
            return
        now = self.get_clock().now().nanoseconds
        self.arrival.add((now - t_ns) * 1e-9)
        self._command, self._command_stamp, self._command_rx_ns = u, t_ns, now
        self._command_applied = False

    # ---------------------------------------------------------------- realtime
    def _tick(self):
        now = self.get_clock().now().nanoseconds
        if self._t0_ns is None:
            self._t0_ns = now
        # Catch up on ticks the timer missed, so the plant keeps real time.
        due = (now - self._t0_ns) // self.dt_ns + 1
        n = max(1, due - self.k)
        self.missed_ticks += n - 1
        for _ in range(n):
            t_ns = self._t0_ns + self.k * self.dt_ns
            self.pub_state.publish(
                joint_states_msg(t_ns, self.drive.position, self.drive.velocity))
            timeout_ns = self.params.values['command_timeout_s'] * 1e9
            if self._command_rx_ns is None or now - self._command_rx_ns > timeout_ns:
                u = np.zeros(self.drive.num_axes)
                if self._command_rx_ns is not None:
                    self.timeouts += 1
            else:
                u = self._command
                if not self._command_applied:
                    self.applied.add((now - self._command_stamp) * 1e-9)
                    self._command_applied = True
            self.drive.step(u)
            self.k += 1
            self.steps += 1

    # ---------------------------------------------------------------- lockstep
    def _try_start(self):
        if self.started:
            return
        if not self.barrier.ready():
            return
        self.started = True
        self._wait_timer.cancel()
        self.get_logger().info('lockstep: graph matched, starting the clock')
        self._publish_step()

    def _publish_step(self):
        t_ns = self.k * self.dt_ns
        if self.k % self.params.values['clock_every_steps'] == 0:
            self.pub_clock.publish(Clock(clock=stamp_from_ns(t_ns)))
        self.pub_state.publish(joint_states_msg(t_ns, self.drive.position, self.drive.velocity))

    def _advance_lockstep(self):
        while not self.finished and self.started:
            t_ns = self.k * self.dt_ns
            u = self._pending.pop(t_ns, None)
            if u is None:
                return
            self.drive.step(u)
            self.k += 1
            self.steps += 1
            if self.max_steps and self.k >= self.max_steps:
                self.finished = True
                self.get_logger().info(f'lockstep: {self.k} steps done, idle')
                return
            self._publish_step()

    # ---------------------------------------------------------------- health
    def _health(self):
        values = {'mode': self.mode, 'steps': self.steps, 'rejected_commands':
                  self.rejected_commands, 'command_timeouts': self.timeouts,
                  'missed_ticks': self.missed_ticks}
        for label, stats in (('arrival_latency', self.arrival),
                             ('applied_latency', self.applied)):
            for key, value in stats.summary().items():
                values[f'{label}_{key}_s'] = value
            values[f'{label}_count'] = stats.count
        level = DiagnosticStatus.OK
        message = 'ok'
        if self.mode == 'lockstep' and not self.started:
            level, message = DiagnosticStatus.WARN, 'waiting for the graph'
        elif self.timeouts:
            level, message = DiagnosticStatus.WARN, 'command timeouts'
        return level, message, values


def _steady():
    from rclpy.clock import Clock as RosClock, ClockType
    return RosClock(clock_type=ClockType.STEADY_TIME)


def main(args=None):
    """Run the ``drive_sim`` node (``ros2 run chisel_drive_sim drive_sim``)."""
    return ros.main(DriveSimNode, args=args, name='drive_sim')


if __name__ == '__main__':
    raise SystemExit(main())
