"""The ``admittance`` node: conventional, 2 DOF or model-following law, limits, watchdog.

realtime
    Computes when the reference and the feed-forward of the same stamp are both
    in, with the latest drive state. Watchdog: if the model outputs (whose
    stamp is that of the wrench sample they come from) or the drive state are
    older than ``watchdog.timeout_s``, the command is zero; a timer at the
    control rate keeps publishing zero while the inputs stay stale (e.g. the
    sensor died), and the diagnostics name the node whose topic went quiet.
    After start-up and after a trip the command fades in over
    ``engage_ramp_s`` with the phase lead restarted on the current error
    (:class:`~chisel_admittance.engage.EngageRamp`), so a restarted node never
    makes the command jump. While the drive reports itself halted on
    ``/chisel/drive/status`` (its commands timed out, or an intruder
    publishes on the command topic) the command is zero too, and it fades in
    once the drive follows again (docs/design.md, *Faults and restarts*). A
    reference whose re-sync counter has changed (the model moved it onto the
    drive) is answered with zero, and the command fades in from the next cycle.
lockstep
    Computes step ``k`` once reference ``k``, feed-forward ``k`` and joint
    state ``k`` are all in.

A managed (lifecycle) node (docs/design.md, "Managed nodes"): configuring
creates its publisher, subscriptions and driver; it commands only while
active. Deactivating publishes one zero command (realtime; the drive then
decelerates as after a halt) and the command fades in again after
activation; in lock-step the completed steps wait for activation (the ring
pauses).

The command of cycle ``k`` carries the stamp of wrench sample ``k``. A command
is never non-finite: the core returns zero on non-finite input, and the node
checks again before publishing.
"""

import math

from diagnostic_msgs.msg import DiagnosticStatus
from sensor_msgs.msg import JointState

from chisel_common import process, topics
from chisel_common.context import AUTOSTART, ManagedGraphNode
from chisel_common.diagnostics import Diagnostics, LatencyStats
from chisel_common.loop import clock_ns
from chisel_common.node_params import ParameterHandler
from chisel_common.qos import qos_profile, status_qos
from chisel_common.sync import HaltWatch, StampJoin
from chisel_common.wire import CdrError, graph_layouts

from .engage import EngageRamp
from .law_kernel import law_core
from .messages import command_bytes
from .parameters import ADMITTANCE_PARAMETERS, make_admittance_law

__all__ = ['AdmittanceNode', 'RealtimeCycle', 'LockstepCycle', 'DRIVERS', 'main']

NODE_PARAMETERS = ADMITTANCE_PARAMETERS + (AUTOSTART,)


