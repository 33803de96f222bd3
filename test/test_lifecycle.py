"""The drive and the controller as managed nodes: real processes, the lifecycle services.

Each node runs in its own process with ``autostart: false`` and is driven from
this test's node through the ``lifecycle_msgs`` services, as ``ros2 lifecycle
set`` calls them (the transition looked up by label in
``get_available_transitions``, then ``change_state``). The realtime drive must
not move while inactive although commands keep arriving, must follow them
when active, and, deactivated in motion, must come to rest as after a halt:
Eq 8 with zero input, ``v_b = v_a exp(-(t_b - t_a) / T_m)`` and
``x_b = x_a + T_m (v_a - v_b)`` between consecutive joint states, ``T_m`` from
config/chisel.yaml. The controller's publisher exists only while configured
and a deactivation commands zero once. The container configures and activates
both before it serves anything and deactivates and shuts them down at SIGINT
(their transition events); with the drive's ``autostart: false`` the drive is
driven by hand inside it. ``chisel graph`` (which drives the transitions) still
equals the simulator in lock-step (docs/design.md, "Managed nodes").
"""

import threading
import time

from diagnostic_msgs.msg import DiagnosticStatus
from lifecycle_msgs.msg import State, TransitionEvent
from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
import yaml

from conftest import CONFIG, SCENARIO

from chisel_common import topics
from chisel_common.params import NAMESPACE
from chisel_common.qos import realtime_qos, status_qos
from chisel_common.wire import graph_layouts

#: The test process judges the graph's timing from what it receives: run alone
#: (``make test`` runs these after the others, one at a time; conftest.py).
pytestmark = pytest.mark.serial

#: The test node's name: the drive's ``command_source``.
COMMANDER = 'lifecycle_test'
SPEED_M_S = 0.1
#: The managed nodes of the graph (docs/design.md, "Managed nodes").
MANAGED = ('drive_sim', 'admittance')
#: The drive's command watchdog here: longer than the default 3 ms, so that this
#: Python publisher's gaps on a loaded machine do not halt the drive.
TIMEOUT_S = 0.05


