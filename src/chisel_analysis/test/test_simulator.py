"""The in-process simulator: the paper's result, determinism, and its bags."""

import subprocess
import sys

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from chisel_analysis.analysis import analyze
from chisel_bag.reader import read_messages
from chisel_analysis.config import load_config
from chisel_analysis.run_data import read_run
from chisel_analysis.simulator import Simulation, simulate_to_bag
from chisel_common import topics
from chisel_force_sensor.scenario import Scenario

from conftest import CONFIG, SCENARIO

DT = 0.001


@pytest.fixture(scope='module')
def wrench():
    return Scenario.from_yaml(SCENARIO).samples(DT)


@pytest.fixture(scope='module')
def bags(tmp_path_factory, wrench):
    out = tmp_path_factory.mktemp('sim')
    runs = {}
    for controller in ('conventional', 'two_dof'):
        config = load_config(CONFIG, {'admittance': {'controller': controller}})
        runs[controller] = (out / controller,
                            simulate_to_bag(config, wrench, out / controller))
    return runs


def test_paper_result_two_dof_tracks_closer(bags):
    conv = analyze(bags['conventional'][1]).figures
    two = analyze(bags['two_dof'][1]).figures
    y = 'y'
    for phase in ('run', 'movement', 'chiseling'):
        assert two[phase].position_rms_m[y] < conv[phase].position_rms_m[y], phase
    for phase in ('run', 'movement'):
        assert two[phase].velocity_rms_m_s[y] < conv[phase].velocity_rms_m_s[y], phase


@pytest.mark.parametrize('controller', ['conventional', 'two_dof'])
def test_default_scenario_has_the_story(bags, controller):
    ev = analyze(bags[controller][1]).events
    assert len(ev.contacts) >= 2                     # stopped at the edge, contact again
    assert len(ev.blows) >= 3
    assert all(b['advance_m'] > 0 for b in ev.blows)
    for b in ev.blows:                               # Eq 15 for every blow
        assert b['advance_m'] == pytest.approx(6.38e-5 * b['peak_n'] - 3.81e-4, rel=1e-9)
    assert ev.split_s is not None and ev.split_s >= ev.blows[2]['end_s']
    assert ev.contacts[0]['time_s'] < ev.blows[0]['start_s']


def test_bag_decodes_to_the_simulated_arrays(bags):
    bag_dir, run = bags['two_dof']
    decoded = read_run(bag_dir)
    for name, array in run.arrays().items():
        np.testing.assert_array_equal(getattr(decoded, name), array, err_msg=name)
    assert decoded.meta['controller'] == 'two_dof'