class AdmittanceNode(ManagedGraphNode):
    """Runs :class:`~chisel_admittance.admittance_law.AdmittanceLaw` once per cycle.

    Built as ``AdmittanceNode(process_context=None, **kwargs)``
    (:class:`~chisel_common.context.ManagedGraphNode`), unconfigured: its
    process configures and activates it (``autostart``), or a lifecycle
    client does.
    """

    def __init__(self, process_context=None, **kwargs):
        super().__init__('admittance', process_context, **kwargs)
        self.law = None
        #: What runs :attr:`law`'s cycle: its compiled kernel, or the law itself
        #: (:func:`~chisel_admittance.law_kernel.law_core`).
        self.core = None
        self.driver = None
        self.pub_command = None
        #: Hand the drive states waiting in a polled reader to the driver
        #: (configure_graph makes it; nothing to take before).
        self.take_states = lambda: None
        self.params = ParameterHandler(self, NODE_PARAMETERS, self._rebuild)
        self.mode = self.params.values['timing_mode']
        self._wire = graph_layouts(self.params.values['axes'])
        self._num_axes = len(self._wire.names)
        self._now_ns = clock_ns(self)
        self._drive = HaltWatch()
        self.drive_halted_cycles = 0
        self.cycles = 0
        self.rejected_inputs = 0
        self.watchdog_trips = 0
        self.watchdog_cycles = 0
        self.bad_messages = 0
        #: Commands restarted because the model re-synced (the counter of its
        #: reference; None before the first reference).
        self.resync_restarts = 0
        self._model_resyncs = None
        self._tripped = False
        self._trip_reason = ''
        driver_class = DRIVERS[self.mode]
        engaged = driver_class.ENGAGED_AT_START
        self._engage = EngageRamp(self.params.values['engage_ramp_s'],
                                  self.params.values['control_period_s'], engaged=engaged)
        self._restart_lead = not engaged
        self._zero = [0.0] * self._num_axes
        self.latency = LatencyStats()
        Diagnostics(self, self._health, context=self.process_context)

    # ---------------------------------------------------------------- lifecycle
    def configure_graph(self):
        """Create the command publisher, the input subscriptions and the driver."""
        context = self.process_context
        qos = qos_profile(self.mode)
        sub_qos = qos_profile(self.mode, subscription=True)
        self.pub_command = context.publisher(self, JointState, topics.COMMAND, qos)
        context.subscribe(self, JointState, topics.REFERENCE, self._on_reference, sub_qos,
                          raw=True)
        context.subscribe(self, JointState, topics.FEEDFORWARD, self._on_feedforward, sub_qos,
                          raw=True)
        # Realtime in a process of its own: the drive states are taken from
        # their DDS reader when an input arrives (and at the watchdog), not
        # dispatched one wake-up each (docs/graph.md, "Drive states taken,
        # not dispatched").
        self.take_states = context.taken_subscription(
            self, JointState, topics.JOINT_STATES, self._on_state, sub_qos,
            poll=self.mode == 'realtime')
        #: The timing mode's driver: it joins the inputs and decides when
        #: :meth:`compute` runs (and, realtime, the watchdog).
        self.driver = DRIVERS[self.mode](self)

    def activate_graph(self):
        """Command again (realtime: fading in; lock-step: the steps completed meanwhile)."""
        self.driver.activate()

    def deactivate_graph(self):
        """Stop commanding (realtime: one zero command first)."""
        self.driver.deactivate()

    def release_graph(self):
        """Drop the driver and the publisher (destroyed)."""
        self.driver = None
        self.pub_command = None

    # ---------------------------------------------------------------- parameters
    def _rebuild(self, values, changed):
        law = make_admittance_law(values)
        old = self.law
        if old is not None:
            # Keep every law's state and the weights: a parameter change must
            # not jump the command; a law switch ramps (AdmittanceLaw.select).
            law.copy_state_from(old)
            law.select(values['controller'])
        self.law = law
        core = law_core(law)
        if core.kind == 'python' and (self.core is None or self.core.kind != 'python'):
            self.log.warning(f'compiled law unavailable ({core.reason}): the Python law runs')
        self.core = core
        if changed and 'engage_ramp_s' in changed:
            weight = self._engage.weight
            self._engage = EngageRamp(values['engage_ramp_s'], values['control_period_s'])
            self._engage.weight = weight
        if changed and self.driver is not None:
            self.driver.parameters_changed(values, changed)

    # ---------------------------------------------------------------- inputs
    def _decode(self, layout, data, field, names=None):
        try:
            return layout.decode(data, field, names)
        except CdrError:
            self.bad_messages += 1
            return None, None

    def _on_reference(self, data):
        # Joints: the axes at t_k, then '<axis>_next' at t_k+1, then the model's
        # re-sync counter (topics.reference_joints); position, velocity and
        # effort in one unpack.
        try:
            t_ns, (x_ref, v_ref, _) = self._wire.reference.decode_all(data)
        except CdrError:
            self.bad_messages += 1
            return
        n = self._num_axes
        self.driver.input_arrived('reference', t_ns,
                                  (x_ref[:n], v_ref[:n], v_ref[n:2 * n], x_ref[2 * n]))

    def _on_feedforward(self, data):
        t_ns, v = self._decode(self._wire.feedforward, data, 'velocity')
        if t_ns is not None:
            n = self._num_axes
            self.driver.input_arrived('feedforward', t_ns, (v[:n], v[n:]))

    def _on_state(self, data, rx_ns=None):
        t_ns, x_d = self._decode(self._wire.joint_states, data, 'position')
        if t_ns is not None:
            self.driver.state_arrived(t_ns, x_d, rx_ns)

    def compute(self, t_ns, ref, ff, x_d):
        """Command cycle ``t_ns`` from reference, feed-forward and drive position: the one step.

        ``ref`` is (position, velocity, next velocity, the model's re-sync count).
        """
        if ref[3] != self._model_resyncs:
            first = self._model_resyncs is None
            self._model_resyncs = ref[3]
            if not first:
                self._restart_on_resync(t_ns)
                return
        if self._restart_lead:
            # Restarted on the current error, the leads start in their steady state.
            error = [r - d for r, d in zip(ref[0], x_d)]
            if all(map(math.isfinite, error)):
                self.law.restart(error)
                self._restart_lead = False
        u, rejected = self.core.command(ref[0], x_d, ff[0], ff[1], ref[1], ref[2])
        if rejected or not all(map(math.isfinite, u)):
            self.rejected_inputs += 1
            u = self._zero
            self.log.warning('non-finite controller input: command zero', throttle_s=1.0)
        elif self._drive.longer_than(self._now_ns(),
                                     self.params.values['disengage_after_s'] * 1e9):
            # The drive applies zero: so does the command, to fade in afterwards.
            # (A shorter halt, commands late on a loaded machine, ends at the next
            # command: the loop is intact and nothing needs to fade in.)
            self._engage.disengage()
            self._restart_lead = True
            self.drive_halted_cycles += 1
            u = self._zero
        elif not self._engage.engaged:
            weight = self._engage.step()
            u = [weight * v for v in u]
        self.pub_command.publish(command_bytes(t_ns, u, self._wire.command))
        self.cycles += 1

    def _restart_on_resync(self, t_ns):
        """Command zero and fade in from here: the model moved its reference onto the drive.

        The error the law has followed is gone in one cycle, so the command of
        this cycle is zero and the next ones fade in with the phase lead
        restarted on the new error, as after a watchdog trip. Decided on the
        reference sample that carries the re-sync, not on the drive's status or
        the time since a break, which the model and this node learn at
        different times (docs/design.md, *Faults and restarts*).
        """
        self.resync_restarts += 1
        self.log.info('the model re-synced to the drive: the command fades in again',
                      throttle_s=1.0)
        self._engage.disengage()
        self._restart_lead = True
        self.pub_command.publish(command_bytes(t_ns, self._zero, self._wire.command))
        self.cycles += 1

    # ---------------------------------------------------------------- watchdog
    def trip(self, t_ns, reason):
        """Command zero for cycle ``t_ns`` (stale inputs, ``reason``); fade in afterwards."""
        if not self._tripped:
            self.watchdog_trips += 1
            self._trip_reason = reason
            self.log.warning(f'watchdog: {reason}; commanding zero', throttle_s=1.0)
        self._tripped = True
        self._engage.disengage()
        self._restart_lead = True
        self.watchdog_cycles += 1
        self.pub_command.publish(command_bytes(t_ns, self._zero, self._wire.command))

    # ---------------------------------------------------------------- health
    def _health(self):
        values = {'mode': self.mode, 'controller': self.law.controller, 'core': self.core.engine,
                  'blend': self.law.blend, 'cycles': self.cycles,
                  'weights': ' '.join(f'{w:.3f}' for w in self.law.weights),
                  'rejected_inputs': self.rejected_inputs,
                  'watchdog_trips': self.watchdog_trips,
                  'stale_cycles': self.watchdog_cycles, 'bad_messages': self.bad_messages}
        for key, value in self.latency.summary().items():
            values[f'latency_{key}_s'] = value
        values['engage_weight'] = self._engage.weight
        values['drive_halted_cycles'] = self.drive_halted_cycles
        values['resync_restarts'] = self.resync_restarts
        if self.driver is None:
            return DiagnosticStatus.WARN, 'unconfigured', values
        if not self.active:
            return DiagnosticStatus.WARN, 'inactive', values
        if self._tripped:
            return DiagnosticStatus.WARN, f'watchdog: {self._trip_reason}', values
        if self._drive.halted:
            return DiagnosticStatus.WARN, f'drive {self._drive.reason}', values
        return DiagnosticStatus.OK, 'ok', values


