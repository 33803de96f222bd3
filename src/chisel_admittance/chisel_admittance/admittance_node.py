"""The ``admittance`` node: conventional or 2 DOF law, phase lead, limits, watchdog.

realtime
    Computes when the reference and the feed-forward of the same stamp are both
    in, with the latest drive state. Watchdog: if the model outputs (whose
    stamp is that of the wrench sample they come from) or the drive state are
    older than ``watchdog.timeout_s``, the command is zero; a steady timer
    keeps publishing zero while the inputs stay stale (e.g. the sensor died).
lockstep
    Computes step ``k`` once reference ``k``, feed-forward ``k`` and joint
    state ``k`` are all in.

The command of cycle ``k`` carries the stamp of wrench sample ``k``. A command
is never non-finite: the core returns zero on non-finite input, and the node
checks again before publishing.
"""

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node
from sensor_msgs.msg import JointState

from chisel_common import ros, topics
from chisel_common.messages import joint_field, ns_from_stamp

from .messages import command_msg
from .parameters import ADMITTANCE_PARAMETERS, make_admittance_law

__all__ = ['AdmittanceNode', 'main']

_PROPER = topics.FEEDFORWARD_JOINTS[3:]


class AdmittanceNode(Node):
    """Runs :class:`~chisel_admittance.admittance_law.AdmittanceLaw` once per cycle."""

    def __init__(self, **kwargs):
        super().__init__('admittance', namespace=kwargs.pop('namespace', ros.NAMESPACE),
                         **kwargs)
        self.law = None
        self.params = ros.ParameterHandler(self, ADMITTANCE_PARAMETERS, self._rebuild)
        self.mode = self.params.values['timing_mode']
        qos = ros.qos_profile(self.mode)
        sub_qos = ros.qos_profile(self.mode, subscription=True)
        self.pub_command = self.create_publisher(JointState, topics.COMMAND, qos)
        self.create_subscription(JointState, topics.REFERENCE, self._on_reference, sub_qos)
        self.create_subscription(JointState, topics.FEEDFORWARD, self._on_feedforward, sub_qos)
        self.create_subscription(JointState, topics.JOINT_STATES, self._on_state, sub_qos)
        self.cycles = 0
        self.rejected_inputs = 0
        self.watchdog_trips = 0
        self.watchdog_cycles = 0
        self.bad_messages = 0
        self._reference = {}
        self._feedforward = {}
        self._state = {}
        self._latest_state = None
        self._latest_state_rx_ns = None
        self._last_input_rx_ns = None
        self._tripped = False
        self.latency = ros.LatencyStats()
        if self.mode == 'realtime':
            period = self.params.values['watchdog.timeout_s'] / 2.0
            self.create_timer(period, self._watchdog)
        ros.Diagnostics(self, self._health)

    # ---------------------------------------------------------------- parameters
    def _rebuild(self, values, changed):
        law = make_admittance_law(values)
        old = self.law
        if old is not None:
            # Keep the phase lead's lag state and the blend: a parameter change
            # must not jump the command; a law switch ramps (AdmittanceLaw.select).
            law.phase_lead.lag_state = old.phase_lead.lag_state.copy()
            law.controller = old.controller
            law.blend = old.blend
            law.select(values['controller'])
        self.law = law

    # ---------------------------------------------------------------- inputs
    def _field(self, msg, field, names):
        try:
            return joint_field(msg, field, names)
        except ValueError:
            self.bad_messages += 1
            return None

    def _on_reference(self, msg):
        x_ref = self._field(msg, 'position', topics.AXES)
        if x_ref is not None:
            self._reference[ns_from_stamp(msg.header.stamp)] = x_ref
            self._input_arrived()

    def _on_feedforward(self, msg):
        v = self._field(msg, 'velocity', topics.FEEDFORWARD_JOINTS)
        if v is not None:
            self._feedforward[ns_from_stamp(msg.header.stamp)] = (v[:3], v[3:])
            self._input_arrived()

    def _on_state(self, msg):
        x_d = self._field(msg, 'position', topics.AXES)
        if x_d is None:
            return
        if self.mode == 'lockstep':
            self._state[ns_from_stamp(msg.header.stamp)] = x_d
            self._input_arrived()
        else:
            self._latest_state = x_d
            self._latest_state_rx_ns = self.get_clock().now().nanoseconds

    def _input_arrived(self):
        if self.mode == 'lockstep':
            while self._state:
                t_ns = min(self._state)
                if t_ns not in self._reference or t_ns not in self._feedforward:
                    return
                self._compute(t_ns, self._reference.pop(t_ns), self._feedforward.pop(t_ns),
                              self._state.pop(t_ns))
            return
        # realtime: pair reference and feed-forward by stamp; drop older halves
        # (their partner was lost, or came first and has been used).
        common = set(self._reference) & set(self._feedforward)
        if not common:
            if len(self._reference) + len(self._feedforward) > 20:
                self._reference.clear()
                self._feedforward.clear()
            return
        t_ns = max(common)
        x_ref = self._reference.pop(t_ns)
        ff = self._feedforward.pop(t_ns)
        for buf in (self._reference, self._feedforward):
            for old in [t for t in buf if t < t_ns]:
                del buf[old]
        now = self.get_clock().now().nanoseconds
        self._last_input_rx_ns = now
        if self._latest_state is None:
            return
        timeout_ns = self.params.values['watchdog.timeout_s'] * 1e9
        if now - t_ns > timeout_ns or now - self._latest_state_rx_ns > timeout_ns:
            self._trip(t_ns)
            return
        self._tripped = False
        self._compute(t_ns, x_ref, ff, self._latest_state)
        self.latency.add((self.get_clock().now().nanoseconds - t_ns) * 1e-9)

    def _compute(self, t_ns, x_ref, ff, x_d):
        cmd = self.law.step(x_ref, x_d, ff[0], ff[1])
        u = cmd.velocity_m_s
        if cmd.rejected or not np.all(np.isfinite(u)):
            self.rejected_inputs += 1
            u = np.zeros_like(u)
            self.get_logger().warning('non-finite controller input: command zero',
                                      throttle_duration_sec=1.0)
        self.pub_command.publish(command_msg(t_ns, u))
        self.cycles += 1

    # ---------------------------------------------------------------- watchdog
    def _trip(self, t_ns):
        if not self._tripped:
            self.watchdog_trips += 1
            self.get_logger().warning('watchdog: stale inputs, commanding zero',
                                      throttle_duration_sec=1.0)
        self._tripped = True
        self.watchdog_cycles += 1
        self.pub_command.publish(command_msg(t_ns, np.zeros(len(topics.AXES))))

    def _watchdog(self):
        if self._last_input_rx_ns is None:
            return  # not started: the drive holds zero on its own
        now = self.get_clock().now().nanoseconds
        timeout_ns = self.params.values['watchdog.timeout_s'] * 1e9
        state_age = now - (self._latest_state_rx_ns or 0)
        if now - self._last_input_rx_ns > timeout_ns or state_age > timeout_ns:
            # No sample to stamp it with: the zero carries the controller's time.
            self._trip(now)

    # ---------------------------------------------------------------- health
    def _health(self):
        values = {'mode': self.mode, 'controller': self.law.controller,
                  'blend': self.law.blend, 'cycles': self.cycles,
                  'rejected_inputs': self.rejected_inputs,
                  'watchdog_trips': self.watchdog_trips,
                  'stale_cycles': self.watchdog_cycles, 'bad_messages': self.bad_messages}
        for key, value in self.latency.summary().items():
            values[f'latency_{key}_s'] = value
        level = DiagnosticStatus.WARN if self._tripped else DiagnosticStatus.OK
        return level, 'watchdog tripped' if self._tripped else 'ok', values


def main(args=None):
    """Run the ``admittance`` node (``ros2 run chisel_admittance admittance``)."""
    return ros.main(AdmittanceNode, args=args, name='admittance')


if __name__ == '__main__':
    raise SystemExit(main())