def _rosbags_messages(bag_dir):
    """Topic -> the messages in log order, decoded by rosbags (not by the codec)."""
    out = {}
    with AnyReader([bag_dir], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return out


@pytest.mark.parametrize('axes', [3, 5])
def test_rosbags_reads_every_message_as_the_in_process_run(tmp_path, wrench, axes):
    # Through the first blows and the split, so no compared signal is all zero.
    run = simulate_to_bag(load_config(CONFIG, axes=axes), wrench[:5500], tmp_path / 'bag')
    msgs = _rosbags_messages(tmp_path / 'bag')
    assert {t: len(m) for t, m in msgs.items()} == dict.fromkeys(topics.GRAPH_TOPICS,
                                                                 run.num_samples)
    names = topics.joint_names(axes)
    a = axes

    def joints(topic, field):
        return np.array([list(getattr(m, field)) for m in msgs[topic]]).reshape(len(run.t_ns), -1)

    def equal(actual, expected, what):
        np.testing.assert_array_equal(actual, expected, err_msg=what)

    for topic, messages in msgs.items():
        equal([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in messages],
              run.t_ns, topic)
    equal([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z, m.wrench.torque.x,
            m.wrench.torque.y, m.wrench.torque.z] for m in msgs[topics.WRENCH]], run.wrench,
          'wrench')
    assert {m.header.frame_id for m in msgs[topics.WRENCH]} == {topics.SENSOR_FRAME}
    assert {tuple(m.name) for m in msgs[topics.REFERENCE]} == {topics.reference_joints(names)}
    position, velocity = joints(topics.REFERENCE, 'position'), joints(topics.REFERENCE, 'velocity')
    equal(position[:, :a], run.reference_position_m, 'reference position')
    equal(position[:, a:2 * a], run.reference_next_position_m, 'reference next position')
    equal(velocity[:, :a], run.reference_velocity_m_s, 'reference velocity')
    equal(velocity[:, a:2 * a], run.reference_next_velocity_m_s, 'reference next velocity')
    # The re-sync counter: a simulation never re-syncs.
    equal(np.hstack([position[:, 2 * a:], velocity[:, 2 * a:]]), np.zeros((len(position), 2)),
          'reference re-sync counter')
    force = run.wrench[:, [topics.WRENCH_COLUMNS[n] for n in names]]
    equal(joints(topics.REFERENCE, 'effort'), np.hstack([force, force, np.zeros((len(force), 1))]),
          'reference effort')
    assert {tuple(m.name) for m in msgs[topics.FEEDFORWARD]} == {topics.feedforward_joints(names)}
    position = joints(topics.FEEDFORWARD, 'position')
    velocity = joints(topics.FEEDFORWARD, 'velocity')
    equal(position, np.hstack([run.feedforward_position_m, run.proper_feedforward_position_m]),
          'feedforward position')
    equal(velocity, np.hstack([run.feedforward_velocity_m_s,
                               run.proper_feedforward_velocity_m_s]), 'feedforward velocity')
    equal(joints(topics.FEEDFORWARD, 'effort'),
          np.hstack([run.filtered_force_n, run.filtered_force_n]), 'feedforward effort')
    assert {tuple(m.name) for m in msgs[topics.TISSUE]} == {topics.TISSUE_JOINTS}
    equal(joints(topics.TISSUE, 'position'),
          np.column_stack([run.supported_position_m, run.contact, run.split]), 'tissue position')
    equal(joints(topics.TISSUE, 'effort'),
          np.column_stack([run.blow_peak_n, np.zeros((run.num_samples, 2))]), 'tissue effort')
    for topic in (topics.COMMAND, topics.JOINT_STATES):
        assert {tuple(m.name) for m in msgs[topic]} == {names}
        assert not any(len(m.effort) for m in msgs[topic])
    assert not any(len(m.position) for m in msgs[topics.COMMAND])
    equal(joints(topics.COMMAND, 'velocity'), run.command_m_s, 'command')
    equal(joints(topics.JOINT_STATES, 'position'), run.drive_position_m, 'drive position')
    equal(joints(topics.JOINT_STATES, 'velocity'), run.drive_velocity_m_s, 'drive velocity')
    assert run.contact.any() and run.blow_peak_n.any() and run.split.any()


def test_same_inputs_give_identical_bag_contents(tmp_path, wrench):
    config = load_config(CONFIG)
    contents = []
    for name in ('a', 'b'):
        simulate_to_bag(config, wrench[:1500], tmp_path / name)
        contents.append([(m.topic, m.data, m.log_time_ns) for m in read_messages(tmp_path / name)])
    assert contents[0] == contents[1]


def test_different_seed_changes_the_run(tmp_path):
    doc = {'scenario': {'name': 's', 'duration_s': 0.2, 'noise': {'force_std_n': 0.1, 'seed': 1},
                        'channels': {'fy': [{'type': 'constant', 'start_s': 0.0, 'end_s': 0.2,
                                             'value': 1.0}]}}}
    sim = Simulation(load_config(CONFIG))
    a = sim.run(Scenario.from_dict(doc).samples(DT)).command_m_s
    doc['scenario']['noise']['seed'] = 2
    b = sim.run(Scenario.from_dict(doc).samples(DT)).command_m_s
    assert not np.array_equal(a, b)


def test_nan_samples_never_reach_the_drive(wrench):
    bad = wrench[:2000].copy()
    bad[100:110, 1] = np.nan
    bad[500, 0] = np.inf
    bad[800, 2] = 1e6
    run = Simulation(load_config(CONFIG)).run(bad)
    assert np.all(np.isfinite(run.command_m_s))
    assert np.all(np.isfinite(run.drive_position_m))
    assert run.meta['rejected_samples'] == 12


def test_command_respects_the_velocity_limit():
    n = 3000
    wrench = np.zeros((n, 6))
    wrench[:, 1] = -40.0  # pulls hard away from the tissue: the model runs away at 2 m/s
    run = Simulation(load_config(CONFIG)).run(wrench)
    assert np.abs(run.command_m_s).max() == pytest.approx(0.76)
    assert run.drive_position_m[:, 1].min() >= -0.145


def _run(config_overrides, scenario):
    from chisel_force_sensor.operator import load_operator
    config = load_config(CONFIG, config_overrides)
    operator = load_operator(scenario, DT)
    return Simulation(config).run(operator if operator.closed_loop
                                  else operator.scenario.samples(DT))


