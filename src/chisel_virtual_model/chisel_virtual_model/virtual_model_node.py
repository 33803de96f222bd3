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
from sensor_msgs.msg import JointState

from chisel_common import process, topics
from chisel_common.context import GraphNode
from chisel_common.diagnostics import Diagnostics
from chisel_common.guards import PublisherGuard
from chisel_common.loop import clock_ns
from chisel_common.node_params import ParameterHandler
from chisel_common.params import ParamSpec
from chisel_common.qos import qos_profile, realtime_qos, status_qos
from chisel_common.sync import HaltWatch, StampJoin
from chisel_common.wire import CdrError, WrenchLayout, graph_layouts

from .messages import output_bytes
from .model_kernel import model_core
from .parameters import VIRTUAL_MODEL_PARAMETERS, make_chiseling_model

__all__ = ['VirtualModelNode', 'RealtimeCycle', 'LockstepCycle', 'DRIVERS', 'main']

NODE_PARAMETERS = VIRTUAL_MODEL_PARAMETERS + (
    ParamSpec('resync_gap_s', 0.05,
              'Realtime: a gap in the wrench longer than this means the sensor was gone (the'
              " controller's watchdog has stopped the drive): the models re-sync to the"
              ' drive [s].', min=0.0, min_exclusive=True, max=10.0),
    ParamSpec('wrench_source', topics.PUBLISHER_NODE[topics.WRENCH],
              'Realtime: the only node whose wrench samples the model uses; while any other'
              ' node publishes on the wrench topic no sample is used.', read_only=True),
)


