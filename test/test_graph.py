"""Graph tests: the real executables as processes over real DDS (no mocks)."""

import math
import os

import numpy as np
import pytest

from conftest import CONFIG, EXECUTABLES, SCENARIO, WORKSPACE, spin_until

from chisel_common import topics


def test_executables_resolve_like_ros2_run():
    from ament_index_python.packages import get_package_prefix
    for package, exe in EXECUTABLES.values():
        path = os.path.join(get_package_prefix(package), 'lib', package, exe)
        assert os.access(path, os.X_OK), path


def test_bad_parameter_is_one_line_error(processes, tmp_path):
    # rcl gives a node's own section of a parameter file precedence over -p, so
    # the bad value is given without the file (and, below, in a later file).
    cases = [
        ('-p', 'low_pass.cutoff_rad_s:=-1.0'),
    ]
    for args in cases:
        proc = processes.start('virtual_model', *args, params_file=False)
        proc.wait(timeout=15)
        err = processes.stderr('virtual_model')
        lines = err.strip().splitlines()
        assert proc.returncode == 2, err
        assert lines == ["virtual_model: parameter 'low_pass.cutoff_rad_s': must be > 0 and"
                         " <= 10000, got -1.0"], err
    proc = processes.start('virtual_model', overrides={'low_pass': {'cutoff_rad_s': -1.0}})
    proc.wait(timeout=15)
    err = processes.stderr('virtual_model')
    assert proc.returncode == 2
    assert "parameter 'low_pass.cutoff_rad_s'" in err and len(err.strip().splitlines()) == 1


def _simulate(controller, axes=None):
    from chisel_analysis.config import load_config
    from chisel_analysis.simulator import Simulation
    from chisel_force_sensor.scenario import Scenario
    config = load_config(CONFIG, overrides={'admittance': {'controller': controller}},
                         axes=axes)
    dt = config['drive_sim']['control_period_s']
    scenario = Scenario.from_yaml(SCENARIO)
    return Simulation(config).run(scenario.samples(dt)), scenario.duration_s


# The processes shape is not in this list: between processes a reader can be matched
# after the ring has started (docs/graph.md, "Known limits"); it is tested in realtime
# (test_realtime_nodes_publish_and_faults) and at start-up (test_graph_names_a_node...).
# Five axes is the default (config/chisel.yaml); three stay available.
@pytest.mark.parametrize('controller, shape, axes', [('two_dof', 'container', 5),
                                                     ('conventional', 'container', 5),
                                                     ('model_following', 'container', 5),
                                                     ('two_dof', 'container', 3)])
def test_lockstep_equals_simulator(controller, shape, axes, tmp_path):
    from chisel_bringup.graph import run_graph
    from chisel_analysis.run_data import read_run
    result = run_graph(CONFIG, SCENARIO, controller, 'lockstep', tmp_path / 'run',
                       timeout_s=90.0, shape=shape, axes=axes)
    sim, duration_s = _simulate(controller, axes)
    run = read_run(result.bag_dir)
    assert run.num_axes == sim.num_axes == axes
    assert run.num_samples == sim.num_samples
    np.testing.assert_array_equal(run.t_ns, sim.t_ns)
    for name, expected in sim.arrays().items():
        got = run.arrays()[name]
        err = np.max(np.abs(got.astype(float) - expected.astype(float)))
        assert err <= 1e-12, f'{name}: max error {err}'
    # The paper's laws split the tissue on the third blow. Model following does
    # not: its drive stays with the virtual chisel, which the 0.2 N hold has not
    # brought back to the tissue by the second blow (docs/design.md).
    assert run.split[-1] == (controller != 'model_following')
    rate = sim.num_samples / result.run_time_s if result.run_time_s else float('nan')
    print(f'\nlockstep {controller} ({shape}): {sim.num_samples} steps in'
          f' {result.run_time_s:.2f} s ({rate:.0f} steps/s), whole run incl. start-up'
          f' {result.wall_time_s:.2f} s, scenario {duration_s:.2f} s')
    assert all(code == 0 for code in result.exit_codes.values()), result.exit_codes
    # Speed is a benchmark figure (`chisel bench`), not a timed assertion.


