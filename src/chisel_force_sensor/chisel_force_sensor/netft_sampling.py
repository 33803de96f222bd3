"""The force sensor node's driver for ``source: netft``: a real ATI Net F/T, realtime only.

A loop timer at the control rate drains the sensor's RDT stream
(:class:`~chisel_force_sensor.netft.NetFTClient`) and publishes one wrench per
period: the newest record, stamped with the tick's deadline. A record received
longer ago than ``watchdog.timeout_s``, one whose status word has a bit of
``netft.status_mask`` set, and no record at all are not published (counted per
reason): the virtual model then computes nothing, and the controller's watchdog
commands zero, so the drive halts on a silent or failing sensor exactly as on a
dead sensor node (docs/design.md, "The Net F/T source").
"""

from collections import deque

from diagnostic_msgs.msg import DiagnosticStatus

from chisel_common.graph_endpoints import GraphBarrier

from .sensor_model import motion_refusal

__all__ = ['NetFTSampling']


class NetFTSampling:
    """Realtime: one wrench per tick from the newest Net F/T record.

    Parameters
    ----------
    node : ForceSensorNode
    ends : list
        The start barrier's endpoints.
    client : NetFTClient
    """

    def __init__(self, node, ends, client):
        self._node = node
        self.client = client
        p = node.params.values
        self.barrier = GraphBarrier(node, ends, p['start_delay_s'], context=node.process_context)
        self._answer_timeout_ns = int(p['netft.answer_timeout_s'] * 1e9)
        self._velocities = deque(maxlen=p['tare.window_samples'])
        self._requested_ns = None
        self._silence_reported = False
        self.published = 0
        self._timer = node.process_context.create_timer(node, node.dt_s, self._tick, order=1)

    def drive_state_arrived(self, t_ns):
        """Keep the drive's velocity: the bias is refused while the chisel moves."""
        self._velocities.append(self._node._drive_velocity)

    def _tick(self):
        node = self._node
        now = node._now_ns()
        client = self.client
        if client.poll(now):
            self._silence_reported = False
        if not node.started:
            if not self.barrier.ready():
                return
            node.started = True
            node.schedule.start(self._timer.current_deadline_ns(now))
            client.start()
            self._requested_ns = now
            node.log.info(f'netft: streaming requested from {client.peer}')
        self._watch_silence(now)
        due = node.schedule.due(now)
        node.next_k = node.schedule.next_k
        if not due:
            return
        sample = client.sample(now)
        if sample.wrench is None:
            return
        node.pub.publish(node._layout.encode(node.schedule.time_of(due[-1]), sample.wrench))
        self.published += 1

    def _watch_silence(self, now):
        # No record for answer_timeout_s: one line naming the sensor, and the
        # start request again (a sensor powered up late, or a lost request).
        client = self.client
        last = client.newest_rx_ns if client.newest_rx_ns is not None else self._requested_ns
        if now - last < self._answer_timeout_ns or now - self._requested_ns < \
                self._answer_timeout_ns:
            return
        if not self._silence_reported:
            what = ('never answered' if client.newest is None
                    else f'sent nothing for {(now - last) * 1e-9:.1f} s')
            self._node.log.error(
                f'netft: the Net F/T at {client.peer} {what}; no wrench is published, the'
                " controller's watchdog holds the drive")
            self._silence_reported = True
        client.start()
        self._requested_ns = now

    def bias(self):
        """Send the bias command unless the chisel moves; return ``(success, message)``."""
        p = self._node.params.values
        refusal = motion_refusal(list(self._velocities), p['tare.max_speed_m_s'],
                                 p['tare.max_rate_rad_s']) if self._velocities else None
        if refusal is not None:
            return False, f'bias refused: {refusal}'
        if not self.client.bias():
            return False, f'bias: the request to {self.client.peer} could not be sent'
        return True, f'bias command sent to the Net F/T at {self.client.peer}'

    def close(self):
        """Ask the sensor to stop streaming and close the socket."""
        self.client.stop()
        self.client.close()

    def health(self, values):
        """Add the stream's counts to ``values``; return ``(level, message)``."""
        client = self.client
        now = self._node._now_ns()
        age = client.age_ns(now)
        record = client.newest
        values.update({
            'netft': client.peer, 'published': self.published, 'records': client.records,
            'lost': client.lost, 'reordered': client.reordered, 'duplicates': client.duplicates,
            'malformed': client.malformed,
            'send_errors': client.send_errors,
            'status': 'none' if record is None else f'0x{record.status:08x}',
            'record_age_ms': 'none' if age is None else age * 1e-6,
            **{f'rejected_{k.replace(" ", "_")}': v for k, v in client.rejected.items()}})
        if not self._node.started:
            return DiagnosticStatus.WARN, 'waiting to start'
        if record is None:
            return DiagnosticStatus.ERROR, f'no record from the Net F/T at {client.peer}'
        if age > client.max_age_ns:
            return DiagnosticStatus.ERROR, f'Net F/T silent for {age * 1e-6:.0f} ms'
        if record.status & client.status_mask:
            return DiagnosticStatus.ERROR, f'Net F/T status 0x{record.status:08x}'
        return DiagnosticStatus.OK, 'ok'
