"""A Net F/T as the force sensor: ``chisel netft-sim`` and the graph, real processes over DDS.

The simulator streams RDT on loopback; the force sensor (``source: netft``)
publishes its records, and a tare call biases it. A sensor that falls silent
stops the drive through the controller's watchdog; one that never answers is
reported in one line and nothing is published. docs/design.md, *The Net F/T
source*.
"""

import re
import socket
import struct
import subprocess
import time

import numpy as np
import pytest
import yaml

from chisel_common import topics
from chisel_common.testing import free_udp_port

from conftest import CONFIG, WORKSPACE, stop_process

#: The test process judges the graph's timing from what it receives: run alone
#: (``make test`` runs these after the others, one at a time; conftest.py).
pytestmark = pytest.mark.serial

COUNTS_PER_FORCE = 2_000_000.0
COUNTS_PER_TORQUE = 500_000.0
#: The summary line ``chisel netft-sim`` prints when it stops.
SIM_TALLY = re.compile(r'(\d+) records sent \(last sequence (\d+), (\d+) dropped,'
                       r' (\d+) sent late\)')


def _chisel():
    from chisel_bringup.graph import executable
    return executable('chisel_cli', 'chisel')


class NetFT:
    """``chisel netft-sim`` as a process, started and waited for."""

    def __init__(self, tmp_path, *args):
        self.port = free_udp_port()
        self.log = tmp_path / 'netft_sim.log'
        self.proc = subprocess.Popen(
            [_chisel(), 'netft-sim', '--port', str(self.port),
             '--counts-per-force', str(COUNTS_PER_FORCE),
             '--counts-per-torque', str(COUNTS_PER_TORQUE), *args],
            stdout=open(self.log, 'w'), stderr=subprocess.STDOUT, cwd=WORKSPACE)
        deadline = time.monotonic() + 30.0
        while 'RDT on' not in self.log.read_text():
            assert self.proc.poll() is None, self.log.read_text()
            assert time.monotonic() < deadline, 'netft-sim did not start'
            time.sleep(0.05)


class Graph:
    """Node processes with the config and a ``source: netft`` override; stopped at the end."""

    def __init__(self, tmp_path, port, **sensor):
        self.tmp_path = tmp_path
        self.overrides = tmp_path / 'overrides.yaml'
        self.overrides.write_text(yaml.safe_dump({
            '/**': {'ros__parameters': {'timing_mode': 'realtime'}},
            '/chisel/force_sensor': {'ros__parameters': {
                'source': 'netft', 'netft.address': '127.0.0.1', 'netft.port': port,
                'netft.counts_per_force': COUNTS_PER_FORCE,
                'netft.counts_per_torque': COUNTS_PER_TORQUE, **sensor}}}))
        self.procs = []

    def start(self, name, *nodes):
        from chisel_bringup.graph import executable
        from conftest import EXECUTABLES
        args = [executable(*EXECUTABLES[name])]
        if nodes:
            args += ['--nodes', ','.join(nodes)]
        args += ['--ros-args', '--params-file', str(CONFIG), '--params-file',
                 str(self.overrides)]
        log = self.tmp_path / f'{name}.log'
        self.procs.append(subprocess.Popen(args, cwd=WORKSPACE, stdout=open(log, 'w'),
                                           stderr=subprocess.STDOUT))
        return log

    def stop(self):
        for proc in self.procs:
            stop_process(proc)


class Observer:
    """Wrenches, drive joint states (raw bytes, decoded when asked), diagnostics."""

    def __init__(self):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import WrenchStamped
        from rclpy.experimental import EventsExecutor
        from sensor_msgs.msg import JointState

        from chisel_common.qos import realtime_qos
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('netft_test', context=self.context)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.wrenches, self._states, self.values = [], [], {}
        qos = realtime_qos(1000)
        sub = self.node.create_subscription
        sub(WrenchStamped, topics.WRENCH, self.wrenches.append, qos, raw=True)
        sub(JointState, topics.JOINT_STATES, self._states.append, qos, raw=True)
        sub(DiagnosticArray, topics.DIAGNOSTICS, self._on_diag, 50)

    def close(self):
        import rclpy
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def _on_diag(self, msg):
        for s in msg.status:
            self.values[s.hardware_id] = dict({kv.key: kv.value for kv in s.values},
                                              _message=s.message)

    def sensor(self):
        return self.values.get('/chisel/force_sensor', {})

    def speeds(self, last=200):
        """Drive speed [m/s] (x y z) of the last joint states received."""
        from chisel_common.wire import graph_layouts
        layout = graph_layouts(3).joint_states
        return [float(np.linalg.norm(layout.decode(d, 'velocity', topics.AXES)[1]))
                for d in self._states[-last:]]

    def spin(self, seconds, until):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)
            if until():
                return True
        return until()

    def zero(self):
        from std_srvs.srv import Trigger
        client = self.node.create_client(Trigger, '/chisel/force_sensor/zero')
        assert client.wait_for_service(timeout_sec=20.0)
        future = client.call_async(Trigger.Request())
        assert self.spin(10.0, future.done)
        return future.result()


