"""Faults in the realtime graph: a node killed and restarted by hand, intruders.

Real processes over real DDS. The node under test runs as its own process (as
``ros2 run`` starts it), the rest of the graph in one container process, so the
loop holds its 1 kHz on two cores while one node dies (five separate processes
cannot hold it here: docs/graph.md, *Deployment shapes*); the container variant
kills the container that holds sensor, model, controller and recorder while the
drive runs in its own. The chisel moves in air (a cosine force on x), the node
is SIGKILLed, and the test reads what the drive measured:

* stop: the drive below 10 % of its speed at the kill within 20 ms, at rest
  (below 0.1 mm/s) within 50 ms, from its joint states' stamps;
* diagnostics name the lost node;
* restart by hand (the same executable): the graph resumes on its own, and two
  consecutive commands never differ by more than 20 mm/s from the restart on.

docs/design.md, *Faults and restarts*, has the mechanism; docs/results.md the
figures this test prints.
"""

import math
import signal
import subprocess
import time

import numpy as np
import pytest
import yaml

from chisel_common import topics

from conftest import CONFIG, EXECUTABLES, WORKSPACE

#: The test process judges the graph's timing from what it receives: run alone
#: (``make test`` runs these after the others, one at a time; conftest.py).
pytestmark = pytest.mark.serial

STOP_10_PERCENT_S = 0.020
AT_REST_S = 0.050
AT_REST_M_S = 1e-4
MAX_COMMAND_STEP_M_S = 0.020
#: Joint states further apart than this (stamps, 1 ms period) do not show the decay.
STATES_GAP_S = 0.005
#: The victims whose kill leaves the drive in a container with the recorder.
DRIVE_WITH_RECORDER = ('force_sensor', 'virtual_model', 'admittance')
NODES = ('force_sensor', 'virtual_model', 'admittance', 'drive_sim', 'recorder')

# In air on x: a 1.5 N cosine at 0.5 Hz moves the chisel +-23 mm at up to
# 70 mm/s (m = 2 kg, c = 20 N s/m); y stays 20 mm before the tissue. A restart
# in mid-swing shifts the centre by up to a swing: the chisel stays well inside
# the workspace walls at +-140 mm (a wall reverses the reference within a few
# milliseconds: the command does step there, by design).
SCENARIO = {'scenario': {
    'name': 'air_cosine', 'description': 'Moving in air on x, for the fault tests.',
    'duration_s': 600.0,
    'channels': {'fx': [{'type': 'sine', 'start_s': 0.0, 'end_s': 600.0, 'amplitude': 1.5,
                         'frequency_hz': 0.5, 'phase_rad': math.pi / 2}]}}}


class Graph:
    """The node processes of one test, with the parameter files they share."""

    def __init__(self, tmp_path):
        self.tmp_path = tmp_path
        scenario = tmp_path / 'air_cosine.yaml'
        scenario.write_text(yaml.safe_dump(SCENARIO))
        self.overrides = tmp_path / 'overrides.yaml'
        self.overrides.write_text(yaml.safe_dump({
            '/**': {'ros__parameters': {'timing_mode': 'realtime'}},
            '/chisel/force_sensor': {'ros__parameters': {'scenario_file': str(scenario)}}}))
        self.procs = {}
        self.bags = 0

    def start(self, name, nodes=None):
        """Start ``name``: one node's executable, or ``container`` with ``nodes``."""
        from chisel_bringup.graph import executable
        args = [executable(*EXECUTABLES['container' if nodes else name])]
        if nodes:
            args += ['--nodes', ','.join(nodes)]
        args += ['--ros-args', '--params-file', str(CONFIG), '--params-file', str(self.overrides)]
        if name == 'recorder' or (nodes and 'recorder' in nodes):
            self.bags += 1
            args += ['-p', f'output_dir:={self.tmp_path / f"bag{self.bags}"}']
        log = open(self.tmp_path / f'{name}.{len(self.procs)}.log', 'w')
        self.procs[name] = subprocess.Popen(args, cwd=WORKSPACE, stdout=log,
                                            stderr=subprocess.STDOUT)
        return self.procs[name]

    def kill(self, name):
        proc = self.procs.pop(name)
        t_ns = time.time_ns()
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        return t_ns

    def stop_all(self):
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in self.procs.values():
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


