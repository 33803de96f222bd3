"""The ``drive_sim`` node: the servo drives (paper Eq 8), the plant of the loop.

realtime
    A wall timer at the control rate publishes the measured state at the
    absolute deadlines ``t_0 + k dt`` (ticks the timer woke too late for are
    caught up and counted). A command is applied the moment it arrives: the
    plant is advanced to that instant with the previous command, then holds
    the new one (a servo drive's velocity loop is far faster than 1 kHz).
    When no command arrived for ``command_timeout_s`` the drive applies zero
    and decelerates on its own; a command whose stamp (the sensor sample time
    it answers) is older than that by the drive's clock is refused the same
    way (a late command of a node killed a moment ago). Only
    ``command_source`` may publish commands: while any other node publishes
    on the command topic (an intruder), the drive applies zero and ignores
    every command. Whether it follows its
    commands or is halted, and why, is published on ``/chisel/drive/status``
    when it changes (the virtual model holds itself on the drive, and the
    controller commands zero, while it stays halted; docs/design.md, *Faults
    and restarts*).
lockstep
    The drive owns the clock. After the start barrier (every endpoint of the
    graph discovered, then a settle delay) it publishes ``/clock`` and the
    joint states of step ``k`` at ``t_k = k dt`` (``/clock`` at every
    ``clock_every_steps``-th step only, if so set), waits for the command stamped
    ``t_k``, steps, and goes on with ``k + 1``. After ``max_steps`` steps it
    stays idle (still answering parameter and diagnostics requests) until it is
    stopped: exiting would destroy its writers while the recorder may still be
    reading their last samples.

A managed (lifecycle) node (docs/design.md, "Managed nodes"): configuring
creates its publishers, subscriptions and driver; it follows commands only
while active. Deactivating halts it as its watchdog does (zero input, the
carriage decelerates by Eq 8 and its state keeps being published, realtime)
or pauses the ring (lock-step: sim time stands still, the step resumes on
activation).
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.srv import GetParameters
from rclpy.clock import Clock as RosClock, ClockType
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from chisel_common import process, topics
from chisel_common.context import AUTOSTART, ManagedGraphNode
from chisel_common.diagnostics import Diagnostics, LatencyStats
from chisel_common.graph_endpoints import GraphBarrier, parse_endpoints
from chisel_common.guards import PublisherGuard
from chisel_common.loop import clock_ns
from chisel_common.messages import stamp_from_ns
from chisel_common.node_params import NAMESPACE, ParameterHandler, StartupError
from chisel_common.params import ParamSpec
from chisel_common.qos import qos_profile, status_qos
from chisel_common.sync import TickSchedule
from chisel_common.wire import CdrError, WrenchLayout, graph_layouts

from .messages import joint_states_bytes
from .parameters import DRIVE_PARAMETERS, make_drive, reads_force

__all__ = ['DriveSimNode', 'RealtimeDrive', 'LockstepDrive', 'DRIVERS', 'main']

NODE_PARAMETERS = DRIVE_PARAMETERS + (
    ParamSpec('start_barrier', 'graph',
              "Lockstep mode: endpoints to wait for before step 0: 'graph' (the four"
              " nodes), 'graph+recorder', 'none', or 'topic=pubs/subs,...'.", read_only=True),
    ParamSpec('settle_s', 0.5, 'Lockstep mode: wait after the barrier is met [s].',
              min=0.0, max=60.0, read_only=True),
    ParamSpec('command_source', topics.PUBLISHER_NODE[topics.COMMAND],
              'Realtime: the only node whose commands the drive follows; a publisher of'
              ' any other node on the command topic halts the drive.', read_only=True),
    ParamSpec('clock_every_steps', 1,
              'Lockstep mode: publish /clock at every n-th step. Each /clock message wakes'
              ' every sim-time node; n > 1 trades sim-clock resolution for speed. The'
              " sensor's lookahead_samples must be >= n - 1.", min=1, max=1000,
              read_only=True),
    AUTOSTART,
)


class DriveSimNode(ManagedGraphNode):
    """Servo drives per axis, stepping on a timer (realtime) or on commands (lockstep).

    Built as ``DriveSimNode(process_context=None, **kwargs)``
    (:class:`~chisel_common.context.ManagedGraphNode`), unconfigured: its
    process configures and activates it (``autostart``), or a lifecycle
    client does.
    """

    def __init__(self, process_context=None, **kwargs):
        super().__init__('drive_sim', process_context, **kwargs)
        self.drive = None
        self.driver = None
        self.pub_state = self.sub_cmd = None
        self.params = ParameterHandler(self, NODE_PARAMETERS, self._rebuild)
        p = self.params.values
        self.mode = p['timing_mode']
        self._now_ns = clock_ns(self)
        self.dt_ns = int(round(p['control_period_s'] * 1e9))
        self.max_steps = p['max_steps']
        self._wire = graph_layouts(p['axes'])
        # A compliant servo yields to the operator's force (d = c F, docs/design.md,
        # "The device model"): the drive then reads the wrench, as the simulator
        # hands it the sample of each cycle.
        self.reads_force = reads_force(p)
        self.forces = {}
        self.force = None
        if self.reads_force:
            self._wrench = WrenchLayout('')
            self._force_columns = [topics.WRENCH_COLUMNS[a]
                                   for a in topics.joint_names(p['axes'])]
        self.k = 0
        self.steps = 0
        self.rejected_commands = 0
        self.bad_messages = 0
        self.timeouts = 0
        self.stale_commands = 0
        self.applied = LatencyStats()
        #: Realtime: sensor sample -> command arrival, every command of the
        #: source (the refused ones too).
        self.command_age = LatencyStats()
        # Late ticks of the drivers released so far (a lifecycle cleanup drops
        # the driver before the process logs the run's figures).
        self._released_missed_ticks = 0
        self._zero = [0.0] * self.drive.num_axes
        Diagnostics(self, self._health, context=self.process_context)

    @property
    def missed_ticks(self):
        """Realtime: ticks the timer woke a period or more too late for (caught up), all runs."""
        current = self.driver.missed_ticks if self.driver is not None else 0
        return self._released_missed_ticks + current

    # ---------------------------------------------------------------- lifecycle
    def configure_graph(self):
        """Create the state publisher, the command (and wrench) subscription, the driver."""
        context = self.process_context
        qos = qos_profile(self.mode)
        sub_qos = qos_profile(self.mode, subscription=True)
        self.pub_state = context.publisher(self, JointState, topics.JOINT_STATES, qos)
        self.sub_cmd = context.subscribe(self, JointState, topics.COMMAND, self._on_command,
                                         sub_qos, raw=True, guarded=True)
        if self.reads_force:
            context.subscribe(self, WrenchStamped, topics.WRENCH, self._on_wrench, sub_qos,
                              raw=True)
        #: The timing mode's driver: it decides when the plant steps and the
        #: state is published (realtime: on the loop's deadlines; lock-step: on
        #: the command of each step).
        self.driver = DRIVERS[self.mode](self, qos)

    def activate_graph(self):
        """Follow commands again (realtime), resume or start the ring (lock-step)."""
        self.driver.activate()

    def deactivate_graph(self):
        """Halt (realtime: zero input, the watchdog's halt), pause the ring (lock-step)."""
        self.driver.deactivate()

    def release_graph(self):
        """Drop the driver and the publisher (destroyed); the carriage stays where it is."""
        if self.driver is not None:
            self._released_missed_ticks += self.driver.missed_ticks
        self.driver = None
        self.pub_state = self.sub_cmd = None

    # ---------------------------------------------------------------- parameters
    def _rebuild(self, values, changed):
        drive = make_drive(values)
        if self.drive is not None:
            # Keep the carriage where it is: only the dynamics change.
            drive.position = self.drive.position.copy()
            drive.velocity = self.drive.velocity.copy()
        self.drive = drive

    # ---------------------------------------------------------------- commands
    def _on_command(self, data):
        try:
            t_ns, u = self._wire.command.decode(data, 'velocity')
        except CdrError:
            self.bad_messages += 1
            return
        if not all(map(math.isfinite, u)):
            # The core zeroes non-finite entries as well; count it here.
            self.rejected_commands += 1
        self.driver.command_arrived(t_ns, u)

    def _on_wrench(self, data):
        try:
            t_ns, values = self._wrench.decode(data)
        except CdrError:
            self.bad_messages += 1
            return
        force = [values[c] for c in self._force_columns]
        if not all(map(math.isfinite, force)):
            force = [0.0] * len(force)  # a rejected sample moves nothing
        self.force = force
        self.driver.force_arrived(t_ns, force)

    def publish_state(self, t_ns):
        """Publish the drive's measured state stamped ``t_ns``."""
        self.pub_state.publish(joint_states_bytes(t_ns, *self.drive.state,
                                                  self._wire.joint_states))

    def close(self):
        """Log the run's figures (steps, late ticks, command latency) once at shutdown."""
        def text(stats):
            return ', '.join(f'{k} {v * 1e3:.3f} ms' for k, v in stats.summary().items()) \
                or 'none'
        self.get_logger().info(
            f'{self.steps} steps, {self.missed_ticks} late ticks, {self.timeouts} command'
            f' timeouts, {self.stale_commands} stale commands refused; sensor sample ->'
            f' command applied: {text(self.applied)}; -> command arrived (realtime, all'
            f' {self.command_age.count}): {text(self.command_age)}')

    # ---------------------------------------------------------------- health
    def _health(self):
        values = {'mode': self.mode, 'steps': self.steps, 'rejected_commands':
                  self.rejected_commands, 'bad_messages': self.bad_messages,
                  'command_timeouts': self.timeouts, 'stale_commands': self.stale_commands,
                  'missed_ticks': self.missed_ticks}
        # Sensor sample -> command applied (= its arrival, realtime).
        for key, value in self.applied.summary().items():
            values[f'applied_latency_{key}_s'] = value
        values['applied_latency_count'] = self.applied.count
        for key, value in self.command_age.summary().items():
            values[f'command_age_{key}_s'] = value
        if self.driver is None:
            return DiagnosticStatus.WARN, 'unconfigured', values
        level, message = self.driver.health(values)
        if not self.active:
            level, message = DiagnosticStatus.WARN, 'inactive'
        return level, message, values


class RealtimeDrive:
    """Realtime: state on the loop's deadlines; a command applies the moment it arrives.

    The plant runs to each instant on the command in force. Without a command
    for ``command_timeout_s``, for a command whose stamp is older than that
    (by the drive's clock: every realtime node stamps with the system clock),
    or while a node other than ``command_source`` publishes commands, the
    drive applies zero; whether it follows or is halted, and why, goes on
    ``/chisel/drive/status`` when it changes.
    """

    def __init__(self, node, qos):
        self._node = node
        p = node.params.values
        self.schedule = TickSchedule(node.dt_ns)
        self._plant_ns = None
        self._command = node._zero
        self._command_stamp = -1
        self._command_rx_ns = None
        self.guard = PublisherGuard(node, node.sub_cmd, p['command_source'])
        self.pub_status = node.create_publisher(DiagnosticStatus, topics.DRIVE_STATUS,
                                                status_qos())
        self.halts = 0
        # Not published before activation: an autostarted drive says
        # 'waiting for the first command' first, as it always did.
        self._status = (False, 'inactive')
        # Order 0: the plant is measured before the sensor samples (docs/design.md).
        self._timer = node.process_context.create_timer(node, p['control_period_s'],
                                                        self._tick, order=0)

    @property
    def missed_ticks(self):
        """Ticks the timer woke a period or more too late for (caught up)."""
        return self.schedule.late_ticks

    def activate(self):
        """Follow the next command of the source."""
        self._set_status(False, 'waiting for the first command')

    def deactivate(self):
        """Halt now: zero input, the carriage decelerates on its own (Eq 8)."""
        if self._plant_ns is not None:
            now = self._node._now_ns()
            self._run_due(now)
            self._advance_to(now)
        self.halt('inactive')

    def halt(self, reason=None):
        """Apply zero from now on; the drive decelerates on its own (Eq 8 with ``u = 0``).

        The drive's one halt: command timeout, stale command, intruder,
        deactivation. ``reason``: the status to publish (None: keep it).
        """
        self._command = self._node._zero
        if reason is not None:
            self._set_status(False, reason)

    def command_arrived(self, t_ns, u):
        """Run the plant to now on the old command, then apply ``u`` (if it may)."""
        if not self._node.active or self._plant_ns is None or t_ns < self._command_stamp:
            return  # inactive, not started, or older than the command in force
        node = self._node
        now = node._now_ns()
        # States due before now are published first (the timer may be late),
        # then the plant runs to this instant on the old command.
        self._run_due(now)
        self._advance_to(now)
        if not self.guard.check(now):
            # Commands of the expected node cannot be told from the intruder's.
            self.halt(f"{', '.join(self.guard.foreign)} publishes on {topics.COMMAND}")
            return
        age_ns = now - t_ns
        node.command_age.add(age_ns * 1e-9)
        if age_ns > node.params.values['command_timeout_s'] * 1e9:
            # The watchdog's bound on the age too: a command this old answers a
            # sample the loop has moved past (its sender may be dead by now).
            node.stale_commands += 1
            self.halt(f'command {age_ns * 1e-6:.1f} ms old'
                      if self._status[0] or not self._status[1].endswith(' ms old') else None)
            return
        self._command, self._command_stamp, self._command_rx_ns = u, t_ns, now
        node.applied.add(age_ns * 1e-9)
        if not self._status[0]:
            self._set_status(True, f'following {self.guard.expected}')

    def force_arrived(self, t_ns, force):
        """Realtime: the newest force acts from now on (the node keeps it)."""

    def _set_status(self, following, reason):
        """Publish the drive's state when it changes (log it too, one line)."""
        if self._status is not None and self._status == (following, reason):
            return
        node = self._node
        self._status = (following, reason)
        level = DiagnosticStatus.OK if following else DiagnosticStatus.WARN
        message = reason if following else f'halted: {reason}'
        self.pub_status.publish(DiagnosticStatus(
            level=level, name='chisel/drive_sim', message=message,
            hardware_id=node.get_fully_qualified_name()))
        # One line a second at most: a loaded machine may halt the drive often.
        if following:
            node.log.info(message, throttle_s=1.0)
        else:
            self.halts += 1
            node.log.warning(message, throttle_s=1.0)

    def _tick(self):
        now = self._node._now_ns()
        if not self.schedule.started:
            # Tick 0 is the deadline of this timer call, so later calls of the
            # timer land on the schedule's deadlines (not one period early).
            self.schedule.start(self._timer.current_deadline_ns(now))
            self._plant_ns = self.schedule.t0_ns
        self._run_due(now)

    def _run_due(self, now):
        node = self._node
        timeout_ns = node.params.values['command_timeout_s'] * 1e9
        for k in self.schedule.due(now):
            t_k = self.schedule.time_of(k)
            self._advance_to(t_k)
            node.publish_state(t_k)
            node.k = k + 1
            node.steps += 1
            if self._command_rx_ns is not None and self._command is not node._zero \
                    and t_k - self._command_rx_ns > timeout_ns:
                node.timeouts += 1
                self.halt(f'no command from {self.guard.expected} for'
                          f' {(t_k - self._command_rx_ns) * 1e-6:.1f} ms')

    def _advance_to(self, t_ns):
        if t_ns > self._plant_ns:
            self._node.drive.hold(self._command, (t_ns - self._plant_ns) * 1e-9,
                                  force_n=self._node.force)
            self._plant_ns = t_ns

    def health(self, values):
        """Add the realtime figures to ``values``; return ``(level, message)``."""
        values['halts'] = self.halts
        values['intruder_detections'] = self.guard.detections
        following, reason = self._status
        if not following:
            return DiagnosticStatus.WARN, f'halted: {reason}'
        if self._node.timeouts:
            return DiagnosticStatus.WARN, f'{reason} (after command timeouts)'
        return DiagnosticStatus.OK, 'ok'


class LockstepDrive:
    """Lock-step: the drive owns the clock and steps on the command of each step.

    After the start barrier it publishes ``/clock`` and the state of step
    ``k`` at ``t_k = k dt``, waits for the command stamped ``t_k``, steps and
    goes on with ``k + 1``; after ``max_steps`` it stays idle.
    """

    #: Lock-step has no timer to be late.
    missed_ticks = 0

    def __init__(self, node, qos):
        self._node = node
        p = node.params.values
        self._pending = {}
        self.finished = False
        try:
            ends = parse_endpoints(p['start_barrier'])
        except ValueError as exc:
            raise StartupError(f'drive_sim: {exc}') from None
        self.pub_clock = node.create_publisher(Clock, topics.CLOCK, qos)
        self.barrier = GraphBarrier(node, ends, p['settle_s'],
                                    publishers=(node.pub_state, self.pub_clock),
                                    context=node.process_context)
        self._lookahead = self._lookahead_request = None
        self.started = False
        self._wait_timer = node.create_timer(0.02, self._try_start,
                                             clock=RosClock(clock_type=ClockType.STEADY_TIME))

    def activate(self):
        """Start the clock (after the start barrier), or resume the ring where it stopped."""
        self._advance()

    def deactivate(self):
        """Pause: commands are kept, sim time stands still until activation."""

    def command_arrived(self, t_ns, u):
        """Keep command ``t_ns``; step while the command of the current step is in."""
        self._pending[t_ns] = u
        self._advance()

    def force_arrived(self, t_ns, force):
        """Keep the force of step ``t_ns`` (a compliant servo steps on it too)."""
        self._node.forces[t_ns] = force
        self._advance()

    def _try_start(self):
        if self.started or not self._node.active:
            return
        if not self.barrier.ready():
            return
        if not self._lookahead_checked():
            return
        self.started = True
        self._wait_timer.cancel()
        self._node.get_logger().info('lockstep: graph matched, starting the clock')
        self._publish_step()

    def _lookahead_checked(self):
        """Check the sensor can send far enough ahead for a decimated /clock.

        The sensor publishes sample ``k`` once /clock reaches ``k -
        lookahead_samples``; with /clock at every ``n``-th step the ring needs
        ``n <= lookahead_samples + 1`` or it stalls after the first clock. The
        nodes may be started by hand with any files, so the drive asks the
        sensor (its parameter service) before starting the clock. A bad
        combination ends the drive with a one-line error (``fatal``).
        """
        node = self._node
        n = node.params.values['clock_every_steps']
        if n == 1 or self._lookahead is not None:
            return True
        if self._lookahead_request is None:
            self._lookahead_client = node.create_client(
                GetParameters, f'{NAMESPACE}/force_sensor/get_parameters')
            self._lookahead_asked_at = time.monotonic()
            self._lookahead_request = False
        if self._lookahead_request is False:
            if self._lookahead_client.service_is_ready():
                self._lookahead_request = self._lookahead_client.call_async(
                    GetParameters.Request(names=['lookahead_samples']))
            elif time.monotonic() - self._lookahead_asked_at > 5.0:
                node.get_logger().warning('lockstep: no force_sensor parameter service; cannot'
                                          ' check lookahead_samples against clock_every_steps')
                self._lookahead = -1
                return True
            return False
        if not self._lookahead_request.done():
            return False
        values = self._lookahead_request.result().values
        self._lookahead = values[0].integer_value if values else -1
        if 0 <= self._lookahead < n - 1:
            node.fatal = (f"drive_sim: parameter 'clock_every_steps' ({n}) needs the force"
                          f" sensor's lookahead_samples >= {n - 1}, it is {self._lookahead}:"
                          ' lock-step would stall at the first /clock')
            node.done = True
            return False
        return True

    def _publish_step(self):
        node = self._node
        t_ns = node.k * node.dt_ns
        if node.k % node.params.values['clock_every_steps'] == 0:
            self.pub_clock.publish(Clock(clock=stamp_from_ns(t_ns)))
        node.publish_state(t_ns)

    def _advance(self):
        node = self._node
        while not self.finished and self.started and node.active:
            t_ns = node.k * node.dt_ns
            if t_ns not in self._pending:
                return
            force = None
            if node.reads_force:
                force = node.forces.pop(t_ns, None)
                if force is None:
                    return  # the sample of this step is still on its way
            node.drive.step(self._pending.pop(t_ns), force_n=force)
            node.k += 1
            node.steps += 1
            if node.max_steps and node.k >= node.max_steps:
                self.finished = True
                node.get_logger().info(f'lockstep: {node.k} steps done, idle')
                return
            self._publish_step()

    def health(self, values):
        """Return ``(level, message)``: waiting until the ring runs."""
        if not self.started:
            return DiagnosticStatus.WARN, 'waiting for the graph'
        return DiagnosticStatus.OK, 'ok'


#: The driver of each timing mode.
DRIVERS = {'realtime': RealtimeDrive, 'lockstep': LockstepDrive}


def main(args=None):
    """Run the ``drive_sim`` node (``ros2 run chisel_drive_sim drive_sim``)."""
    return process.main(DriveSimNode, args=args, name='drive_sim')


if __name__ == '__main__':
    raise SystemExit(main())
