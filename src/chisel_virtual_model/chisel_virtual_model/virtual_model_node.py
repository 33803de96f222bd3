"""The ``virtual_model`` node: filter, blows, supported object, situation, models.

realtime
    Computes on each wrench sample with the latest drive state (a drive state
    older than ``stale_timeout_s`` is still used, and the cycle is counted
    stale). The models re-sync to the drive's measured state (position and
    velocity; the tissue keeps its state) whenever the loop was broken for
    longer than ``resync_gap_s``: they hold on the drive while its state stays
    away (the drive died) or while it reports itself halted on
    ``/chisel/drive/status`` (its commands stopped, an intruder), and re-sync
    once more when it is back (a restarted drive may be elsewhere) and after a
    gap in the wrench (the sensor died or was restarted). The controller
    commands zero meanwhile and fades in afterwards. While a node other than
    ``wrench_source`` publishes on the wrench topic, no sample is used (they
    cannot be told apart) and the controller's watchdog stops the drive
    (docs/design.md, *Faults and restarts*).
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
from chisel_common.node_log import NodeLog
from chisel_common.params import ParamSpec
from chisel_common.sync import HaltWatch, StampJoin
from chisel_common.wire import CdrError, WrenchLayout, graph_layouts

from .messages import output_bytes
from .parameters import VIRTUAL_MODEL_PARAMETERS, make_chiseling_model

__all__ = ['VirtualModelNode', 'main']

NODE_PARAMETERS = VIRTUAL_MODEL_PARAMETERS + (
    ParamSpec('resync_gap_s', 0.05,
              'Realtime: a gap in the wrench longer than this means the sensor was gone (the'
              " controller's watchdog has stopped the drive): the models re-sync to the"
              ' drive [s].', min=0.0, min_exclusive=True, max=10.0),
    ParamSpec('wrench_source', topics.PUBLISHER_NODE[topics.WRENCH],
              'Realtime: the only node whose wrench samples the model uses; while any other'
              ' node publishes on the wrench topic no sample is used.', read_only=True),
)


class VirtualModelNode(Node):
    """Runs :class:`~chisel_virtual_model.chiseling.ChiselingModel` once per cycle."""

    def __init__(self, **kwargs):
        super().__init__('virtual_model', namespace=kwargs.pop('namespace', ros.NAMESPACE),
                         **kwargs)
        self.log = NodeLog(self.get_logger())
        self.model = None
        self.params = ros.ParameterHandler(self, NODE_PARAMETERS, self._rebuild)
        self.mode = self.params.values['timing_mode']
        self._wire = graph_layouts(self.params.values['axes'])
        # The wrench columns driving the model's axes (fx fy fz, then ty tz).
        self._columns = [topics.WRENCH_COLUMNS[a] for a in self._wire.names]
        self._now_ns = ros.clock_ns(self)
        qos = ros.qos_profile(self.mode)
        sub_qos = ros.qos_profile(self.mode, subscription=True)
        self.pub_reference = ros.publisher(self, JointState, topics.REFERENCE, qos)
        self.pub_feedforward = ros.publisher(self, JointState, topics.FEEDFORWARD, qos)
        self.pub_tissue = ros.publisher(self, JointState, topics.TISSUE, qos)
        # Every wrench sample counts (a mallet blow lasts two samples): in
        # realtime the wrench keeps a 20-sample history, the drive state only
        # the newest.
        wrench_qos = qos if self.mode == 'lockstep' else ros.realtime_qos(20)
        sub_wrench = ros.subscribe(self, WrenchStamped, topics.WRENCH, self._on_wrench,
                                   wrench_qos, raw=True, guarded=True)
        ros.subscribe(self, JointState, topics.JOINT_STATES, self._on_state, sub_qos, raw=True)
        self.cycles = 0
        self.stale_cycles = 0
        self.bad_messages = 0
        self.resyncs = 0
        self.ignored_samples = 0
        self._resync = False
        self._drive = HaltWatch()
        self._latest_state_data = None
        self._last_wrench_rx_ns = None
        if self.mode == 'realtime':
            self.guard = ros.PublisherGuard(self, sub_wrench, self.params.values['wrench_source'])
            self.create_subscription(DiagnosticStatus, topics.DRIVE_STATUS,
                                     self._on_drive_status, ros.status_qos())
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
        force = [wrench[c] for c in self._columns]
        if self.mode == 'lockstep':
            for t, (x_d, f) in self._join.put('wrench', t_ns, force):
                self._compute(t, f, x_d)
            return
        now = self._now_ns()
        p = self.params.values
        if not self.guard.check(now):
            self.ignored_samples += 1
            self._resync = True
            return
        if self._last_wrench_rx_ns is not None and \
                now - self._last_wrench_rx_ns > p['resync_gap_s'] * 1e9:
            self._resync = True  # the sensor was gone: the drive has stopped meanwhile
        self._last_wrench_rx_ns = now
        if self._latest_state is None:
            return  # nothing to start the models from yet
        state_age = now - self._latest_state_rx_ns
        if state_age > p['stale_timeout_s'] * 1e9:
            self.stale_cycles += 1
        # A break longer than resync_gap_s: the drive gone, or halted (its
        # commands stopped, an intruder): the models hold on the drive.
        gap_ns = p['resync_gap_s'] * 1e9
        drive_gone = state_age > gap_ns
        hold = drive_gone or self._drive.longer_than(now, gap_ns)
        if self.started and (self._resync or hold):
            self._resync_to_drive(at_rest=drive_gone)
        self._compute(t_ns, force, self._latest_state)

    def _resync_to_drive(self, at_rest=False):
        if at_rest:
            v_d = [0.0] * len(self._wire.names)  # the drive is gone: its velocity is void
        else:
            _, v_d = self._wire.joint_states.decode(self._latest_state_data, 'velocity')
        self.model.resync(self._latest_state, v_d)
        self.log.info('the loop was broken: models held on the drive', throttle_s=1.0)
        self._resync = False
        self.resyncs += 1

    def _on_drive_status(self, msg):
        ended = self._drive.update(msg.level == DiagnosticStatus.OK, msg.message,
                                   self._now_ns())
        if ended is not None and ended > self.params.values['resync_gap_s'] * 1e9:
            self._resync = True  # the drive resumes from where it stopped

    def _on_state(self, data):
        try:
            t_ns, x_d = self._wire.joint_states.decode(data, 'position')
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
            now = self._now_ns()
            if self._latest_state_rx_ns is not None and \
                    now - self._latest_state_rx_ns > self.params.values['resync_gap_s'] * 1e9:
                self._resync = True  # the drive was gone; restarted, it may be elsewhere
            self._latest_state = x_d
            self._latest_state_data = data
            self._latest_state_rx_ns = now

    def _compute(self, t_ns, force, x_d):
        model = self.model
        if not self.started:
            model.reset(x_d)
            self.started = True
        # ChiselingModel.step calls accept(): non-finite or out-of-range samples
        # are replaced by the last good one and counted (docs/design.md, Safety).
        out = model.step(force, x_d)
        reference, feedforward, tissue = output_bytes(t_ns, out, self._wire)
        self.pub_reference.publish(reference)
        self.pub_feedforward.publish(feedforward)
        self.pub_tissue.publish(tissue)
        self.cycles += 1
        if out.rejected:
            self.log.warning('rejected a non-finite or out-of-range wrench sample', throttle_s=1.0)

    # ---------------------------------------------------------------- health
    def _health(self):
        m = self.model
        values = {'mode': self.mode, 'cycles': self.cycles,
                  'rejected_samples': m.rejected_samples, 'stale_cycles': self.stale_cycles,
                  'bad_messages': self.bad_messages,
                  'supported_position_m': m.supported_object.position_m,
                  'split': m.supported_object.split}
        problems = []
        if self.mode == 'realtime':
            values.update(resyncs=self.resyncs, ignored_samples=self.ignored_samples,
                          intruder_detections=self.guard.detections)
            now = self._now_ns()
            timeout_ns = self.params.values['stale_timeout_s'] * 1e9
            for topic, rx in ((topics.WRENCH, self._last_wrench_rx_ns),
                              (topics.JOINT_STATES, self._latest_state_rx_ns)):
                if rx is not None and now - rx > timeout_ns:
                    problems.append(topics.quiet(topic, now - rx))
            if not self.guard.clean:
                problems.append(f"{', '.join(self.guard.foreign)} publishes on {topics.WRENCH}")
            if self._drive.halted:
                problems.append(f'drive {self._drive.reason}')
        if m.rejected_samples or self.stale_cycles:
            problems.append('rejected or stale samples')
        if problems:
            return DiagnosticStatus.WARN, '; '.join(problems), values
        return DiagnosticStatus.OK, 'ok', values


def main(args=None):
    """Run the ``virtual_model`` node (``ros2 run chisel_virtual_model virtual_model``)."""
    return ros.main(VirtualModelNode, args=args, name='virtual_model')


if __name__ == '__main__':
    raise SystemExit(main())