class RealtimeCycle:
    """Realtime: the newest reference/feed-forward pair with the latest drive state.

    A watchdog zeroes the command while the model outputs or the drive state
    are older than ``watchdog.timeout_s``; a loop timer keeps publishing zero
    while they stay stale. The command starts faded out and fades in.
    """

    #: The command fades in after start-up.
    ENGAGED_AT_START = False

    def __init__(self, node):
        self._node = node
        node.create_subscription(DiagnosticStatus, topics.DRIVE_STATUS,
                                 self._on_drive_status, status_qos())
        self._join = StampJoin(('reference', 'feedforward'), newest_only=True)
        self._latest_state = None
        self._latest_state_rx_ns = None
        self._last_input_rx_ns = None
        self.watchdog_timer = node.process_context.create_timer(
            node, self._watchdog_period_s(), self._watchdog, order=2)

    def _watchdog_period_s(self, values=None):
        # Checked every cycle (at least twice per timeout) once an input is
        # overdue (input_arrived postpones the check while they are fresh): a
        # stale input is caught within one period of the timeout.
        values = values or self._node.params.values
        return min(values['watchdog.timeout_s'] / 2.0, values['control_period_s'])

    def parameters_changed(self, values, changed):
        """Follow a live change of the timeout with the check's period."""
        if 'watchdog.timeout_s' in changed:
            self.watchdog_timer.timer_period_ns = int(self._watchdog_period_s(values) * 1e9)

    def state_arrived(self, t_ns, x_d, rx_ns=None):
        """Keep drive position ``x_d`` (received at ``rx_ns``, default now) as the latest."""
        self._latest_state = x_d
        self._latest_state_rx_ns = self._node._now_ns() if rx_ns is None else rx_ns

    def activate(self):
        """Command again: from zero, fading in (the phase lead restarts)."""

    def deactivate(self):
        """Command zero once, now; fade in after the next activation."""
        node = self._node
        node._engage.disengage()
        node._restart_lead = True
        self._last_input_rx_ns = None  # the watchdog waits for inputs again
        node.pub_command.publish(command_bytes(node._now_ns(), node._zero, node._wire.command))

    def input_arrived(self, name, t_ns, value):
        """Compute once the reference and feed-forward of ``t_ns`` are in, if fresh."""
        if not self._node.active:
            return
        self._node.take_states()
        ready = self._join.put(name, t_ns, value)
        if not ready:
            return
        node = self._node
        t_ns, (x_ref, ff) = ready[0]
        now = node._now_ns()
        self._last_input_rx_ns = now
        if self._latest_state is None:
            return
        timeout_ns = node.params.values['watchdog.timeout_s'] * 1e9
        if now - t_ns > timeout_ns:
            node.trip(t_ns, f'model outputs of a wrench sample {(now - t_ns) * 1e-6:.1f} ms'
                            f' old (from {topics.PUBLISHER_NODE[topics.WRENCH]})')
            return
        if now - self._latest_state_rx_ns > timeout_ns:
            node.trip(t_ns, topics.quiet(topics.JOINT_STATES, now - self._latest_state_rx_ns))
            return
        if node._tripped:
            node._tripped = False
            node.log.info('watchdog: inputs fresh again, the command fades in', throttle_s=1.0)
        node.compute(t_ns, x_ref, ff, self._latest_state)
        node.latency.add((node._now_ns() - t_ns) * 1e-9)
        # Both inputs are fresh: the watchdog cannot trip before the older one
        # is timeout_ns old, and its check waits until then. While the inputs
        # flow it never wakes the process (one wake-up a cycle less with one
        # process per node, docs/results.md, "Where the processes shape spends
        # its CPU"); when they stop, it trips within one period of the timeout,
        # as checking every cycle did.
        self.watchdog_timer.postpone(min(now, self._latest_state_rx_ns) + int(timeout_ns))

    def _on_drive_status(self, msg):
        node = self._node
        following = msg.level == DiagnosticStatus.OK
        if not following and not node._drive.halted:
            node.log.warning(f'drive {msg.message}: commanding zero until it follows',
                             throttle_s=1.0)
        elif following and node._drive.halted:
            node.log.info('drive follows again: the command fades in', throttle_s=1.0)
        node._drive.update(following, msg.message, node._now_ns())

    def _watchdog(self):
        if self._last_input_rx_ns is None or not self._node.active:
            return  # not started (or inactive): the drive holds zero on its own
        node = self._node
        node.take_states()
        now = node._now_ns()
        timeout_ns = node.params.values['watchdog.timeout_s'] * 1e9
        input_age = now - self._last_input_rx_ns
        state_age = now - (self._latest_state_rx_ns or 0)
        if input_age > timeout_ns or state_age > timeout_ns:
            # No sample to stamp it with: the zero carries the controller's time.
            node.trip(now, topics.quiet(topics.REFERENCE, input_age) if input_age > timeout_ns
                      else topics.quiet(topics.JOINT_STATES, state_age))