@pytest.mark.parametrize('controller', ['two_dof', 'conventional', 'model_following'])
def test_lockstep_with_a_hand_in_the_loop_equals_simulator(controller, tmp_path):
    # The operator reacts to the drive: sample k comes from drive state k.
    from chisel_analysis.config import load_config
    from chisel_bringup.graph import run_graph
    from chisel_analysis.run_data import read_run
    from chisel_analysis.simulator import Simulation
    from chisel_force_sensor.operator import load_operator
    hand = WORKSPACE / 'config' / 'scenarios' / 'hand_default.yaml'
    config = load_config(CONFIG, overrides={'admittance': {'controller': controller}})
    operator = load_operator(hand, config['drive_sim']['control_period_s'])
    assert operator.closed_loop
    sim = Simulation(config).run(operator)
    result = run_graph(CONFIG, hand, controller, 'lockstep', tmp_path / 'run', timeout_s=90.0)
    run = read_run(result.bag_dir)
    assert run.num_samples == sim.num_samples
    for name, expected in sim.arrays().items():
        err = np.max(np.abs(run.arrays()[name].astype(float) - expected.astype(float)))
        assert err <= 1e-12, f'{name}: max error {err}'
    # The hand pushes harder where the drive lags: the force is not the script's.
    assert np.ptp(run.wrench[:, 1]) > 1.0


def test_lockstep_refuses_a_clock_the_sensor_cannot_follow(processes):
    # Nodes by hand: /clock every 10th step needs the sensor to look 9 samples
    # ahead; with 2 the ring would stall after the first clock.
    lockstep = {'timing_mode': 'lockstep', 'use_sim_time': True}
    processes.start('force_sensor', overrides=dict(lockstep, lookahead_samples=2))
    drive = processes.start('drive_sim', overrides=dict(
        lockstep, clock_every_steps=10, start_barrier='none', settle_s=0.2))
    drive.wait(timeout=30)
    err = processes.stderr('drive_sim')
    assert drive.returncode == 2, err
    assert err.strip().splitlines()[-1] == (
        "drive_sim: parameter 'clock_every_steps' (10) needs the force sensor's"
        ' lookahead_samples >= 9, it is 2: lock-step would stall at the first /clock')


class _Recorder:
    """Stamps and values of the command and wrench topics in the test node.

    Raw subscriptions with a deep history, decoded when asked (and each
    message once): the test process shares two cores with four SCHED_FIFO
    node processes, and one that falls behind two 1 kHz topics would judge
    the graph by the messages it dropped itself.
    """

    def __init__(self, node, qos):
        from geometry_msgs.msg import WrenchStamped
        from sensor_msgs.msg import JointState

        from chisel_common.wire import WrenchLayout, graph_layouts
        self._command_layout = graph_layouts(3).command
        self._wrench_layout = WrenchLayout(topics.SENSOR_FRAME)
        self._raw = {topics.COMMAND: [], topics.WRENCH: []}
        self._commands, self._wrenches = [], []
        node.create_subscription(JointState, topics.COMMAND, self._raw[topics.COMMAND].append,
                                 qos, raw=True)
        node.create_subscription(WrenchStamped, topics.WRENCH, self._raw[topics.WRENCH].append,
                                 qos, raw=True)

    # Stamps, not receive times: the test process's executor may handle a
    # backlog of one topic after the other. Sample and watchdog stamps are both
    # on the system clock.
    @property
    def commands(self):
        """``[(stamp_s, velocity)]`` of the commands so far."""
        for data in self._raw[topics.COMMAND][len(self._commands):]:
            t_ns, u = self._command_layout.decode(data, 'velocity', topics.AXES)
            self._commands.append((t_ns * 1e-9, u))
        return self._commands

    @property
    def wrenches(self):
        """``[(stamp_s, fy)]`` of the wrench samples so far."""
        for data in self._raw[topics.WRENCH][len(self._wrenches):]:
            t_ns, w = self._wrench_layout.decode(data)
            self._wrenches.append((t_ns * 1e-9, w[1]))
        return self._wrenches