@pytest.fixture
def graph(tmp_path):
    g = Graph(tmp_path)
    try:
        yield g
    finally:
        g.stop_all()


@pytest.fixture
def obs():
    o = Observer()
    try:
        yield o
    finally:
        o.close()


class Observer:
    """The drive's joint states and commands, the diagnostics and the drive's status.

    Its own context and node under an EventsExecutor, raw subscriptions that
    only keep the bytes (decoded when asked): a test process that falls behind
    two 1 kHz topics would judge the graph by its own backlog.
    """

    def __init__(self):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
        from rclpy.experimental import EventsExecutor
        from sensor_msgs.msg import JointState

        from chisel_common.qos import realtime_qos, status_qos
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('fault_test', context=self.context)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._states, self._commands, self.messages, self.status = [], [], [], []
        qos = realtime_qos(1000)
        sub = self.node.create_subscription
        sub(JointState, topics.JOINT_STATES, self._states.append, qos, raw=True)
        sub(JointState, topics.COMMAND, lambda d: self._commands.append((time.time_ns(), d)),
            qos, raw=True)
        sub(DiagnosticArray, topics.DIAGNOSTICS, self._on_diag, 50)
        sub(DiagnosticStatus, topics.DRIVE_STATUS,
            lambda m: self.status.append((time.time_ns(), m.message)), status_qos())
        self._decoded, self._decoded_commands = [], []
        self.values = {}

    def close(self):
        import rclpy
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def _on_diag(self, msg):
        for s in msg.status:
            self.messages.append((time.time_ns(), s.hardware_id, s.message))
            self.values[s.hardware_id] = {kv.key: kv.value for kv in s.values}

    def recording(self, least=3000):
        """True once the recorder's diagnostics say it received ``least`` messages."""
        return int(self.values.get('/chisel/recorder', {}).get('received', 0)) >= least

    @property
    def states(self):
        """``[(stamp_ns, velocity)]`` of the drive's joint states so far."""
        from chisel_common.wire import graph_layouts
        layout = graph_layouts(3).joint_states
        for data in self._states[len(self._decoded):]:
            t, v = layout.decode(data, 'velocity', topics.AXES)
            self._decoded.append((t, np.array(v)))
        return self._decoded

    @property
    def commands(self):
        """``[(received_ns, stamp_ns, velocity)]`` of the commands so far (each decoded once)."""
        from chisel_common.wire import graph_layouts
        layout = graph_layouts(3).command
        for rx, data in self._commands[len(self._decoded_commands):]:
            t, u = layout.decode(data, 'velocity', topics.AXES)
            self._decoded_commands.append((rx, t, np.array(u)))
        return self._decoded_commands

    def spin(self, seconds, until=None):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)
            if until is not None and until():
                return True
        return until is not None and until()

    def moving(self, speed=0.05, since_ns=0):
        """True once the drive has measured more than ``speed`` [m/s] after ``since_ns``."""
        return any(t > since_ns and np.linalg.norm(v) > speed for t, v in self.states[-50:])

    def largest_step(self, since_ns):
        """Largest change between consecutive commands after ``since_ns``, the stops, the gaps.

        A step *to* exactly zero is a safety stop (the controller's watchdog or
        a halted drive), not a jump of the restart: those are counted apart.
        Computed commands carry their wrench sample's stamp, 1 ms apart: two
        further apart are not consecutive (a sample the loop or this process
        dropped) and are counted as a gap, not judged as a step. A step out
        of a stop is always judged.
        """
        cmds = [(t, v) for rx, t, v in self.commands if rx > since_ns]
        largest, at, stops, gaps = 0.0, 0, 0, 0
        for k, ((ta, a), (tb, b)) in enumerate(zip(cmds, cmds[1:])):
            if not b.any():
                stops += a.any()
            elif a.any() and not 0 < tb - ta <= 1_500_000:
                gaps += 1
            elif np.max(np.abs(b - a)) > largest:
                largest, at = float(np.max(np.abs(b - a))), k
        # The commands around the largest step [mm/s] (a failure message shows them).
        window = [np.round(v * 1e3, 2).tolist() for _, v in cmds[max(0, at - 4):at + 6]]
        return largest, stops, gaps, len(cmds), window

    def wait_named(self, since_ns, name, timeout_s=5.0):
        """Diagnostics after ``since_ns`` whose message names ``name`` (waits for one)."""
        self.spin(timeout_s, lambda: self.named(since_ns, name))
        return self.named(since_ns, name)

    def wait_node(self, name, timeout_s=30.0):
        """Wait until the node ``/chisel/<name>`` is in the ROS graph."""
        def present():
            return ('/chisel', name) in [(ns, n) for n, ns in
                                         self.node.get_node_names_and_namespaces()]
        return self.spin(timeout_s, present)

    def named(self, since_ns, name):
        return [m for t, hw, m in self.messages if t > since_ns and name in m]