@pytest.fixture
def observer():
    obs = Observer()
    try:
        yield obs
    finally:
        obs.close()


def _number(text):
    try:
        return float(text)
    except (TypeError, ValueError):
        return 0.0


def _udp_receive_buffer_errors():
    """The kernel's count of UDP datagrams dropped for a full socket buffer (/proc/net/snmp)."""
    rows = [line.split() for line in open('/proc/net/snmp') if line.startswith('Udp:')]
    return int(rows[1][rows[0].index('RcvbufErrors')])


def _as_list(data):
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import deserialize_message
    w = deserialize_message(data, WrenchStamped).wrench
    return [w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z]


def test_the_sensor_publishes_the_records_and_a_tare_biases_them(tmp_path, observer):
    wrench = [1.234567, -0.5, 12.0, 0.25, -0.031, 0.0005]
    overflowed_before = _udp_receive_buffer_errors()
    sim = NetFT(tmp_path, '--wrench', *map(str, wrench), '--drop', '0.02', '--reorder', '0.02')
    graph = Graph(tmp_path, sim.port)
    try:
        graph.start('force_sensor')
        # The counts the simulator sends (nearest integer), over the calibration's counts.
        scale = [COUNTS_PER_FORCE] * 3 + [COUNTS_PER_TORQUE] * 3
        expected = [round(w * s) / s for w, s in zip(wrench, scale)]
        assert observer.spin(30.0, lambda: len(observer.wrenches) > 100)
        assert _as_list(observer.wrenches[-1]) == expected
        assert observer.spin(10.0, lambda: int(observer.sensor().get('lost', 0)) > 0
                             and int(observer.sensor().get('reordered', 0)) > 0)
        assert observer.sensor()['status'] == '0x00000000'
        assert observer.sensor()['malformed'] == '0'
        # No drive runs: nothing moves, the bias is sent.
        result = observer.zero()
        assert result.success, result.message
        assert sim.port and '127.0.0.1' in result.message
        n = len(observer.wrenches)
        assert observer.spin(10.0, lambda: len(observer.wrenches) > n + 50
                             and _as_list(observer.wrenches[-1]) == [0.0] * 6)
        # The node's counts against the simulator's own tally, once it has stopped.
        stop_process(sim.proc)
        tally = SIM_TALLY.search(sim.log.read_text())
        assert tally, sim.log.read_text()
        sent, last, dropped, late = map(int, tally.groups())
        # Every datagram sent arrives on loopback unless the kernel dropped it for
        # a full receive buffer (a loaded machine's stall; counted in
        # /proc/net/snmp), and the simulator's tally may miss the one record it
        # sent as the stop signal arrived (seen: 278 received, 277 tallied).

        def received():
            return int(observer.sensor().get('records', 0))

        def kernel_drops():
            return _udp_receive_buffer_errors() - overflowed_before

        assert observer.spin(10.0, lambda: sent - kernel_drops() <= received() <= sent + 1), \
            (observer.sensor(), tally.group(0))
        time.sleep(0.2)   # the diagnostics of the last drain
        records = received()
        print(f'netft-sim: {tally.group(0)}; node: {observer.sensor()};'
              f' kernel drops on the host: {kernel_drops()}')
        assert sent - kernel_drops() <= records <= sent + 1
        assert int(observer.sensor()['lost']) in (last - records, last - sent,
                                                  last + 1 - records)
        assert int(observer.sensor()['duplicates']) == 0
        assert dropped >= last - sent > 0 and late > 0
        assert int(observer.sensor()['reordered']) <= late + 1
    finally:
        graph.stop()
        stop_process(sim.proc)


