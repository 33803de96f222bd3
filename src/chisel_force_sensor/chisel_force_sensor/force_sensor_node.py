"""The ``force_sensor`` node: a simulated 6-axis sensor publishing ``WrenchStamped``.

Sample ``k`` is the scenario's sample ``k`` (or the ``k``-th wrench recorded in
a bag, ``source: bag``); it depends on ``k`` alone. An operator with a hand (a
``hand:`` or ``mallet:`` section, docs/operators.md) closes the loop: sample ``k``
comes from drive state ``k``, so the node subscribes to the drive's joint states.
It publishes what :class:`~chisel_force_sensor.sensor_model.SensorModel` reads of
the sample (docs/design.md, "The force sensor model"; by default the sample
itself); with the inertial force on, samples follow the drive state as with a hand.

realtime
    A wall timer at the control rate. Sampling starts once the graph's
    endpoints are discovered (``start_barrier``) and ``start_delay_s`` has
    passed; sample ``k`` is stamped with its absolute deadline
    ``t_start + k dt``, and ticks the timer woke too late for are caught up
    (and counted), so the operator's script keeps real time and never drifts.
lockstep
    Sample ``k`` is published, stamped ``t_k = k dt``, as soon as the drive's
    ``/clock`` reaches step ``k - lookahead_samples``; with a hand, when drive
    state ``k`` arrives (exactly the simulator's order).
realtime, with a hand
    Each tick samples the operator with the newest drive state.
realtime, ``source: netft``
    A real ATI Net F/T: each tick publishes its newest RDT record, unless it is
    older than ``watchdog.timeout_s`` (:mod:`chisel_force_sensor.netft_sampling`);
    ``~/zero`` sends the sensor's bias command. Lock-step has no real sensor.
"""

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.clock import Clock as RosClock, ClockType
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from chisel_common import process, topics
from chisel_common.context import GraphNode
from chisel_common.diagnostics import Diagnostics
from chisel_common.graph_endpoints import GraphBarrier, parse_endpoints
from chisel_common.loop import clock_ns
from chisel_common.messages import ns_from_stamp
from chisel_common.node_params import ParameterHandler, StartupError
from chisel_common.params import ParamSpec
from chisel_common.qos import qos_profile
from chisel_common.sync import TickSchedule
from chisel_common.wire import CdrError, WrenchLayout, graph_layouts

from .netft_sampling import NetFTSampling
from .parameters import FORCE_SENSOR_PARAMETERS, make_netft_client, make_sensor_model
from .recorded import read_bag_wrenches
from .operator import ScriptedOperator, load_operator
from .scenario import BLOCK_SIZE, ScenarioError

__all__ = ['ForceSensorNode', 'RealtimeSampling', 'LockstepSampling', 'DRIVERS', 'main']

#: Realtime: the scenario's blocks are evaluated before sampling up to this many
#: samples (1024 blocks, 50 MB: 17 min at 1 kHz); past it, at each block's first sample.
PREFETCH_MAX_SAMPLES = 1024 * BLOCK_SIZE

NODE_PARAMETERS = FORCE_SENSOR_PARAMETERS + (
    ParamSpec('start_barrier', 'none',
              "Endpoints to wait for before the first sample: 'none', 'graph',"
              " 'graph+recorder' or 'topic=pubs/subs,...'. Realtime: discovered, then"
              ' start_delay_s; lock-step: the wrench publisher also matched with that many'
              ' readers (a sample sent earlier would not reach them).', read_only=True),
)


class _BagSource:
    """Sample ``k`` = the ``k``-th recorded wrench; zero after the end (let go)."""

    def __init__(self, rows):
        self._rows = rows

    def sample(self, k, dt_s):
        return self._rows[k].copy() if k < len(self._rows) else np.zeros(6)

    def sample_list(self, k, dt_s):
        return self._rows[k].tolist() if k < len(self._rows) else [0.0] * 6

    def num_samples(self, dt_s):
        return len(self._rows)