def stop_times(states, t_kill_ns):
    """Return (speed at the kill, s to 10 % of it, s to rest, largest gap [s]).

    From the drive's joint states ``[(stamp_ns, velocity)]``. The largest gap
    between their stamps up to the stop says whether they show the decay: a
    test process starved of CPU misses samples.
    """
    before = [np.linalg.norm(v) for t, v in states if t <= t_kill_ns]
    v0 = before[-1]
    after = [(t, np.linalg.norm(v)) for t, v in states if t > t_kill_ns]
    t10 = next((t for t, s in after if s < 0.1 * v0), None)
    rest = next((t for t, s in after if s < AT_REST_M_S), None)
    assert t10 is not None and rest is not None, (
        f'the drive did not stop in these joint states: {v0:.4f} m/s at the'
        f' kill, {len(after)} joint states after it, slowest'
        f' {min((s for _, s in after), default=float("nan")):.4f} m/s, last'
        f' {(after[-1][0] - t_kill_ns) * 1e-6 if after else float("nan"):.1f} ms after')
    stamps = [t_kill_ns] + [t for t, _ in after if t <= rest]
    gap = max(b - a for a, b in zip(stamps, stamps[1:]))
    return v0, (t10 - t_kill_ns) * 1e-9, (rest - t_kill_ns) * 1e-9, gap * 1e-9