class LockstepCycle:
    """Lock-step: step ``k`` once reference, feed-forward and drive state ``k`` are all in."""

    #: Engaged from the first step, as the simulator's controller.
    ENGAGED_AT_START = True

    def __init__(self, node):
        self._node = node
        self._join = StampJoin(('state', 'reference', 'feedforward'), newest_only=False)
        self._waiting = []

    def activate(self):
        """Compute the steps completed while inactive, in order."""
        waiting, self._waiting = self._waiting, []
        for t, (x_d, x_ref, ff) in waiting:
            self._node.compute(t, x_ref, ff, x_d)

    def deactivate(self):
        """Pause: completed steps wait for activation."""

    def parameters_changed(self, values, changed):
        """Do nothing: lock-step has no timers to follow a change."""

    def state_arrived(self, t_ns, x_d, rx_ns=None):
        """Drive state ``t_ns`` joins the inputs of its step."""
        self.input_arrived('state', t_ns, x_d)

    def input_arrived(self, name, t_ns, value):
        """Compute every step that input ``name`` of ``t_ns`` completes."""
        for t, (x_d, x_ref, ff) in self._join.put(name, t_ns, value):
            if self._node.active:
                self._node.compute(t, x_ref, ff, x_d)
            else:
                self._waiting.append((t, (x_d, x_ref, ff)))


#: The driver of each timing mode.
DRIVERS = {'realtime': RealtimeCycle, 'lockstep': LockstepCycle}


def main(args=None):
    """Run the ``admittance`` node (``ros2 run chisel_admittance admittance``)."""
    return process.main(AdmittanceNode, args=args, name='admittance')


if __name__ == '__main__':
    raise SystemExit(main())