class ForceSensorNode(GraphNode):
    """Publishes scripted or replayed wrench samples.

    Built as ``ForceSensorNode(process_context=None, **kwargs)``
    (:class:`~chisel_common.context.GraphNode`).
    """

    def __init__(self, process_context=None, **kwargs):
        super().__init__('force_sensor', process_context, **kwargs)
        context = self.process_context
        self.driver = None
        self.params = ParameterHandler(self, NODE_PARAMETERS, self._rebuild)
        p = self.params.values
        # The hand acts on the translations x y z (the first three joints).
        self._state_layout = graph_layouts(p['axes']).joint_states
        self.mode = p['timing_mode']
        self._now_ns = clock_ns(self)
        self.dt_s = p['control_period_s']
        self.dt_ns = int(round(self.dt_s * 1e9))
        self.frame_id = p['frame_id']
        self._layout = WrenchLayout(self.frame_id)
        self.operator = None
        self.netft = p['source'] == 'netft'
        if self.netft and self.mode != 'realtime':
            raise StartupError('force_sensor: source netft needs timing_mode realtime (a real'
                               ' sensor has no simulated clock)')
        try:
            if self.netft:
                self.source = None
            elif p['source'] == 'scenario':
                operator = load_operator(p['scenario_file'], self.dt_s)
                self.source = operator.scenario
                if operator.closed_loop:
                    self.operator = operator
            else:
                if not p['bag_path']:
                    raise ValueError("parameter 'bag_path': must be set for source: bag")
                self.source = _BagSource(read_bag_wrenches(p['bag_path'], p['bag_topic']))
            if p['source'] == 'scenario' and self.mode == 'realtime':
                # Every block of the run (and one past its end) evaluated now, not
                # in a control period at its first sample (Scenario.prefetch).
                self.source.prefetch(self.dt_s, min(
                    self.source.num_samples(self.dt_s) + BLOCK_SIZE, PREFETCH_MAX_SAMPLES))
            # What the sensor reads of each sample (docs/design.md, "The force
            # sensor model"); with the inertial force on, samples follow the drive.
            self.sensor = make_sensor_model(p)
        except (ScenarioError, ValueError) as exc:
            raise StartupError(f'force_sensor: {exc}') from None
        if self.netft and not self.sensor.ideal:
            self.log.warning('netft: the simulated sensor effects (bias, drift, bandwidth,'
                             ' inertial_*) do not apply to a real sensor: ignored')
        elif self.operator is None and self.sensor.needs_motion:
            self.operator = ScriptedOperator(self.source, self.dt_s)
        self._drive_velocity = None
        qos = qos_profile(self.mode)
        sub_qos = qos_profile(self.mode, subscription=True)
        self.pub = context.publisher(self, WrenchStamped, topics.WRENCH, qos)
        self.next_k = 0
        self.started = False
        self.schedule = TickSchedule(self.dt_ns)
        self.bad_messages = 0
        self._drive_state = None
        self._state_stamp = None
        if self.operator is not None or self.netft:
            context.subscribe(self, JointState, topics.JOINT_STATES, self._on_drive_state,
                              sub_qos, raw=True)
        try:
            ends = parse_endpoints(p['start_barrier'])
        except ValueError as exc:
            raise StartupError(f'force_sensor: {exc}') from None
        #: The timing mode's driver: it wires the timers and subscriptions
        #: that decide when :meth:`publish_sample` runs.
        if self.netft:
            try:
                client = make_netft_client(p)
            except OSError as exc:
                raise StartupError(f"force_sensor: netft: {p['netft.address']}:"
                                   f"{p['netft.port']}: {exc.strerror}") from None
            except ValueError as exc:
                raise StartupError(str(exc)) from None
            self.driver = NetFTSampling(self, ends, client)
        else:
            self.driver = DRIVERS[self.mode](self, ends, sub_qos)
        self.create_service(Trigger, '~/zero', self._on_zero)
        Diagnostics(self, self._health, context=context)

    @property
    def num_samples(self):
        """Samples of the scenario (or bag); None for a Net F/T."""
        return None if self.source is None else self.source.num_samples(self.dt_s)

    @property
    def missed_ticks(self):
        """Realtime: samples published a period or more after their deadline."""
        return self.schedule.late_ticks

    def publish_sample(self, k, t_ns):
        """Publish sample ``k`` stamped ``t_ns``: the node's one step."""
        if self.operator is None:
            wrench = self.source.sample_list(k, self.dt_s)
        else:
            wrench = self.operator.sample(k, k * self.dt_s, *self._drive_state).tolist()
        # Lists, not arrays: an ideal sensor's reading takes no numpy call
        # (docs/results.md, "The sensor's sample as a list").
        wrench = self.sensor.step_values(wrench, self._drive_velocity)
        self.pub.publish(self._layout.encode(t_ns, wrench))

    def _on_drive_state(self, data):
        try:
            t_ns, (x_d, v_d) = self._state_layout.decode_all(data)
        except CdrError:
            self.bad_messages += 1
            return
        self._drive_state = (x_d[:3], v_d[:3])
        self._drive_velocity = v_d
        self._state_stamp = t_ns
        self.driver.drive_state_arrived(t_ns)

    def _rebuild(self, values, changed):
        # Only watchdog.timeout_s may change live: the Net F/T's age bound follows it.
        if isinstance(self.driver, NetFTSampling):
            self.driver.client.max_age_ns = int(round(values['watchdog.timeout_s'] * 1e9))

    def _on_zero(self, request, response):
        if self.netft:
            # The sensor's own bias; refused while the chisel moves, as the tare.
            response.success, response.message = self.driver.bias()
        else:
            # Zeroing over the last tare.window_samples samples; refused unless at rest.
            result = self.sensor.tare(self.params.values['tare.window_samples'])
            response.success, response.message = result.success, result.message
        self.log.info(response.message)
        return response

    def _health(self):
        values = {'mode': self.mode, 'samples': self.next_k,
                  'scenario_samples': self.num_samples, 'missed_ticks': self.missed_ticks,
                  'closed_loop': self.operator is not None, 'bad_messages': self.bad_messages}
        if self.netft:
            level, message = self.driver.health(values)
            return level, message, values
        level = DiagnosticStatus.OK if self.started else DiagnosticStatus.WARN
        return level, 'ok' if self.started else 'waiting to start', values

    def destroy_node(self):
        """Stop the Net F/T's stream (``source: netft``), then destroy the node."""
        if isinstance(self.driver, NetFTSampling):
            self.driver.close()
        return super().destroy_node()