class _Steps:
    """Changes between consecutive computed commands from command ``k0`` on, counted as they come.

    Zero commands are watchdog trips of the loaded 2-core pipeline (four
    processes and the test's), not a controller switch: a ramp is judged on
    the computed commands, between consecutive samples only (1 ms apart).
    """

    def __init__(self, rec, k0):
        self._rec, self._k, self._last, self.values = rec, k0, None, []

    def __call__(self):
        commands = self._rec.commands
        for t, u in commands[self._k:]:
            if any(u):
                if self._last is not None and abs(t - self._last[0] - 1e-3) < 1e-4:
                    self.values.append(float(np.max(np.abs(np.subtract(u, self._last[1])))))
                self._last = (t, u)
        self._k = len(commands)
        return self.values


def _set(node, name, value):
    from rcl_interfaces.msg import Parameter
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter as P
    client = node.create_client(SetParameters, f'/chisel/{name[0]}/set_parameters')
    assert client.wait_for_service(timeout_sec=10.0)
    request = SetParameters.Request(parameters=[
        Parameter(name=name[1], value=P(name[1], value=value).get_parameter_value())])
    return _call(node, client, request).results[0]


def _call(node, client, request, attempts=5):
    # A reply can be lost when it is sent before the client's reply reader is
    # matched (a known DDS race on the first call); the calls here are idempotent.
    for _ in range(attempts):
        future = client.call_async(request)
        if spin_until(node, future.done, 2.0):
            return future.result()
    raise AssertionError(f'no reply from {client.srv_name}')


def _get(node, name):
    from rcl_interfaces.srv import GetParameters
    client = node.create_client(GetParameters, f'/chisel/{name[0]}/get_parameters')
    assert client.wait_for_service(timeout_sec=10.0)
    return _call(node, client, GetParameters.Request(names=[name[1]])).values[0]


#: The bound on the controller watchdog's zero after the sensor is killed
#: (measured 4 ms quiet, 20 and 36 ms loaded; see the test).
WATCHDOG_BOUND_S = 0.1

# A steady operator for the five-process test: a slow 0.3 N sway in air
# (mean zero, so the chisel stays near its start), sensor noise on. The
# controller switches are judged on the command's steps, and a mallet blow of
# the default scenario inside a switch's 50 ms blend is a step of the law
# itself, not of the switch.
STEADY_SCENARIO = '''
scenario:
  name: steady_sway
  description: A slow small sway in air, for the controller-switch checks.
  duration_s: 120.0
  noise: {force_std_n: 0.05, torque_std_nm: 0.002, seed: 7}
  channels:
    fy:
      - {type: sine, start_s: 0.0, end_s: 120.0, amplitude: 0.3, frequency_hz: 0.5}
'''