class PlayedSensor:
    """The test plays the Net F/T with a plain UDP socket: a scripted stream at 1 kHz.

    The stream is records 1..n of ``counts``, with every ``skip``-th sequence number
    left out, every ``swap``-th record sent after its successor and a malformed
    datagram (0, 35, 37 bytes, a request's 8) after every ``bad``-th; the requests
    the node sends are kept.
    """

    BAD = (b'', bytes(35), bytes(37), struct.pack('>HHI', 0x1234, 0x0002, 0))

    def __init__(self, n, counts, skip=97, swap=89, bad=50):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(('127.0.0.1', 0))
        self.port = self.sock.getsockname()[1]
        self.requests = []
        self.datagrams, self.lost, self.late, self.malformed = [], 0, 0, 0
        seqs = [k for k in range(1, n + 1) if k % skip]
        self.lost = n - len(seqs) - (0 if n % skip else 1)  # a skipped last one is no gap
        i = 0
        while i < len(seqs):
            if seqs[i] % swap == 0 and i + 1 < len(seqs):
                order = [seqs[i + 1], seqs[i]]
                self.late += 1
                i += 2
            else:
                order = [seqs[i]]
                i += 1
            for seq in order:
                self.datagrams.append(struct.pack('>IIIiiiiii', seq, seq, 0, *counts))
                if seq % bad == 0:
                    self.datagrams.append(self.BAD[self.malformed % len(self.BAD)])
                    self.malformed += 1
        self.records = len(self.datagrams) - self.malformed

    def wait_for_start(self, timeout_s=30.0):
        """Wait for the node's first request: the stream goes to where it came from.

        A port picked by the kernel may be one that DDS discovery sends to (RTPS
        datagrams of some domain on this host): what is not an RDT request is skipped.
        """
        deadline = time.monotonic() + timeout_s
        while True:
            self.sock.settimeout(max(0.01, deadline - time.monotonic()))
            data, peer = self.sock.recvfrom(2048)
            if len(data) == 8 and data[:2] == b'\x12\x34':
                self.peer = peer
                self.requests.append(struct.unpack('>HHI', data))
                return

    def stream(self):
        """Send the datagrams one a millisecond; keep the requests that arrive meanwhile."""
        self.sock.setblocking(False)
        t0 = time.monotonic()
        for i, data in enumerate(self.datagrams):
            time.sleep(max(0.0, t0 + i * 0.001 - time.monotonic()))
            self.sock.sendto(data, self.peer)
            try:
                data, peer = self.sock.recvfrom(2048)
            except BlockingIOError:
                continue
            if peer == self.peer and len(data) == 8:
                self.requests.append(struct.unpack('>HHI', data))


def test_malformed_late_and_lost_records_are_counted_and_dropped(tmp_path, observer):
    import threading
    counts = (1_234_567, -7, 2_000_001, 123_457, -1, 499_999)
    sensor = PlayedSensor(4000, counts)
    graph = Graph(tmp_path, sensor.port)
    try:
        log = graph.start('force_sensor')
        sensor.wait_for_start()
        assert sensor.requests == [(0x1234, 0x0002, 0)]
        thread = threading.Thread(target=sensor.stream)
        thread.start()
        try:
            assert observer.spin(20.0, lambda: len(observer.wrenches) > 200)
            result = observer.zero()  # the tare service sends the sensor's bias command
        finally:
            thread.join()
        assert result.success, result.message
        assert (0x1234, 0x0042, 0) in sensor.requests, sensor.requests
        scale = [COUNTS_PER_FORCE] * 3 + [COUNTS_PER_TORQUE] * 3
        assert _as_list(observer.wrenches[-1]) == [c / s for c, s in zip(counts, scale)]
        assert observer.spin(10.0, lambda: int(observer.sensor().get('records', 0))
                             == sensor.records), observer.sensor()
        values = observer.sensor()
        print(f'played: {sensor.records} records, {sensor.lost} left out, {sensor.late} late,'
              f' {sensor.malformed} malformed; node: {values}')
        assert (int(values['lost']), int(values['reordered']), int(values['duplicates']),
                int(values['malformed'])) == (sensor.lost, sensor.late, 0, sensor.malformed)
        assert graph.procs[0].poll() is None and 'Traceback' not in log.read_text()
    finally:
        graph.stop()
        sensor.sock.close()