@pytest.mark.parametrize('controller', ['conventional', 'two_dof'])
def test_walls_do_not_move_the_default_scenario(controller):
    # docs/design.md, "Workspace walls": inside them the arithmetic is the old one.
    walled = _run({'admittance': {'controller': controller}}, SCENARIO)
    free = _run({'admittance': {'controller': controller},
                 'virtual_model': {'workspace.walls': False}}, SCENARIO)
    for name, expected in free.arrays().items():
        np.testing.assert_array_equal(walled.arrays()[name], expected, err_msg=name)


def test_walls_stop_the_reference_before_the_hard_stop():
    push = SCENARIO.parent / 'push_through.yaml'
    for controller in ('conventional', 'two_dof', 'model_following'):
        free = _run({'admittance': {'controller': controller},
                     'virtual_model': {'workspace.walls': False}}, push)
        walled = _run({'admittance': {'controller': controller}}, push)
        # Without walls the reference runs far past the 145 mm stop and the drive sits on it.
        assert free.reference_position_m[:, 1].max() > 0.5
        assert np.any(free.drive_position_m[:, 1] == 0.145)
        # With them: reference at the 140 mm wall plus at most the push's deflection and
        # overshoot, the drive never on the stop.
        assert 0.140 < walled.reference_position_m[:, 1].max() < 0.142
        assert walled.drive_position_m[:, 1].max() < 0.142
        assert walled.split[-1]


@pytest.mark.parametrize('scenario', ['default.yaml', 'hand_default.yaml'])
def test_model_following_beats_conventional_in_every_phase(scenario):
    path = SCENARIO.parent / scenario
    conv = analyze(_run({'admittance': {'controller': 'conventional'}}, path)).figures
    mf = analyze(_run({'admittance': {'controller': 'model_following'}}, path)).figures
    two = analyze(_run({'admittance': {'controller': 'two_dof'}}, path)).figures
    # docs/design.md: on the scripted default scenario model following does not split
    # the tissue (no after-split phase); with the hand it does.
    assert ('after_split' in mf) == (scenario == 'hand_default.yaml')
    for phase, fig in mf.items():
        assert fig.position_rms_m['y'] < 0.05 * conv[phase].position_rms_m['y'], phase
        assert fig.velocity_rms_m_s['y'] < 0.1 * conv[phase].velocity_rms_m_s['y'], phase
        assert fig.position_rms_m['y'] < 0.5 * two[phase].position_rms_m['y'], phase
        assert fig.velocity_rms_m_s['y'] < two[phase].velocity_rms_m_s['y'], phase


def _drive_model(config):
    """Eq 8's ``a = exp(-dt/T_m)`` and ``K_m`` per axis, from the drive's parameters."""
    drive = config['drive_sim']
    t_m = list(drive['time_constant_s']) + (list(drive['rotation.time_constant_s'])
                                            if drive['axes'] == 5 else [])
    k_m = list(drive['gain']) + (list(drive['rotation.gain']) if drive['axes'] == 5 else [])
    return np.exp(-DT / np.array(t_m)), np.array(k_m)


@pytest.mark.parametrize('axes', [3, 5])
def test_model_following_drive_is_at_the_reference_velocity_but_for_its_lead(axes):
    # The whole loop on the default scenario (air, contact, blows): the model hands
    # the controller v_ref,k+1, the reference it then outputs at t_k+1; the law's
    # feed-forward is Eq 8's exact inverse from v_ref,k to v_ref,k+1, so the drive's
    # velocity error eps = v_d - v_ref obeys Eq 8 driven by the lead's part alone:
    # eps_k+1 = a eps_k + (1 - a) K_m (u_k - u_ff,k), from eps_0 = 0.
    config = load_config(CONFIG, {'admittance': {'controller': 'model_following'}}, axes=axes)
    run = Simulation(config).run(Scenario.from_yaml(SCENARIO).samples(DT))
    a, k_m = _drive_model(config)
    v_ref, v_next = run.reference_velocity_m_s, run.reference_next_velocity_m_s
    assert np.array_equal(v_next[:-1], v_ref[1:])
    assert np.abs(run.command_m_s).max() < 0.7            # never limited here
    u_ff = (v_next - a * v_ref) / ((1.0 - a) * k_m)
    eps = run.drive_velocity_m_s - v_ref
    assert np.abs(eps[0]).max() == 0.0
    predicted = a * eps[:-1] + (1.0 - a) * k_m * (run.command_m_s[:-1] - u_ff[:-1])
    scale = np.abs(v_ref).max(axis=0)
    assert np.all(np.abs(eps[1:] - predicted).max(axis=0) < 1e-12 * scale)
    # What the lead adds is small: the drive is within 0.1 % of the reference's peak.
    assert np.all(np.abs(eps).max(axis=0) < 1e-3 * scale)