class VirtualModelNode(GraphNode):
    """Runs :class:`~chisel_virtual_model.chiseling.ChiselingModel` once per cycle.

    Built as ``VirtualModelNode(process_context=None, **kwargs)``
    (:class:`~chisel_common.context.GraphNode`).
    """

    def __init__(self, process_context=None, **kwargs):
        super().__init__('virtual_model', process_context, **kwargs)
        context = self.process_context
        self.model = None
        #: What runs :attr:`model`'s cycle: its compiled kernel, or the model
        #: itself (:func:`~chisel_virtual_model.model_kernel.model_core`).
        self.core = None
        self.params = ParameterHandler(self, NODE_PARAMETERS, self._rebuild)
        self.mode = self.params.values['timing_mode']
        self._wire = graph_layouts(self.params.values['axes'])
        # The wrench columns driving the model's axes (fx fy fz, then ty tz).
        self._columns = [topics.WRENCH_COLUMNS[a] for a in self._wire.names]
        self._now_ns = clock_ns(self)
        qos = qos_profile(self.mode)
        sub_qos = qos_profile(self.mode, subscription=True)
        self.pub_reference = context.publisher(self, JointState, topics.REFERENCE, qos)
        self.pub_feedforward = context.publisher(self, JointState, topics.FEEDFORWARD, qos)
        self.pub_tissue = context.publisher(self, JointState, topics.TISSUE, qos)
        driver_class = DRIVERS[self.mode]
        sub_wrench = context.subscribe(self, WrenchStamped, topics.WRENCH, self._on_wrench,
                                       driver_class.wrench_qos(qos), raw=True, guarded=True)
        # Realtime in a process of its own: the drive states are taken from
        # their DDS reader when a wrench arrives, not dispatched one wake-up
        # each (docs/graph.md, "Drive states taken, not dispatched").
        #: Hand the drive states waiting in the reader to the driver (where polled).
        self.take_states = context.taken_subscription(
            self, JointState, topics.JOINT_STATES, self._on_state, sub_qos,
            poll=self.mode == 'realtime')
        self.cycles = 0
        self.stale_cycles = 0
        self.bad_messages = 0
        self.resyncs = 0
        self.ignored_samples = 0
        self.started = False
        self._wrench_layout = WrenchLayout(topics.SENSOR_FRAME)
        #: The timing mode's driver: it decides with which drive state each
        #: wrench sample goes to :meth:`compute`.
        self.driver = driver_class(self, sub_wrench)
        Diagnostics(self, self._health, context=context)

    # ---------------------------------------------------------------- parameters
    def _rebuild(self, values, changed):
        model = make_chiseling_model(values)
        if self.core is not None:
            with self.core.python() as old:  # the running state, in the old model
                model.copy_state_from(old)
        self.model = model
        core = model_core(model)
        if core.kind == 'python' and (self.core is None or self.core.kind != 'python'):
            self.log.warning(f'compiled model unavailable ({core.reason}): the Python model runs')
        self.core = core

    # ---------------------------------------------------------------- inputs
    def _on_wrench(self, data):
        try:
            t_ns, wrench = self._wrench_layout.decode(data)
        except CdrError:
            self.bad_messages += 1
            return
        self.driver.wrench_arrived(t_ns, [wrench[c] for c in self._columns])

    def _on_state(self, data, rx_ns=None):
        try:
            t_ns, x_d = self._wire.joint_states.decode(data, 'position')
        except CdrError:
            self.bad_messages += 1
            return
        if not all(map(math.isfinite, x_d)):
            self.bad_messages += 1
            return
        self.driver.state_arrived(t_ns, x_d, data, rx_ns)

    def compute(self, t_ns, force, x_d):
        """Run cycle ``t_ns`` on ``force`` and drive position ``x_d``; publish: the one step."""
        if not self.started:
            with self.core.python() as model:
                model.reset(x_d)
            self.started = True
        # The step accepts the sample: non-finite or out-of-range samples are
        # replaced by the last good one and counted (docs/design.md, Safety).
        out = self.core.step(force, x_d)
        reference, feedforward, tissue = output_bytes(t_ns, out, self._wire, self.resyncs)
        self.pub_reference.publish(reference)
        self.pub_feedforward.publish(feedforward)
        self.pub_tissue.publish(tissue)
        self.cycles += 1
        if out.rejected:
            self.log.warning('rejected a non-finite or out-of-range wrench sample', throttle_s=1.0)

    # ---------------------------------------------------------------- health
    def _health(self):
        with self.core.python() as m:
            rejected = m.rejected_samples
            values = {'mode': self.mode, 'core': self.core.engine, 'cycles': self.cycles,
                      'rejected_samples': rejected, 'stale_cycles': self.stale_cycles,
                      'bad_messages': self.bad_messages,
                      'supported_position_m': m.supported_object.position_m,
                      'split': m.supported_object.split}
        problems = self.driver.health(values)
        if rejected or self.stale_cycles:
            problems.append('rejected or stale samples')
        if problems:
            return DiagnosticStatus.WARN, '; '.join(problems), values
        return DiagnosticStatus.OK, 'ok', values