def test_a_silent_sensor_stops_the_drive(tmp_path, observer):
    # In air on x: 0.4 N moves the chisel at up to 20 mm/s (c = 20 N s/m), so
    # it is still far from the workspace walls when the sensor falls silent.
    sim = NetFT(tmp_path, '--wrench', '0.4', '0', '0', '0', '0', '0', '--silent-after', '5')
    graph = Graph(tmp_path, sim.port)
    try:
        log = graph.start('container', 'force_sensor', 'virtual_model', 'admittance',
                          'drive_sim')
        assert observer.spin(40.0, lambda: any(v > 0.005 for v in observer.speeds(50))), \
            log.read_text()
        # Silent for a second: no wrench published, the controller's watchdog commands zero.
        assert observer.spin(20.0, lambda: _number(observer.sensor().get('record_age_ms'))
                             > 1000.0), observer.sensor()
        assert observer.sensor()['_message'].startswith('Net F/T silent')
        n = len(observer.wrenches)
        observer.spin(0.5, lambda: False)
        assert len(observer.wrenches) == n
        assert observer.spin(10.0, lambda: len(observer.speeds()) == 200
                             and max(observer.speeds()) < 1e-4)
        admittance = observer.values['/chisel/admittance']
        print(f'silent sensor: admittance {admittance}')
        assert int(admittance['watchdog_trips']) >= 1, admittance
        assert re.search(r'sent nothing for', log.read_text())
    finally:
        graph.stop()
        stop_process(sim.proc)


def test_a_sensor_that_never_answers_is_one_line_and_no_wrench(tmp_path, observer):
    graph = Graph(tmp_path, free_udp_port())
    try:
        log = graph.start('force_sensor')
        assert observer.spin(30.0, lambda: 'never answered' in log.read_text())
        text = log.read_text()
        requested = re.search(r'\[(\d+\.\d+)\].*streaming requested', text)
        reported = re.search(r'\[(\d+\.\d+)\].*never answered', text)
        delay_s = float(reported.group(1)) - float(requested.group(1))
        print(f'never answered: reported {delay_s:.3f} s after the start request')
        assert delay_s < 2.0, text
        assert '127.0.0.1' in reported.group(0) and 'Traceback' not in text
        # Discovery may take a while on a loaded machine: wait for the diagnostics,
        # then a second more of nothing published.
        assert observer.spin(20.0, lambda: observer.sensor().get('_message', '')
                             .startswith('no record from')), observer.sensor()
        observer.spin(1.0, lambda: False)
        assert observer.wrenches == [] and graph.procs[0].poll() is None
    finally:
        graph.stop()


@pytest.mark.parametrize('override, names', [
    ({'timing_mode': 'lockstep'}, 'timing_mode realtime'),
    ({'netft.port': 70000}, "'netft.port'"),
    ({'netft.counts_per_force': -1.0}, "'netft.counts_per_force'"),
    ({'netft.address': 'sensor.local'}, "'netft.address'"),
])
def test_bad_netft_parameters_are_one_line(tmp_path, override, names):
    from chisel_bringup.graph import executable
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump({'/chisel/force_sensor': {'ros__parameters': {
        'source': 'netft', 'netft.address': '127.0.0.1', **override}}}))
    result = subprocess.run(
        [executable('chisel_force_sensor', 'force_sensor'), '--ros-args', '--params-file',
         str(CONFIG), '--params-file', str(path)],
        capture_output=True, text=True, timeout=60, cwd=WORKSPACE)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and names in lines[0], result.stderr


def test_netft_sim_on_a_port_in_use_is_one_line(tmp_path):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(('127.0.0.1', 0))
        port = taken.getsockname()[1]
        result = subprocess.run([_chisel(), 'netft-sim', '--port', str(port)],
                                capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        f'chisel netft-sim: error: 127.0.0.1:{port}: port in use']


def test_the_record_age_bound_is_the_controllers_watchdog():
    from chisel_admittance.parameters import ADMITTANCE_PARAMETERS
    from chisel_force_sensor.parameters import FORCE_SENSOR_PARAMETERS
    ours = next(s for s in FORCE_SENSOR_PARAMETERS if s.name == 'watchdog.timeout_s')
    theirs = next(s for s in ADMITTANCE_PARAMETERS if s.name == 'watchdog.timeout_s')
    assert (ours.default, ours.min, ours.max, ours.min_exclusive) == \
        (theirs.default, theirs.min, theirs.max, theirs.min_exclusive)
    file = yaml.safe_load(CONFIG.read_text())
    sections = [file[f'/chisel/{node}']['ros__parameters']['watchdog']['timeout_s']
                for node in ('force_sensor', 'admittance')]
    assert sections == [ours.default] * 2
