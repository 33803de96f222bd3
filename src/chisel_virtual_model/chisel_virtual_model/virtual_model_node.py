"""The ``virtual_model`` node: filter, blows, supported object, situation, models.

realtime
    Computes on each wrench sample with the latest drive state (a drive state
    older than ``stale_timeout_s`` is still used, and the cycle is counted
    stale).
lockstep
    Computes step ``k`` once wrench ``k`` and joint state ``k`` (same stamp)
    are both in.

Either way the outputs of cycle ``k`` carry the stamp of wrench sample ``k``,
and the models start at rest at the drive's first measured position, as the
in-process simulator resets them.
"""

import math

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from chisel_common import ros, topics
from chisel_common.sync import StampJoin
from chisel_common.wire import CdrError, JOINT_STATES, WrenchLayout

from .messages import output_bytes
from .parameters import VIRTUAL_MODEL_PARAMETERS, make_chiseling_model

__all__ = ['VirtualModelNode', 'main']


class VirtualModelNode(Node):
    """Runs :class:`~chisel_virtual_model.chiseling.ChiselingModel` once per cycle."""

    def __init__(self, **kwargs):
        super().__init__('virtual_model', namespace=kwargs.pop('namespace', ros.NAMESPACE),
                         **kwargs)
        self.model = None
        self.params = ros.ParameterHandler(self, VIRTUAL_MODEL_PARAMETERS, self._rebuild)
        self.mode = self.params.values['timing_mode']
        self._now_ns = ros.clock_ns(self)
        qos = ros.qos_profile(self.mode)
        sub_qos = ros.qos_profile(self.mode, subscription=True)
        self.pub_reference = self.create_publisher(JointState, topics.REFERENCE, qos)
        self.pub_feedforward = self.create_publisher(JointState, topics.FEEDFORWARD, qos)
        self.pub_tissue = self.create_publisher(JointState, topics.TISSUE, qos)
        # Every wrench sample counts (a mallet blow lasts two samples): in
        # realtime the wrench keeps a 20-sample history, the drive state only
        # the newest.
        wrench_qos = qos if self.mode == 'lockstep' else ros.realtime_qos(20)
        ros.subscribe(self, WrenchStamped, topics.WRENCH, self._on_wrench, wrench_qos, raw=True)
        ros.subscribe(self, JointState, topics.JOINT_STATES, self._on_state, sub_qos, raw=True)
        self.cycles = 0
        self.stale_cycles = 0
        self.bad_messages = 0
        self.started = False
        self._wrench_layout = WrenchLayout(topics.SENSOR_FRAME)
        # Lock-step: wrench k meets drive state k (docs/graph.md).
        self._join = StampJoin(('state', 'wrench'))
        self._latest_state = None
        self._latest_state_rx_ns = None
        ros.Diagnostics(self, self._health)

    # ---------------------------------------------------------------- parameters
    def _rebuild(self, values, changed):
        model = make_chiseling_model(values)
        old = self.model
        if old is not None:
            model.copy_state_from(old)
        self.model = model

    # ---------------------------------------------------------------- inputs
    def _on_wrench(self, data):
        try:
            t_ns, wrench = self._wrench_layout.decode(data)
        except CdrError:
            self.bad_messages += 1
            return
        force = wrench[:3]
        if self.mode == 'lockstep':
            for t, (x_d, f) in self._join.put('wrench', t_ns, force):
                self._compute(t, f, x_d)
            return
        if self._latest_state is None:
            return  # nothing to start the models from yet
        age_ns = self._now_ns() - self._latest_state_rx_ns
        if age_ns > self.params.values['stale_timeout_s'] * 1e9:
            self.stale_cycles += 1
        self._compute(t_ns, force, self._latest_state)

    def _on_state(self, data):
        try:
            t_ns, x_d = JOINT_STATES.decode(data, 'position', topics.AXES)
        except CdrError:
            self.bad_messages += 1
            return
        if not all(map(math.isfinite, x_d)):
            self.bad_messages += 1
            return
        if self.mode == 'lockstep':
            for t, (x, f) in self._join.put('state', t_ns, x_d):
                self._compute(t, f, x)
        else:
            self._latest_state = x_d
            self._latest_state_rx_ns = self._now_ns()

    def _compute(self, t_ns, force, x_d):
        model = self.model
        if not self.started:
            model.reset(x_d)
            self.started = True
        # ChiselingModel.step calls accept(): non-finite or out-of-range samples
        # are replaced by the last good one and counted (docs/design.md, Safety).
        out = model.step(force, x_d)
        reference, feedforward, tissue = output_bytes(t_ns, out)
        self.pub_reference.publish(reference)
        self.pub_feedforward.publish(feedforward)
        self.pub_tissue.publish(tissue)
        self.cycles += 1
        if out.rejected:
            self.get_logger().warning('rejected a non-finite or out-of-range wrench sample',
                                      throttle_duration_sec=1.0)

    # ---------------------------------------------------------------- health
    def _health(self):
        m = self.model
        values = {'mode': self.mode, 'cycles': self.cycles,
                  'rejected_samples': m.rejected_samples, 'stale_cycles': self.stale_cycles,
                  'bad_messages': self.bad_messages,
                  'supported_position_m': m.supported_object.position_m,
                  'split': m.supported_object.split}
        level = DiagnosticStatus.WARN if m.rejected_samples or self.stale_cycles \
            else DiagnosticStatus.OK
        return level, 'ok' if level == DiagnosticStatus.OK else 'rejected or stale', values


def main(args=None):
    """Run the ``virtual_model`` node (``ros2 run chisel_virtual_model virtual_model``)."""
    return ros.main(VirtualModelNode, args=args, name='virtual_model')


if __name__ == '__main__':
    raise SystemExit(main())