class RealtimeCycle:
    """Realtime: each wrench sample with the latest drive state; hold and re-sync on breaks.

    While a node other than ``wrench_source`` publishes on the wrench topic no
    sample is used; after a break longer than ``resync_gap_s`` (the sensor or
    the drive gone, the drive halted) the models re-sync to the drive.
    """

    @staticmethod
    def wrench_qos(qos):
        """Return a 20-sample history: every wrench sample counts (a mallet blow lasts two)."""
        return realtime_qos(20)

    def __init__(self, node, sub_wrench):
        self._node = node
        self.guard = PublisherGuard(node, sub_wrench, node.params.values['wrench_source'])
        node.create_subscription(DiagnosticStatus, topics.DRIVE_STATUS,
                                 self._on_drive_status, status_qos())
        self._resync = False
        self._drive = HaltWatch()
        self._latest_state = None
        self._latest_state_data = None
        self._latest_state_rx_ns = None
        self._last_wrench_rx_ns = None

    def wrench_arrived(self, t_ns, force):
        """Compute the cycle of wrench ``t_ns`` with the latest drive state."""
        node = self._node
        node.take_states()
        now = node._now_ns()
        p = node.params.values
        if not self.guard.check(now):
            node.ignored_samples += 1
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
            node.stale_cycles += 1
        # A break longer than resync_gap_s: the drive gone, or halted (its
        # commands stopped, an intruder): the models hold on the drive.
        gap_ns = p['resync_gap_s'] * 1e9
        drive_gone = state_age > gap_ns
        hold = drive_gone or self._drive.longer_than(now, gap_ns)
        if node.started and (self._resync or hold):
            self._resync_to_drive(at_rest=drive_gone)
        node.compute(t_ns, force, self._latest_state)

    def state_arrived(self, t_ns, x_d, data, rx_ns=None):
        """Keep drive state ``x_d`` (serialized: ``data``, received at ``rx_ns``) as the latest."""
        now = self._node._now_ns() if rx_ns is None else rx_ns
        if self._latest_state_rx_ns is not None and \
                now - self._latest_state_rx_ns > self._node.params.values['resync_gap_s'] * 1e9:
            self._resync = True  # the drive was gone; restarted, it may be elsewhere
        self._latest_state = x_d
        self._latest_state_data = data
        self._latest_state_rx_ns = now

    def _resync_to_drive(self, at_rest=False):
        node = self._node
        if at_rest:
            v_d = [0.0] * len(node._wire.names)  # the drive is gone: its velocity is void
        else:
            _, v_d = node._wire.joint_states.decode(self._latest_state_data, 'velocity')
        with node.core.python() as model:
            model.resync(self._latest_state, v_d)
        node.log.info('the loop was broken: models held on the drive', throttle_s=1.0)
        self._resync = False
        node.resyncs += 1

    def _on_drive_status(self, msg):
        node = self._node
        ended = self._drive.update(msg.level == DiagnosticStatus.OK, msg.message,
                                   node._now_ns())
        if ended is not None and ended > node.params.values['resync_gap_s'] * 1e9:
            self._resync = True  # the drive resumes from where it stopped

    def health(self, values):
        """Add the realtime figures to ``values``; return the problems seen."""
        node = self._node
        values.update(resyncs=node.resyncs, ignored_samples=node.ignored_samples,
                      intruder_detections=self.guard.detections)
        problems = []
        now = node._now_ns()
        timeout_ns = node.params.values['stale_timeout_s'] * 1e9
        for topic, rx in ((topics.WRENCH, self._last_wrench_rx_ns),
                          (topics.JOINT_STATES, self._latest_state_rx_ns)):
            if rx is not None and now - rx > timeout_ns:
                problems.append(topics.quiet(topic, now - rx))
        if not self.guard.clean:
            problems.append(f"{', '.join(self.guard.foreign)} publishes on {topics.WRENCH}")
        if self._drive.halted:
            problems.append(f'drive {self._drive.reason}')
        return problems


class LockstepCycle:
    """Lock-step: step ``k`` once wrench ``k`` and drive state ``k`` (same stamp) are in."""

    @staticmethod
    def wrench_qos(qos):
        """Return the graph's lock-step QoS: every sample, in order."""
        return qos

    def __init__(self, node, sub_wrench):
        self._node = node
        # Wrench k meets drive state k (docs/graph.md).
        self._join = StampJoin(('state', 'wrench'))

    def wrench_arrived(self, t_ns, force):
        """Compute every cycle that wrench ``t_ns`` completes."""
        for t, (x_d, f) in self._join.put('wrench', t_ns, force):
            self._node.compute(t, f, x_d)

    def state_arrived(self, t_ns, x_d, data, rx_ns=None):
        """Compute every cycle that drive state ``t_ns`` completes."""
        for t, (x, f) in self._join.put('state', t_ns, x_d):
            self._node.compute(t, f, x)

    def health(self, values):
        """Return no problems: lock-step adds no figures."""
        return []


#: The driver of each timing mode.
DRIVERS = {'realtime': RealtimeCycle, 'lockstep': LockstepCycle}


def main(args=None):
    """Run the ``virtual_model`` node (``ros2 run chisel_virtual_model virtual_model``)."""
    return process.main(VirtualModelNode, args=args, name='virtual_model')


if __name__ == '__main__':
    raise SystemExit(main())