@pytest.mark.parametrize('contract', ['axes', 'next'])
@pytest.mark.parametrize('axes', [3, 5])
def test_a_bag_of_an_older_reference_still_reads(tmp_path, axes, contract):
    # Bags recorded before the reference carried '<axis>_next' ('axes': every
    # signal as before, the next state NaN), or before its re-sync counter
    # ('next': every signal as before).
    from chisel_bag.writer import BagWriter
    from chisel_common.wire import JointStateLayout, graph_layouts

    config = load_config(CONFIG, {'admittance': {'controller': 'model_following'}}, axes=axes)
    names = topics.joint_names(axes)
    wrench = Scenario.from_yaml(SCENARIO).samples(DT)[:300]
    bag = tmp_path / 'old'
    kept = axes if contract == 'axes' else 2 * axes
    with BagWriter(bag, flush_interval_s=None) as writer:
        for topic in topics.GRAPH_TOPICS:
            writer.add_topic(topic, topics.TOPIC_TYPES[topic])

        old_reference = JointStateLayout(topics.reference_joints(names)[:kept])

        def write(t_ns, messages):
            for topic, data in messages:
                if topic == topics.REFERENCE:  # the old contract's joints only
                    _, fields = graph_layouts(axes).reference.decode_all(data)
                    data = old_reference.encode(t_ns, *(f[:kept] for f in fields))
                writer.write(topic, data, t_ns, t_ns)

        run = Simulation(config).run(wrench, on_cycle=write)
    back = read_run(bag)
    assert back.num_axes == axes
    for name, expected in run.arrays().items():
        if name.startswith('reference_next_') and contract == 'axes':
            assert np.isnan(getattr(back, name)).all(), name
        else:
            np.testing.assert_array_equal(getattr(back, name), expected, err_msg=name)


def test_the_sample_bags_carry_the_next_state():
    # `make bags` records the current contract: the reference's next state is
    # the reference of the following cycle (the model holds F_k over the period).
    from conftest import WORKSPACE
    for name in ('default_conventional', 'default_two_dof'):
        run = read_run(WORKSPACE / 'bags' / name)
        assert run.num_samples == 7500 and run.num_axes == 5
        np.testing.assert_array_equal(run.reference_next_position_m[:-1],
                                      run.reference_position_m[1:])
        np.testing.assert_array_equal(run.reference_next_velocity_m_s[:-1],
                                      run.reference_velocity_m_s[1:])
    # And the re-sync counter (read by rosbags), which a lock-step graph never moves.
    for name in ('default_conventional', 'default_two_dof'):
        messages = _rosbags_messages(WORKSPACE / 'bags' / name)[topics.REFERENCE]
        counts = {(m.name[-1], m.position[-1]) for m in messages}
        assert counts == {(topics.RESYNC_JOINT, 0.0)}, counts


def test_writing_and_reading_a_bag_imports_no_rclpy_and_no_message_package(tmp_path):
    # The codec is chisel_common.wire and chisel_bag's storage is ROS-free: no
    # rclpy and no message package behind the simulator, read_run or loop_timing
    # (a fresh interpreter, to see every import).
    script = f'''
import sys
from chisel_analysis.config import load_config
from chisel_analysis.run_data import read_run
from chisel_analysis.simulator import simulate_to_bag
from chisel_analysis.timing import loop_timing
from chisel_force_sensor.scenario import Scenario
wrench = Scenario.from_yaml({str(SCENARIO)!r}).samples({DT})[:50]
simulate_to_bag(load_config({str(CONFIG)!r}, axes=3), wrench, {str(tmp_path / 'bag')!r})
read_run({str(tmp_path / 'bag')!r})
loop_timing({str(tmp_path / 'bag')!r})
ros = {{'rclpy', 'geometry_msgs', 'sensor_msgs', 'diagnostic_msgs', 'rosgraph_msgs', 'std_msgs',
        'builtin_interfaces'}}
print(sorted(m for m in sys.modules if m.split('.')[0] in ros))
'''
    result = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                            timeout=120, check=True)
    assert result.stdout.strip() == '[]', result.stdout + result.stderr