class Client:
    """The test's node: lifecycle service calls, commands, joint states, drive status."""

    def __init__(self, listen_to_commands=False, commander=False):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(COMMANDER, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.states, self.status, self.commands = [], [], []
        self._layout = graph_layouts(3)
        self.node.create_subscription(JointState, topics.JOINT_STATES, self._on_state,
                                      realtime_qos(1000), raw=True)
        self.node.create_subscription(DiagnosticStatus, topics.DRIVE_STATUS,
                                      lambda m: self.status.append(m.message), status_qos())
        if listen_to_commands:  # not where this node commands: half the load
            self.node.create_subscription(JointState, topics.COMMAND, self._on_command,
                                          realtime_qos(1000), raw=True)
        self.events = {}
        for name in MANAGED:
            self.events[name] = []
            self.node.create_subscription(
                TransitionEvent, f'{NAMESPACE}/{name}/transition_event',
                lambda m, name=name: self.events[name].append(
                    (m.start_state.label, m.goal_state.label)), 10)
        # Every entity exists before the executor spins on its thread: one
        # created from this thread meanwhile races the executor (ros2/rclpy
        # issue 564, open: create_client/create_subscription from a second
        # thread can fail an assertion inside spin_once), and a failed
        # spin_once would end the spinner silently, every later call then "no
        # answer". (CI's get_state failure of 2026-12-23 was the drive's
        # process dying on cleanup instead: docs/design.md, Managed nodes.)
        self._clients = {
            (name, service): self.node.create_client(srv_type,
                                                     f'{NAMESPACE}/{name}/{service}')
            for name in MANAGED
            for srv_type, service in ((GetState, 'get_state'),
                                      (GetAvailableTransitions, 'get_available_transitions'),
                                      (ChangeState, 'change_state'))}
        # Only where this node commands: a drive following another source
        # would see it as a foreign publisher and not follow.
        self._command_pub = self.node.create_publisher(
            JointState, topics.COMMAND, realtime_qos()) if commander else None
        self._commanding = threading.Event()
        self._spin_error = None
        self._spinner = threading.Thread(target=self._spin_forever, daemon=True)
        self._spinner.start()

    def _spin_forever(self):
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.01)
            except Exception as exc:  # noqa: BLE001 - reported by the next call
                if self.context.ok():
                    self._spin_error = exc
                return

    def _check_spinner(self):
        assert self._spin_error is None, f'the test node stopped spinning: {self._spin_error!r}'

    def _on_state(self, data):
        layout = self._layout.joint_states
        t, x = layout.decode(data, 'position')
        self.states.append((t, x[0], layout.decode(data, 'velocity')[1][0]))

    def _on_command(self, data):
        self.commands.append(self._layout.command.decode(data, 'velocity'))

    def close(self):
        self._commanding.clear()
        rclpy.try_shutdown(context=self.context)
        self._spinner.join(5.0)
        self.executor.shutdown()
        self.node.destroy_node()

    # ------------------------------------------------------------ lifecycle services
    def _call(self, node, srv_type, service, request, timeout_s=10.0, attempts=1):
        client = self._clients[(node, service)]
        assert client.srv_type is srv_type, (node, service)
        assert client.wait_for_service(timeout_sec=30.0), f'no {node}/{service}'
        # wait_for_service sees the server's request reader; the client's own
        # response reader may not be matched yet, and DDS then drops the first
        # answer. A query (get_state, get_available_transitions) is asked again.
        for _ in range(attempts):
            future = client.call_async(request)
            deadline = time.monotonic() + timeout_s / attempts
            while not future.done() and time.monotonic() < deadline:
                time.sleep(0.002)
            if future.done():
                return future.result()
            self._check_spinner()
        raise AssertionError(f'{node}/{service}: no answer')

    def state(self, node):
        """The node's current state label (``ros2 lifecycle get``), checked against its id."""
        state = self._call(node, GetState, 'get_state', GetState.Request(),
                           attempts=4).current_state
        assert STATE_IDS[state.label] == state.id, state
        return state.label

    def transitions(self, node):
        """``{label: Transition}`` available now (``ros2 lifecycle list``)."""
        result = self._call(node, GetAvailableTransitions, 'get_available_transitions',
                            GetAvailableTransitions.Request(), attempts=4)
        return {t.transition.label: t.transition for t in result.available_transitions}

    def set(self, node, label):
        """Trigger ``label`` as ``ros2 lifecycle set`` does; return its success."""
        available = self.transitions(node)
        if label not in available:
            return False
        return self._call(node, ChangeState, 'change_state',
                          ChangeState.Request(transition=available[label])).success

    # ------------------------------------------------------------ commands and waiting
    def command_forever(self, speed):
        """Publish fresh commands of ``speed`` on x about every millisecond, on a thread."""
        pub = self._command_pub
        assert pub is not None, 'Client(commander=True) commands'
        self._commanding.set()

        def run():
            msg = JointState(name=list(topics.AXES), velocity=[speed, 0.0, 0.0])
            while self._commanding.is_set() and self.context.ok():
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(time.time_ns(),
                                                                        1_000_000_000)
                pub.publish(msg)
                time.sleep(0.0008)
        threading.Thread(target=run, daemon=True).start()

    @staticmethod
    def wait(condition, timeout_s):
        """Wait up to ``timeout_s`` for ``condition()``; return it."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if condition():
                return True
            time.sleep(0.005)
        return condition()

    def endpoints(self, topic, node):
        """How many publishers and subscriptions ``node`` has on ``topic``."""
        def count(infos):
            return sum(1 for i in infos if i.node_name == node)
        return (count(self.node.get_publishers_info_by_topic(topic)),
                count(self.node.get_subscriptions_info_by_topic(topic)))

    def states_since(self, t_ns):
        return [s for s in list(self.states) if s[0] >= t_ns]


#: The primary states' ids (lifecycle_msgs/msg/State), by label.
STATE_IDS = {'unconfigured': State.PRIMARY_STATE_UNCONFIGURED,
             'inactive': State.PRIMARY_STATE_INACTIVE,
             'active': State.PRIMARY_STATE_ACTIVE,
             'finalized': State.PRIMARY_STATE_FINALIZED}


def _zero_input(a, b, t_m):
    """Whether joint state ``b`` follows ``a`` by Eq 8 with zero input (the halt's closed form)."""
    (ta, xa, va), (tb, xb, vb) = a, b
    vb_expected = va * np.exp(-(tb - ta) * 1e-9 / t_m)
    return bool(np.isclose(vb, vb_expected, rtol=1e-6, atol=1e-12)
                and np.isclose(xb, xa + t_m * (va - vb_expected), rtol=1e-9, atol=1e-12))


def _halted(states, t_m):
    """Split ``states`` at the halt: ``(last state before it, the states from it on)``.

    From the halt on every state follows its predecessor by :func:`_zero_input`;
    the first few of ``states`` must include a step that does not (the drive
    was following a command then). The subscriber may miss samples on a loaded
    machine (the writer keeps the last few only): the closed form holds
    across any gap.
    """
    following = [not _zero_input(a, b, t_m) for a, b in zip(states, states[1:])]
    assert any(following[:5]), states[:6]
    start = max(i for i, f in enumerate(following) if f) + 1
    return states[start - 1], states[start:]


def _halt_instant(before, after, u, t_m):
    """When the drive went from following ``u`` to zero input, between two states [ns].

    Eq 8 on x: from ``before`` the velocity approaches ``u`` as
    ``u + (v_a - u) exp(-t / T_m)`` until the halt at ``t_h``, then decays as
    ``exp(-t / T_m)``, so ``v_b = u exp(-(t_b - t_h) / T_m) + (v_a - u)
    exp(-(t_b - t_a) / T_m)``, solved for ``t_h``.
    """
    (ta, _, va), (tb, _, vb) = before, after
    rest = vb - (va - u) * np.exp(-(tb - ta) * 1e-9 / t_m)
    return tb + t_m * np.log(rest / u) * 1e9


def test_drive_moves_only_while_active_and_deactivation_halts_it(processes):
    t_m = yaml.safe_load(open(CONFIG))['/chisel/drive_sim']['ros__parameters'][
        'time_constant_s'][0]
    proc = processes.start('drive_sim', overrides={
        'timing_mode': 'realtime', 'axes': 3, 'autostart': False,
        'command_source': f'/{COMMANDER}', 'command_timeout_s': TIMEOUT_S})
    cli = Client(commander=True)
    try:
        node = 'drive_sim'
        assert cli.state(node) == 'unconfigured', processes.logs[node].read_text()
        assert cli.wait(lambda: cli.endpoints(f'{NAMESPACE}/{node}/transition_event', node)
                        == (1, 0), 10.0)
        assert set(cli.transitions(node)) == {'configure', 'shutdown'}
        assert not cli.set(node, 'activate')  # not available: the state stays
        assert cli.state(node) == 'unconfigured'
        # Unconfigured, it has no topics yet; commands flow from now on.
        assert cli.endpoints(topics.JOINT_STATES, node) == (0, 0)
        assert cli.endpoints(topics.COMMAND, node) == (0, 0)
        cli.command_forever(SPEED_M_S)

        assert cli.set(node, 'configure') and cli.state(node) == 'inactive'
        assert {'activate', 'cleanup', 'shutdown'} <= set(cli.transitions(node))
        # Inactive: the drive reports its state but follows no command.
        assert cli.wait(lambda: cli.endpoints(topics.COMMAND, node) == (0, 1), 10.0)
        t_matched = time.time_ns()
        assert cli.wait(lambda: len(cli.states_since(t_matched + 300_000_000)) > 0, 10.0)
        idle = cli.states_since(0)
        # (A loaded machine loses some samples on the way: the writer keeps
        # the last few only.)
        assert idle[-1][0] - idle[0][0] >= 300_000_000 and len(idle) > 30, len(idle)
        assert all(v == 0.0 for _, _, v in idle) and len({x for _, x, _ in idle}) == 1

        assert cli.set(node, 'activate') and cli.state(node) == 'active'
        assert cli.wait(lambda: any(v > 0.9 * SPEED_M_S for _, _, v in cli.states[-50:]),
                        10.0), cli.status
        assert f'following /{COMMANDER}' in cli.status, cli.status

        # Deactivated in motion (the commands keep coming): it comes to rest as
        # after a halt.
        t_call = time.time_ns()
        assert cli.set(node, 'deactivate')
        t_off = time.time_ns()
        assert cli.state(node) == 'inactive'
        assert cli.wait(lambda: len(cli.states_since(t_off + 150_000_000)) > 0, 10.0)
        # From the deactivation on (somewhere in the service call) every state
        # follows the last by the zero-input closed form; before it, at speed
        # under the command, none does.
        before, rest = _halted(cli.states_since(t_call - 5_000_000), t_m)
        assert before[2] > 0.5 * SPEED_M_S, (before, rest[:3])  # deactivated in motion
        # The halt began within the service call (the drive runs the plant to
        # the instant of the deactivation on the command in force).
        t_halt = _halt_instant(before, rest[0], SPEED_M_S, t_m)
        assert t_call <= t_halt <= t_off, (t_call, before, rest[0], t_halt, t_off)
        assert len(rest) > 100 and abs(rest[-1][2]) < 1e-3 * SPEED_M_S
        assert cli.wait(lambda: 'halted: inactive' in cli.status, 5.0), cli.status

        # Active again: it follows again.
        assert cli.set(node, 'activate')
        t_on = time.time_ns()
        assert cli.wait(lambda: any(v > 0.9 * SPEED_M_S for _, _, v in
                                    cli.states_since(t_on)), 10.0), cli.status

        # Cleaned up, its topics go; shut down, it is finalized.
        assert cli.set(node, 'deactivate') and cli.set(node, 'cleanup')
        assert cli.state(node) == 'unconfigured'
        assert cli.wait(lambda: cli.endpoints(topics.JOINT_STATES, node) == (0, 0)
                        and cli.endpoints(topics.COMMAND, node) == (0, 0), 10.0), \
            (cli.endpoints(topics.JOINT_STATES, node), cli.endpoints(topics.COMMAND, node))
        assert cli.set(node, 'shutdown') and cli.state(node) == 'finalized'
        # Every transition, as the node published it (its goal states).
        assert cli.wait(lambda: len(cli.events[node]) == 14, 5.0), cli.events[node]
        assert [g for _, g in cli.events[node]] == [
            'configuring', 'inactive', 'activating', 'active', 'deactivating', 'inactive',
            'activating', 'active', 'deactivating', 'inactive', 'cleaningup', 'unconfigured',
            'shuttingdown', 'finalized'], cli.events[node]
    finally:
        cli.close()
    assert proc.poll() is None, processes.logs['drive_sim'].read_text()
    processes.stop_all()
    assert proc.returncode == 0, processes.stderr('drive_sim')


def test_controller_publishes_only_while_configured_and_stops_with_zero(processes):
    proc = processes.start('admittance', overrides={
        'timing_mode': 'realtime', 'axes': 3, 'autostart': False})
    cli = Client(listen_to_commands=True)

    def publishers():
        return [i.node_name for i in cli.node.get_publishers_info_by_topic(topics.COMMAND)
                if i.node_name != COMMANDER]
    try:
        node = 'admittance'
        assert cli.state(node) == 'unconfigured', processes.logs[node].read_text()
        assert publishers() == []
        for _ in range(2):  # configure -> cleanup releases everything; again
            assert cli.set(node, 'configure') and cli.state(node) == 'inactive'
            assert cli.wait(lambda: publishers() == ['admittance'], 10.0), publishers()
            assert cli.set(node, 'cleanup') and cli.state(node) == 'unconfigured'
            assert cli.wait(lambda: publishers() == [], 10.0), publishers()
        assert cli.set(node, 'configure') and cli.set(node, 'activate')
        assert cli.state(node) == 'active'
        # Matched before the deactivation's zero is sent (a volatile sample).
        assert cli.wait(lambda: cli.node.get_subscriptions_info_by_topic(topics.COMMAND)
                        and publishers() == ['admittance'], 10.0)
        time.sleep(0.5)
        assert cli.commands == []  # no inputs, no command
        t_before = time.time_ns()
        assert cli.set(node, 'deactivate') and cli.state(node) == 'inactive'
        assert cli.wait(lambda: len(cli.commands) == 1, 5.0), cli.commands
        t_ns, u = cli.commands[0]
        assert list(u) == [0.0, 0.0, 0.0] and t_before <= t_ns <= time.time_ns()
        assert cli.set(node, 'shutdown') and cli.state(node) == 'finalized'
    finally:
        cli.close()
    assert proc.poll() is None, processes.logs['admittance'].read_text()
    processes.stop_all()
    assert proc.returncode == 0, processes.stderr('admittance')


def test_chisel_graph_drives_the_transitions_and_equals_the_simulator(tmp_path):
    from chisel_analysis.run_data import read_run
    from chisel_bringup.graph import run_graph
    from chisel_analysis.config import load_config
    from chisel_analysis.simulator import Simulation
    from chisel_force_sensor.scenario import Scenario
    # The scenario's first second keeps the test short; the whole scenario and
    # every law are test_graph.py's.
    config = load_config(CONFIG, overrides={'admittance': {'controller': 'two_dof'}})
    dt_s = config['drive_sim']['control_period_s']
    n = int(round(1.0 / dt_s))
    sim = Simulation(config).run(Scenario.from_yaml(SCENARIO).samples(dt_s)[:n])
    result = run_graph(CONFIG, SCENARIO, 'two_dof', 'lockstep', tmp_path / 'run',
                       timeout_s=90.0, duration_s=n * dt_s)
    run = read_run(result.bag_dir)
    assert run.num_samples == sim.num_samples
    for name, expected in sim.arrays().items():
        err = np.max(np.abs(run.arrays()[name].astype(float) - expected.astype(float)))
        assert err <= 1e-12, f'{name}: max error {err}'
    # Deactivated and shut down on the way out: every process ends cleanly.
    assert all(code == 0 for code in result.exit_codes.values()), result.exit_codes


def _start_container(processes, tmp_path, drive_autostart=True):
    """The container (the four nodes, realtime, config/chisel.yaml), the drive's autostart set."""
    overrides = tmp_path / 'container_overrides.yaml'
    overrides.write_text(yaml.safe_dump({
        '/**': {'ros__parameters': {'timing_mode': 'realtime'}},
        '/chisel/drive_sim': {'ros__parameters': {'autostart': drive_autostart}}}))
    return processes.start('container', '--params-file', str(overrides))


def _stop_container(processes, proc, cli):
    """SIGINT the container; it must deactivate and shut down both managed nodes, exit 0."""
    for name in MANAGED:
        cli.events[name].clear()
    processes.stop_all()
    assert proc.returncode == 0, (processes.stderr('container'),
                                  processes.logs['container'].read_text())
    # The container's way out, as the transitions it published (start -> goal).
    for name in MANAGED:
        assert cli.wait(lambda: ('finalized' in [g for _, g in cli.events[name]]), 5.0), \
            (name, cli.events[name])
        # The activation just before the stop publishes its own 'activating' ->
        # 'active', which on a loaded machine can arrive after the clear above
        # (a fresh clone on 2026-12-24): the way out is judged after it.
        events = list(cli.events[name])
        while events[:1] == [('activating', 'active')]:
            events.pop(0)
        assert events == [('active', 'deactivating'), ('deactivating', 'inactive'),
                          ('inactive', 'shuttingdown'), ('shuttingdown', 'finalized')], \
            (name, cli.events[name])


def test_container_configures_activates_and_shuts_down_its_managed_nodes(
        processes, tmp_path):
    cli = Client()
    try:
        proc = _start_container(processes, tmp_path)
        # The container configures and activates before it serves anything:
        # the first answer of each node is already 'active'.
        for name in MANAGED:
            assert cli.state(name) == 'active', processes.logs['container'].read_text()
            assert set(cli.transitions(name)) == {'deactivate', 'shutdown'}
        assert cli.wait(lambda: 'following /chisel/admittance' in cli.status, 20.0), cli.status
        _stop_container(processes, proc, cli)
    finally:
        cli.close()


def test_container_drive_driven_by_hand(processes, tmp_path):
    t_m = yaml.safe_load(open(CONFIG))['/chisel/drive_sim']['ros__parameters'][
        'time_constant_s'][0]
    cli = Client()
    try:
        proc = _start_container(processes, tmp_path, drive_autostart=False)
        # autostart false: the drive waits unconfigured while the rest of the
        # container runs (the controller commands nothing without a drive state).
        assert cli.state('drive_sim') == 'unconfigured', \
            processes.logs['container'].read_text()
        assert cli.state('admittance') == 'active'
        time.sleep(0.5)
        assert cli.states == [] and cli.status == []
        assert cli.set('drive_sim', 'configure') and cli.state('drive_sim') == 'inactive'
        assert cli.wait(lambda: len(cli.states) > 300, 10.0), len(cli.states)
        assert all(v == 0.0 for _, _, v in cli.states)
        assert cli.set('drive_sim', 'activate') and cli.state('drive_sim') == 'active'
        # In one process: the controller's commands reach the drive past DDS.
        assert cli.wait(lambda: 'following /chisel/admittance' in cli.status, 20.0), \
            (cli.status, processes.logs['container'].read_text())
        # The operator's sideways wobble (fx) moves the carriage on x.
        assert cli.wait(lambda: max(abs(v) for _, _, v in cli.states[-20:]) > 1e-4
                        and cli.status[-1] == 'following /chisel/admittance', 20.0), \
            (cli.states[-3:], cli.status)
        t_call = time.time_ns()
        assert cli.set('drive_sim', 'deactivate') and cli.state('drive_sim') == 'inactive'
        t_off = time.time_ns()
        assert cli.wait(lambda: 'halted: inactive' in cli.status, 5.0), cli.status
        assert cli.wait(lambda: len(cli.states_since(t_off + 100_000_000)) > 0, 10.0)
        # From the deactivation on, the halt's closed form (Eq 8, u = 0);
        # before it, following the controller, not.
        before, rest = _halted(cli.states_since(t_call - 5_000_000), t_m)
        assert before[0] <= t_off and rest[0][0] >= t_call, (t_call, before, rest[0], t_off)
        assert abs(rest[0][2]) > 1e-6 and len(rest) > 50, rest[:3]
        # Counted before the call: in one process the drive's status after the
        # activation can arrive before the service's answer does.
        n_status = len(cli.status)
        assert cli.set('drive_sim', 'activate')
        assert cli.wait(lambda: 'following /chisel/admittance' in cli.status[n_status:], 20.0), \
            cli.status
        _stop_container(processes, proc, cli)
    finally:
        cli.close()