class RealtimeSampling:
    """Realtime: a loop timer at the control rate publishes the samples due.

    Sampling starts once the start barrier is met (and, with a hand, the first
    drive state is in); sample ``k`` is stamped with its absolute deadline and
    ticks the timer woke too late for are caught up.
    """

    def __init__(self, node, ends, sub_qos):
        self._node = node
        self.barrier = GraphBarrier(node, ends, node.params.values['start_delay_s'],
                                    context=node.process_context)
        self._timer = node.process_context.create_timer(node, node.dt_s, self._tick, order=1)

    def drive_state_arrived(self, t_ns):
        """Do nothing: each tick samples the operator with the newest drive state."""

    def _tick(self):
        node = self._node
        if not node.started:
            if not self.barrier.ready() or (node.operator is not None
                                            and node._drive_state is None):
                return
            node.started = True
            # Sample 0 at this timer call's deadline: later calls then land on
            # the schedule's deadlines.
            node.schedule.start(self._timer.current_deadline_ns(node._now_ns()))
            node.log.info('realtime: sampling started')
        schedule = node.schedule
        for k in schedule.due(node._now_ns()):
            node.publish_sample(k, schedule.time_of(k))
        node.next_k = schedule.next_k


class LockstepSampling:
    """Lock-step: sample ``k`` once ``/clock`` reaches ``k - lookahead_samples``.

    With a hand, sample ``k`` follows drive state ``k`` instead (the
    simulator's order). Nothing is published before the wrench publisher is
    matched with the barrier's readers (a volatile sample sent earlier would
    not reach them).
    """

    def __init__(self, node, ends, sub_qos):
        self._node = node
        # Also with a hand: the graph's start barrier counts this subscription.
        node.process_context.subscribe(node, Clock, topics.CLOCK, self._on_clock, sub_qos)
        self.barrier = GraphBarrier(node, ends, 0.0, publishers=(node.pub,),
                                    context=node.process_context)
        self._clock_step = None
        self._matched = False
        # Steady clock: sim time stands still until the ring runs.
        self._match_timer = node.create_timer(
            0.01, self._publish_when_matched, clock=RosClock(clock_type=ClockType.STEADY_TIME))

    def drive_state_arrived(self, t_ns):
        """Publish the sample of drive state ``t_ns`` (a hand), once matched."""
        if self._matched:
            self._publish_for_state(t_ns)

    def _publish_for_state(self, t_ns):
        # Sample k from drive state k, in order, as the simulator takes it.
        node = self._node
        if t_ns == node.next_k * node.dt_ns:
            node.publish_sample(node.next_k, t_ns)
            node.next_k += 1
            node.started = True

    def _publish_when_matched(self):
        node = self._node
        if not self._matched and self.barrier.ready():
            self._matched = True
            self._match_timer.cancel()
            if node.operator is not None and node._drive_state is not None:
                self._publish_for_state(node._state_stamp)
            elif self._clock_step is not None:
                self._send_ahead(self._clock_step)

    def _on_clock(self, msg):
        node = self._node
        if node.operator is not None:
            return  # a hand's samples follow the drive's states instead
        self._clock_step = ns_from_stamp(msg.clock) // node.dt_ns
        if self._matched:
            self._send_ahead(self._clock_step)

    def _send_ahead(self, step):
        node = self._node
        last = step + node.params.values['lookahead_samples']
        while node.next_k <= last:
            node.publish_sample(node.next_k, node.next_k * node.dt_ns)
            node.next_k += 1
        node.started = True


#: The driver of each timing mode.
DRIVERS = {'realtime': RealtimeSampling, 'lockstep': LockstepSampling}


def main(args=None):
    """Run the ``force_sensor`` node (``ros2 run chisel_force_sensor force_sensor``)."""
    return process.main(ForceSensorNode, args=args, name='force_sensor')


if __name__ == '__main__':
    raise SystemExit(main())
