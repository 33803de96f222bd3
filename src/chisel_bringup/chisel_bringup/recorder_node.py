"""The ``recorder`` node: records graph topics to a rosbag2 MCAP bag.

Subscribes with ``raw=True`` (no decode), writes with :class:`BagWriter`;
``log_time`` is the receive time on the node's clock. A topic is added to the
bag on its first message, with the offered QoS and RIHS01 type hash of its
publishers (``get_publishers_info_by_topic``). The bag is finalized on
SIGINT/SIGTERM, or by itself after ``stop_after_cycles`` cycles.
"""

import time

from rclpy.node import Node

from chisel_common import ros, topics
from chisel_common.messages import message_class
from chisel_common.params import ParamSpec

from .bag import BagWriter

__all__ = ['RecorderNode', 'main']

RECORDER_PARAMETERS = (
    ParamSpec('output_dir', 'bag', 'Bag directory to create (must not exist or be empty).',
              read_only=True),
    ParamSpec('topics', '',
              'Comma-separated topics to record; empty: the six graph topics, /diagnostics'
              ' and, in lockstep, /clock.', read_only=True),
    ParamSpec('timing_mode', 'realtime', 'QoS of the graph to match.',
              choices=('realtime', 'lockstep'), read_only=True),
    ParamSpec('stop_after_cycles', 0,
              'Finalize and exit once every signal topic (lockstep) or the wrench topic'
              ' (realtime, then after stop_linger_s) has this many messages; 0: never.',
              min=0, max=10**9, read_only=True),
    ParamSpec('custom_data', '',
              "Run facts for the bag's custom_data, 'key=value;key=value' (chisel graph"
              ' writes the controller, scenario and model facts analysis reads).',
              read_only=True),
    ParamSpec('stop_linger_s', 0.1,
              'Realtime mode: keep recording this long after the last cycle [s].',
              min=0.0, max=60.0, read_only=True),
)


class RecorderNode(Node):
    """Writes every message of the recorded topics to one bag."""

    def __init__(self, **kwargs):
        super().__init__('recorder', namespace=kwargs.pop('namespace', ros.NAMESPACE),
                         **kwargs)
        self.params = ros.ParameterHandler(self, RECORDER_PARAMETERS, lambda v, c: None)
        p = self.params.values
        self.mode = p['timing_mode']
        names = [t.strip() for t in p['topics'].split(',') if t.strip()]
        if not names:
            names = list(topics.GRAPH_TOPICS) + [topics.DIAGNOSTICS]
            if self.mode == 'lockstep':
                names.append(topics.CLOCK)
        unknown = [t for t in names if t not in topics.TOPIC_TYPES]
        if unknown:
            raise ros.StartupError(f"recorder: parameter 'topics': no known type for {unknown}")
        custom = {}
        for item in filter(None, (i.strip() for i in p['custom_data'].split(';'))):
            key, sep, value = item.partition('=')
            if not sep or not key:
                raise ros.StartupError(f"recorder: parameter 'custom_data': expected"
                                       f" 'key=value;...', got {item!r}")
            custom[key.strip()] = value.strip()
        try:
            self.writer = BagWriter(p['output_dir'], custom_data=custom)
        except (ValueError, OSError) as exc:
            raise ros.StartupError(f"recorder: parameter 'output_dir': {exc}") from None
        qos = ros.lockstep_qos() if self.mode == 'lockstep' else ros.realtime_qos(depth=1000)
        self.counts = {t: 0 for t in names}
        self.write_errors = 0
        self._added = set()
        self.done = False
        self._stop_at = None
        self._stop_after = p['stop_after_cycles']
        for topic in names:
            # /diagnostics publishers use the default QoS; keep-last 100 suffices.
            topic_qos = ros.realtime_qos() if topic == topics.DIAGNOSTICS else qos
            self.create_subscription(message_class(topics.TOPIC_TYPES[topic]), topic,
                                     self._callback(topic), topic_qos, raw=True)

    def _callback(self, topic):
        def on_message(data):
            now = self.get_clock().now().nanoseconds
            try:
                if topic not in self._added:
                    self._add_topic(topic)
                self.writer.write(topic, data, now)
            except OSError as exc:  # BagError: disk full, file gone...
                # The recorder is off the control path: it reports and drops,
                # the graph keeps running.
                self.write_errors += 1
                self.get_logger().error(f'cannot record {topic}: {exc}',
                                        throttle_duration_sec=5.0)
                return
            self.counts[topic] += 1
            if self._stop_after:
                self._check_stop()
        return on_message

    def _add_topic(self, topic):
        infos = self.get_publishers_info_by_topic(topic)
        profiles = [i.qos_profile for i in infos] or None
        hashes = [str(i.topic_type_hash) for i in infos if i.topic_type_hash]
        type_hash = hashes[0] if hashes and hashes[0].startswith('RIHS01_') else None
        self.writer.add_topic(topic, topics.TOPIC_TYPES[topic], qos_profiles=profiles,
                              type_hash=type_hash)
        self._added.add(topic)

    def _check_stop(self):
        n = self._stop_after
        if self.mode == 'lockstep':
            if all(self.counts.get(t, n) >= n for t in topics.GRAPH_TOPICS):
                self.done = True
            return
        if self._stop_at is None and self.counts.get(topics.WRENCH, 0) >= n:
            self._stop_at = time.monotonic() + self.params.values['stop_linger_s']
        if self._stop_at is not None and time.monotonic() >= self._stop_at:
            self.done = True

    def close(self):
        """Finalize the bag (idempotent)."""
        self.writer.close()
        self.get_logger().info(f'bag finalized: {self.writer.bag_dir} '
                               f'({self.writer.message_count} messages)')


def main(args=None):
    """Run the ``recorder`` node (``ros2 run chisel_bringup recorder``)."""
    return ros.main(RecorderNode, args=args, name='recorder')


if __name__ == '__main__':
    raise SystemExit(main())
