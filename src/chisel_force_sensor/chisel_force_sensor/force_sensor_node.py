"""The ``force_sensor`` node: a simulated 6-axis sensor publishing ``WrenchStamped``.

Sample ``k`` is the scenario's sample ``k`` (or the ``k``-th wrench recorded in
a bag, ``source: bag``); it depends on ``k`` alone.

realtime
    A wall timer at the control rate. Sampling starts once the graph's
    endpoints are discovered (``start_barrier``) and ``start_delay_s`` has
    passed; sample ``k`` is stamped ``t_start + k dt`` and ticks the timer
    missed are caught up (and counted), so the operator's script keeps real
    time.
lockstep
    Sample ``k`` is published, stamped ``t_k = k dt``, as soon as the drive's
    ``/clock`` reaches step ``k - lookahead_samples``.
"""

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from chisel_common import ros, topics
from chisel_common.messages import ns_from_stamp, wrench_msg
from chisel_common.params import ParamSpec

from .parameters import FORCE_SENSOR_PARAMETERS
from .recorded import read_bag_wrenches
from .scenario import Scenario, ScenarioError

__all__ = ['ForceSensorNode', 'main']

NODE_PARAMETERS = FORCE_SENSOR_PARAMETERS + (
    ParamSpec('start_barrier', 'none',
              "Realtime mode: endpoints to wait for before the first sample: 'none',"
              " 'graph', 'graph+recorder' or 'topic=pubs/subs,...'.", read_only=True),
)


class _BagSource:
    """Sample ``k`` = the ``k``-th recorded wrench; zero after the end (let go)."""

    def __init__(self, rows):
        self._rows = rows

    def sample(self, k, dt_s):
        return self._rows[k].copy() if k < len(self._rows) else np.zeros(6)

    def num_samples(self, dt_s):
        return len(self._rows)


class ForceSensorNode(Node):
    """Publishes scripted or replayed wrench samples."""

    def __init__(self, **kwargs):
        super().__init__('force_sensor', namespace=kwargs.pop('namespace', ros.NAMESPACE),
                         **kwargs)
        self.params = ros.ParameterHandler(self, NODE_PARAMETERS, lambda values, changed: None)
        p = self.params.values
        self.mode = p['timing_mode']
        self.dt_s = p['control_period_s']
        self.dt_ns = int(round(self.dt_s * 1e9))
        self.frame_id = p['frame_id']
        try:
            if p['source'] == 'scenario':
                self.source = Scenario.from_yaml(p['scenario_file'])
            else:
                if not p['bag_path']:
                    raise ValueError("parameter 'bag_path': must be set for source: bag")
                self.source = _BagSource(read_bag_wrenches(p['bag_path'], p['bag_topic']))
        except (ScenarioError, ValueError) as exc:
            raise ros.StartupError(f'force_sensor: {exc}') from None
        qos = ros.qos_profile(self.mode)
        sub_qos = ros.qos_profile(self.mode, subscription=True)
        self.pub = self.create_publisher(WrenchStamped, topics.WRENCH, qos)
        self.next_k = 0
        self.missed_ticks = 0
        self.started = False
        if self.mode == 'lockstep':
            self.create_subscription(Clock, topics.CLOCK, self._on_clock, sub_qos)
        else:
            try:
                ends = ros.parse_endpoints(p['start_barrier'])
            except ValueError as exc:
                raise ros.StartupError(f'force_sensor: {exc}') from None
            self.barrier = ros.GraphBarrier(self, ends, p['start_delay_s'])
            self._t0_ns = None
            self.create_timer(self.dt_s, self._tick)
        ros.Diagnostics(self, self._health)

    @property
    def num_samples(self):
        """Samples of the scenario (or bag)."""
        return self.source.num_samples(self.dt_s)

    def _publish(self, k, t_ns):
        self.pub.publish(wrench_msg(t_ns, self.source.sample(k, self.dt_s), self.frame_id))

    def _on_clock(self, msg):
        step = ns_from_stamp(msg.clock) // self.dt_ns
        last = step + self.params.values['lookahead_samples']
        while self.next_k <= last:
            self._publish(self.next_k, self.next_k * self.dt_ns)
            self.next_k += 1
        self.started = True

    def _tick(self):
        if not self.started:
            if not self.barrier.ready():
                return
            self.started = True
            self._t0_ns = self.get_clock().now().nanoseconds
            self.get_logger().info('realtime: sampling started')
        now = self.get_clock().now().nanoseconds
        due = (now - self._t0_ns) // self.dt_ns + 1
        self.missed_ticks += max(0, due - self.next_k - 1)
        while self.next_k < due:
            self._publish(self.next_k, self._t0_ns + self.next_k * self.dt_ns)
            self.next_k += 1

    def _health(self):
        values = {'mode': self.mode, 'samples': self.next_k,
                  'scenario_samples': self.num_samples, 'missed_ticks': self.missed_ticks}
        level = DiagnosticStatus.OK if self.started else DiagnosticStatus.WARN
        return level, 'ok' if self.started else 'waiting to start', values


def main(args=None):
    """Run the ``force_sensor`` node (``ros2 run chisel_force_sensor force_sensor``)."""
    return ros.main(ForceSensorNode, args=args, name='force_sensor')


if __name__ == '__main__':
    raise SystemExit(main())