def _bag_states(bag):
    """The drive's joint states in ``bag``, read by rosbags: ``[(stamp_ns, velocity)]``."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    out = []
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic == topics.JOINT_STATES]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            out.append((msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec,
                        np.array(msg.velocity[:3])))
    return sorted(out, key=lambda s: s[0])


# Whose loss the diagnostics must name: the node itself; for the container
# (model, controller, sensor, recorder) the drive names the controller.
LOST_NAME = {'force_sensor': '/chisel/force_sensor', 'virtual_model': '/chisel/virtual_model',
             'admittance': '/chisel/admittance', 'drive_sim': '/chisel/drive_sim',
             'container': '/chisel/admittance'}


def _others(node):
    return [n for n in ('recorder', 'virtual_model', 'admittance', 'force_sensor', 'drive_sim')
            if n != node]


def _run_kill_restart(graph, obs, victim, nodes=None):
    """Kill ``victim`` while moving, restart it; return the figures."""
    for name in nodes or (victim,):
        assert obs.wait_node(name), f'/chisel/{name} never started'
    assert obs.spin(30.0, lambda: obs.moving(0.03)), 'the chisel never moved'
    obs.spin(1.5)  # every node running a while (a recorder has flushed its first chunks)
    if victim == 'recorder':
        assert obs.spin(30.0, obs.recording), 'the recorder never recorded'
    # Killed at speed: "10 % of its speed" means little near a turn of the cosine
    # (a fresh clone once killed at 0.6 mm/s).
    assert obs.spin(5.0, lambda: obs.states and np.linalg.norm(obs.states[-1][1]) > 0.05), \
        'the chisel never reached 50 mm/s'
    t_kill = graph.kill(victim)
    obs.spin(1.0)
    figures = {'node': victim}
    if victim == 'drive_sim':
        # The drive itself is gone: the controller commands zero and names it.
        # The zero's stamp: the wrench sample it answers, or the watchdog's time.
        def zero():
            return next((t for rx, t, u in obs.commands if t > t_kill and not u.any()), None)

        if not obs.spin(2.0, lambda: zero() is not None):
            last = [(round((rx - t_kill) * 1e-6, 1), round((t - t_kill) * 1e-6, 1),
                     float(np.abs(u).max())) for rx, t, u in obs.commands[-5:]]
            pytest.fail(f'no zero command after the drive was killed: last commands'
                        f' (ms after the kill received, stamped; max |u|) {last};'
                        f' diagnostics {obs.messages[-3:]}')
        figures['command_zero_s'] = (zero() - t_kill) * 1e-9
    elif victim == 'recorder':
        # Not in the loop: the chisel goes on moving.
        assert obs.moving(0.02, since_ns=t_kill + 500_000_000)
    else:
        figures.update(zip(('speed_m_s', 'to_10_percent_s', 'at_rest_s', 'largest_gap_s'),
                           stop_times(obs.states, t_kill)))
    if victim in LOST_NAME:
        assert obs.wait_named(t_kill, LOST_NAME[victim]), \
            f'no diagnostics named {LOST_NAME[victim]}: {obs.messages[-5:]}'
    t_restart = time.time_ns()
    graph.start(victim, nodes)
    for name in nodes or (victim,):
        assert obs.wait_node(name), f'/chisel/{name} never started'
    if victim == 'recorder':
        # A new participant's first matches with a busy realtime container can
        # take seconds here; the new bag is judged once it records.
        obs.values.pop('/chisel/recorder', None)
        assert obs.spin(30.0, obs.recording), 'the restarted recorder never recorded'
    assert obs.spin(30.0, lambda: any(rx > t_restart for rx, _ in obs._commands[-10:])), \
        'no command reached the test after the restart'
    # Moving on a joint state stamped after the restart (the drive was at rest
    # then): this process's wall clock would not do, as a process lagging
    # behind its subscriptions sees every state later than 50 ms after its stamp.
    assert obs.spin(30.0, lambda: obs.moving(0.03, since_ns=t_restart)), \
        f'{victim}: the graph did not resume: {obs.status[-3:]} {obs.messages[-3:]}'
    obs.spin(2.0)
    (figures['largest_step_m_s'], figures['safety_stops'], figures['gaps'],
     figures['commands'], figures['around_it_mm_s']) = obs.largest_step(t_restart)
    print(f'\n{figures}')
    if 'to_10_percent_s' in figures:
        late = (figures['to_10_percent_s'] >= STOP_10_PERCENT_S
                or figures['at_rest_s'] >= AT_REST_S)
        if late and figures['largest_gap_s'] > STATES_GAP_S and victim in DRIVE_WITH_RECORDER:
            # This process missed the decay (starved of CPU on a loaded box: a
            # fresh clone once received no joint state from 0 to 98 ms after the
            # kill), so its figures are only bounds. The recorder beside the
            # drive has every state: judged on its bag, read by rosbags once the
            # graph has stopped.
            graph.stop_all()
            figures['stop_from'] = 'bag'
            figures.update(zip(('speed_m_s', 'to_10_percent_s', 'at_rest_s', 'largest_gap_s'),
                               stop_times(_bag_states(graph.tmp_path / 'bag1'), t_kill)))
            print(f'judged on the bag: {figures}')
        assert figures['to_10_percent_s'] < STOP_10_PERCENT_S, figures
        assert figures['at_rest_s'] < AT_REST_S, figures
    # Judged on the commands of the 2 s after the graph moved again (about 2000).
    assert figures['commands'] > 1000, figures
    assert figures['largest_step_m_s'] <= MAX_COMMAND_STEP_M_S, figures
    return figures


@pytest.mark.parametrize('victim', NODES)
def test_kill_and_restart_a_node(graph, obs, victim):
    graph.start('container', nodes=_others(victim))
    graph.start(victim)
    _run_kill_restart(graph, obs, victim)
    if victim == 'recorder':
        _check_recorder_bags(graph)


def test_kill_and_restart_the_container(graph, obs):
    graph.start('drive_sim')
    nodes = ('recorder', 'virtual_model', 'admittance', 'force_sensor')
    graph.start('container', nodes=nodes)
    _run_kill_restart(graph, obs, 'container', nodes=nodes)


def _check_recorder_bags(graph):
    """The killed recorder's bag opens after repair; the restarted one's is clean."""
    from rosbags.highlevel import AnyReader
    graph.stop_all()
    killed, restarted = graph.tmp_path / 'bag1', graph.tmp_path / 'bag2'
    subprocess.run(['chisel', 'bag', 'repair', str(killed)], check=True, cwd=WORKSPACE,
                   capture_output=True)
    for bag, least in ((killed, 1), (restarted, 100)):
        # The killed bag holds what was synced before the kill (once a second:
        # the first chunks); the restarted one, stopped cleanly, about 2 s.
        with AnyReader([bag]) as reader:
            counts = {c.topic: c.msgcount for c in reader.connections}
            n = sum(1 for _ in reader.messages())
        assert n == sum(counts.values()) >= least, (bag.name, counts)
        if bag == restarted:
            assert counts.get(topics.JOINT_STATES, 0) > 100, counts


INTRUDERS = {
    # topic, message, the node that must not follow it
    'command': (topics.COMMAND, 'drive_sim'),
    'wrench': (topics.WRENCH, 'virtual_model'),
}


@pytest.mark.parametrize('shape', ['container', 'split'])
@pytest.mark.parametrize('kind', sorted(INTRUDERS))
def test_an_intruder_is_not_followed(graph, obs, kind, shape):
    """A second node publishing on the command or wrench topic halts the loop, named.

    The intruder pushes z (which the operator never moves) hard: 0.5 m/s
    commands, or 50 N wrenches. The drive must never move on z; it must halt
    and say who intrudes, and resume when the intruder is gone.
    """
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState

    from chisel_common.qos import realtime_qos
    topic, guarded = INTRUDERS[kind]
    if shape == 'container':
        graph.start('container', nodes=_others(None))
    else:
        graph.start('container', nodes=_others(guarded))
        graph.start(guarded)
    assert obs.spin(30.0, lambda: obs.moving(0.03)), 'the chisel never moved'
    intruder = rclpy.create_node('intruder', context=obs.context)
    if kind == 'command':
        pub = intruder.create_publisher(JointState, topic, realtime_qos())
        msg = JointState(name=list(topics.AXES), velocity=[0.0, 0.0, 0.5])
    else:
        pub = intruder.create_publisher(WrenchStamped, topic, realtime_qos())
        msg = WrenchStamped()
        msg.header.frame_id = 'force_sensor'
        msg.wrench.force.z = 50.0
    t_in = time.time_ns()
    t_named = None
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline:
        now = intruder.get_clock().now()
        msg.header.stamp = now.to_msg()
        pub.publish(msg)
        obs.spin(0.002)
        if t_named is None and obs.named(t_in, '/intruder'):
            # Detected (discovery takes 0.1-1 s); go on intruding for 1.5 s.
            t_named = time.time_ns()
            deadline = time.monotonic() + 1.5
    named = obs.named(t_in, '/intruder')
    halted = [m for t, m in obs.status if t > t_in and m.startswith('halted')]
    intruder.destroy_node()
    t_out = time.time_ns()
    assert obs.spin(20.0, lambda: obs.moving(0.02, since_ns=t_out + 500_000_000)), \
        f'no resume after the intruder left: {obs.status[-3:]} {obs.messages[-3:]}'
    z_speed = max(abs(v[2]) for t, v in obs.states if t > t_in)
    print(f'\n{kind} intruder ({shape}): drive halted: {halted[:1]}, named in diagnostics:'
          f' {named[:1]}, largest z speed {z_speed * 1e3:.3f} mm/s')
    assert named, obs.messages[-5:]
    assert z_speed < 1e-3, z_speed
    if kind == 'command':
        assert any('/intruder' in m for m in halted), obs.status
    else:
        # The model uses no sample: the controller's watchdog stops the drive
        # (below 1 mm/s, 1 % of the motion, from 0.3 s after the detection on).
        t_stop = t_named + 300_000_000
        assert max(np.linalg.norm(v) for t, v in obs.states if t_stop < t < t_out) < 1e-3