@pytest.mark.serial  # judged from this process's subscriptions, at 1 kHz (conftest.py)
def test_realtime_nodes_publish_and_faults(processes, test_node, tmp_path):
    from geometry_msgs.msg import WrenchStamped

    from chisel_common.qos import realtime_qos
    qos = realtime_qos()
    rec = _Recorder(test_node, realtime_qos(1000))
    heard = {t: 0 for t in topics.GRAPH_TOPICS}
    from sensor_msgs.msg import JointState
    counters = [test_node.create_subscription(
        JointState, topic, lambda m, t=topic: heard.__setitem__(t, heard[t] + 1), qos)
        for topic in topics.GRAPH_TOPICS[1:]]
    # NaN samples come from a faulty sensor driver: a second publisher of a node
    # named as the sensor (any other node's samples are an intruder's, ignored
    # whole: test_faults.py).
    import rclpy
    faulty_sensor = rclpy.create_node('force_sensor', namespace='/chisel',
                                      context=test_node.context)
    nan_pub = faulty_sensor.create_publisher(WrenchStamped, topics.WRENCH, qos)
    steady = tmp_path / 'steady.yaml'
    steady.write_text(STEADY_SCENARIO)
    for node in ('virtual_model', 'admittance', 'drive_sim'):
        processes.start(node)
    processes.start('force_sensor', overrides={'scenario_file': str(steady)})
    # 1. every executable publishes its topic (matched first, then a message).
    assert spin_until(test_node, lambda: all(heard[t] > 10 for t in topics.GRAPH_TOPICS[1:])
                      and len(rec.wrenches) > 10, 30.0), heard
    for name, proc in processes.procs.items():
        assert proc.poll() is None, f'{name} died: {processes.stderr(name)}'
    # Five more 1 kHz subscriptions in this Python process load the two cores
    # the graph runs on; the rest of the test needs only command and wrench.
    for sub in counters:
        test_node.destroy_subscription(sub)
    heard_reference = [0]
    test_node.create_subscription(
        JointState, topics.REFERENCE, lambda m: heard_reference.__setitem__(
            0, heard_reference[0] + 1), qos, raw=True)

    # NaN wrench samples from a second publisher: never a NaN command.
    assert spin_until(test_node, lambda: nan_pub.get_subscription_count() >= 2, 10.0)
    n0 = len(rec.commands)
    nan_wrench = WrenchStamped()
    nan_wrench.header.frame_id = 'force_sensor'
    for f in (nan_wrench.wrench.force, nan_wrench.wrench.torque):
        f.x = f.y = f.z = math.nan
    for _ in range(50):
        nan_wrench.header.stamp = test_node.get_clock().now().to_msg()
        nan_pub.publish(nan_wrench)
        spin_until(test_node, lambda: False, 0.002)
    spin_until(test_node, lambda: False, 0.3)
    assert len(rec.commands) > n0
    assert all(math.isfinite(v) for _, u in rec.commands for v in u)
    faulty_sensor.destroy_node()

    # An invalid run-time parameter is rejected with a reason; the value stays.
    res = _set(test_node, ('virtual_model', 'low_pass.cutoff_rad_s'), -1.0)
    assert not res.successful and 'cutoff_rad_s' in res.reason, res.reason
    res = _set(test_node, ('virtual_model', 'blow.hysteresis_n'), 40.0)
    assert not res.successful and 'hysteresis' in res.reason, res.reason
    assert _get(test_node, ('virtual_model', 'low_pass.cutoff_rad_s')).double_value == 10.0
    assert _get(test_node, ('virtual_model', 'blow.hysteresis_n')).double_value == 2.0
    before = heard_reference[0]
    assert spin_until(test_node, lambda: heard_reference[0] > before + 100, 5.0)
    # A valid change is applied.
    res = _set(test_node, ('virtual_model', 'low_pass.cutoff_rad_s'), 12.0)
    assert res.successful, res.reason

    # Controller switch at run time: the command ramps, no jump; to the
    # paper's other law, then to model following and back.
    k0 = len(rec.commands)
    res = _set(test_node, ('admittance', 'controller'), 'conventional')
    assert res.successful, res.reason

    steps = _Steps(rec, k0)
    # A wait, not a speed figure: on a loaded box the five processes drop cycles and
    # trip watchdogs, and 30 consecutive computed pairs may take a while (a fresh
    # clone once had 12 after 5 s, another 28 after 20 s while a simulation took one
    # of its two cores); the timeout only costs time on a box that slow.
    wait_s = 60.0
    assert spin_until(test_node, lambda: len(steps()) > 30, wait_s), len(steps())
    # The operator force is small and steady here; a jump would be the whole
    # feedback term at once. Per cycle the blend moves by dt/switch_ramp_s.
    assert max(steps()) < 0.01, max(steps())
    for controller in ('model_following', 'two_dof'):
        steps = _Steps(rec, len(rec.commands))
        res = _set(test_node, ('admittance', 'controller'), controller)
        assert res.successful, res.reason
        assert spin_until(test_node, lambda: len(steps()) > 30, wait_s), len(steps())
        # Model following's feedback (k = 30 1/s) may differ from the paper's
        # laws by several 0.1 m/s on this loaded five-process graph: blended
        # over 50 ms that is ~12 mm/s a cycle (measured once). Judged by the
        # no-jump bound of a restart (docs/design.md, Faults and restarts).
        assert max(steps()) < 0.02, (controller, max(steps()))
    res = _set(test_node, ('admittance', 'controller'), 'pid')
    assert not res.successful and 'model_following' in res.reason, res.reason

    # Kill the sensor: the controller's watchdog commands zero. It trips a
    # timeout (3 ms) and at most a check period after the last input arrived;
    # here, five processes on two cores, the zero's stamp came 4 ms after the
    # last wrench's on a quiet machine and 20 and 36 ms on loaded ones (the
    # processes' scheduling). The bound catches a watchdog that does not trip
    # or trips on the wrong time scale; the drive's own stop after a kill is
    # test_faults.py's (the drive's clock, 10 % of its speed within 20 ms).
    processes.procs['force_sensor'].kill()
    processes.procs['force_sensor'].wait()
    spin_until(test_node, lambda: False, 0.5)
    last_wrench = max(t for t, _ in rec.wrenches)
    zero_at = next(t for t, v in rec.commands if t > last_wrench and not any(v))
    delay = zero_at - last_wrench
    print(f'\nsensor killed: command zero {delay * 1e3:.1f} ms after the last wrench')
    for name, proc in processes.procs.items():
        if name != 'force_sensor':
            assert proc.poll() is None, f'{name} died'
    assert delay < WATCHDOG_BOUND_S, delay


def test_realtime_run_splits_tissue_like_the_simulator(tmp_path):
    """The realtime graph gives the simulator's outcome; how closely is `chisel bench`'s.

    The per-phase error ratio to the simulator is a timing figure: within a few
    % on a quiet machine (docs/results.md), but a loaded 2-core box that stalls
    the loop for tens of milliseconds trips the 3 ms watchdogs, and each trip
    fades the command in again over 0.1 s. Measured here on a noisy hour, 3 and
    5 axes alike: 0.3-15 % stale cycles, per-phase ratios up to 3.9 (movement)
    and 8.7 (contact, whose error is 0.2 mm). The test asserts the outcome and a
    whole-run bound that a broken loop (a drive not following, a wrong
    reference) exceeds by far; `chisel bench` reports the per-phase figure.
    """
    from chisel_analysis.analysis import analyze, compare
    from chisel_bringup.bench import _split_blow
    from chisel_bringup.graph import run_graph, summarize
    from chisel_analysis.run_data import read_run
    from chisel_analysis.timing import loop_timing
    result = run_graph(CONFIG, SCENARIO, 'two_dof', 'realtime', tmp_path / 'rt',
                       timeout_s=60.0)
    stats = summarize(result.bag_dir)
    rates = {t: round(stats[t]['rate_hz']) for t in topics.GRAPH_TOPICS}
    print(f'\nrealtime achieved rates [Hz]: {rates}')
    assert all(code == 0 for code in result.exit_codes.values()), result.exit_codes
    for topic in topics.GRAPH_TOPICS:
        assert stats[topic]['count'] > 0.5 * result.num_samples, (topic, stats[topic])
    realtime = analyze(read_run(result.bag_dir))
    sim, _ = _simulate('two_dof')
    reference = analyze(sim)
    # The outcome is the simulator's: the same blows, the split on the same one.
    assert len(realtime.events.blows) == len(reference.events.blows)
    assert _split_blow(realtime) == _split_blow(reference) is not None
    ratios = compare(reference, realtime)
    timing = loop_timing(result.bag_dir)
    print('realtime / simulator RMS error per phase:', {
        p: round(r['position_rms_ratio'], 3) for p, r in ratios.items()},
        f'stale cycles {100 * timing.stale_fraction:.2f} %')
    assert 0.5 < ratios['run']['position_rms_ratio'] < 4.0, (ratios, timing)
    assert 0.5 < ratios['run']['velocity_rms_ratio'] < 4.0, (ratios, timing)


@pytest.mark.parametrize('shape, process', [('processes', 'admittance'),
                                            ('container', 'container')])
def test_graph_names_a_node_that_dies(tmp_path, shape, process):
    from chisel_bringup.graph import GraphError, run_graph
    # alpha <= 1 is not a phase lead: the admittance node exits at start-up;
    # in the container its one-line reason names it.
    with pytest.raises(GraphError, match=rf"{process} exited early with code 2.*"
                       r"admittance: parameter 'phase_lead.alpha'"):
        run_graph(CONFIG, SCENARIO, 'two_dof', 'lockstep', tmp_path / 'run', shape=shape,
                  extra_params={'admittance': {'phase_lead.alpha': 0.5}}, timeout_s=60.0)
