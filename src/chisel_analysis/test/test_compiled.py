"""The compiled cycle against the Python cores: every RunData signal to 1e-12.

The Python cores (``Simulation(config, compiled=False)``) are the reference;
the compiled run must equal them on every signal of ``run.arrays()`` in every
situation the scenarios reach: air, contact, blows, the split, the exit
lookahead, the walls, the rotations, each law, 3 and 5 axes, an operator in
the loop. The fallback without numba is run for real in a subprocess.
"""

import os
import subprocess
import sys

import numpy as np
import pytest

from chisel_analysis import compiled
from chisel_analysis.config import load_config
from chisel_analysis.simulator import Simulation
from chisel_force_sensor.family import load_family
from chisel_force_sensor.operator import load_operator, operator_from_dict
from chisel_force_sensor.scenario import Scenario

from conftest import CONFIG, SCENARIO

DT = 0.001
SCENARIOS = SCENARIO.parent
CONTROLLERS = ('conventional', 'two_dof', 'model_following')

pytestmark = pytest.mark.skipif(not compiled.available(),
                                reason=f'numba unavailable: {compiled.unavailable_reason()}')


def config_for(controller, axes=3, overrides=None):
    over = {'admittance': {'controller': controller}}
    for node, values in (overrides or {}).items():
        over.setdefault(node, {}).update(values)
    return load_config(CONFIG, over, axes=axes)


def assert_runs_equal(fast, reference):
    a, b = fast.arrays(), reference.arrays()
    assert a.keys() == b.keys()
    for name in b:
        assert a[name].shape == b[name].shape, name
        assert a[name].dtype == b[name].dtype, name
        np.testing.assert_allclose(a[name], b[name], atol=1e-12, rtol=0, err_msg=name)
    assert fast.meta == reference.meta


def both(config, operator, **kw):
    fast = Simulation(config)
    assert fast.compiled
    reference = Simulation(config, compiled=False)
    assert not reference.compiled
    first = operator() if callable(operator) else operator
    second = operator() if callable(operator) else operator
    return fast.run(first, **kw), reference.run(second, **kw)


@pytest.fixture(scope='module')
def default_samples():
    return Scenario.from_yaml(SCENARIO).samples(DT)


@pytest.mark.parametrize('axes', [3, 5])
@pytest.mark.parametrize('controller', CONTROLLERS)
def test_default_scenario_equals_python(default_samples, controller, axes):
    fast, reference = both(config_for(controller, axes), default_samples)
    assert_runs_equal(fast, reference)
    # The story happened: contact and three blows; the paper's laws split the tissue.
    assert reference.contact.any()
    assert np.count_nonzero(reference.blow_peak_n) == 3
    assert reference.split[-1] == (controller != 'model_following')


def test_model_following_integral_held_at_the_limit_equals_python(default_samples):
    # A command limit below the scenario's speeds: the integral's anti-windup path
    # (PhaseLead.advance with g = 0 on a limited axis) runs in both cores.
    config = config_for('model_following', 3, {'admittance': {'velocity_limit_m_s': 0.01}})
    fast, reference = both(config, default_samples)
    assert_runs_equal(fast, reference)
    assert np.any(np.abs(reference.command_m_s) == 0.01)


@pytest.mark.parametrize('name', ['twist_too_hard.yaml', 'push_through.yaml'])
@pytest.mark.parametrize('controller', CONTROLLERS)
def test_wall_scenarios_equal_python(name, controller):
    scenario = Scenario.from_yaml(SCENARIOS / name)
    axes = 5 if name.startswith('twist') else 3
    fast, reference = both(config_for(controller, axes), scenario.samples(DT))
    assert_runs_equal(fast, reference)


def test_walls_and_clipped_torque_are_reached():
    # The walls' third situation and the torque clip act in twist_too_hard,
    # and the translation walls in push_through, so the equality above covers them.
    config = config_for('two_dof', 5)
    run = Simulation(config, compiled=False).run(
        Scenario.from_yaml(SCENARIOS / 'twist_too_hard.yaml').samples(DT))
    hi = config['virtual_model']['rotation.workspace.max_rad']
    assert np.max(run.reference_position_m[:, 3]) > hi[0]
    assert np.max(np.abs(run.wrench[:, 4])) > config['virtual_model']['rotation.torque_limit_nm']
    push = Simulation(config_for('two_dof', 3), compiled=False).run(
        Scenario.from_yaml(SCENARIOS / 'push_through.yaml').samples(DT))
    y_max = config['virtual_model']['workspace.max_m'][1]
    assert np.max(push.reference_position_m[:, 1]) > y_max


@pytest.mark.parametrize('axes', [3, 5])
@pytest.mark.parametrize('controller', CONTROLLERS)
def test_hand_operator_in_the_loop_equals_python(controller, axes):
    path = SCENARIOS / 'hand_default.yaml'
    operator = load_operator(path, DT)
    fast = Simulation(config_for(controller, axes)).run(operator)
    # The hand ran inside the compiled loop: the Python operator sampled nothing.
    assert operator._next_k == 0
    reference = Simulation(config_for(controller, axes), compiled=False).run(
        load_operator(path, DT))
    assert_runs_equal(fast, reference)


def test_scripted_operator_object_equals_samples(default_samples):
    config = config_for('two_dof', 5)
    by_operator = Simulation(config).run(load_operator(SCENARIO, DT))
    assert_runs_equal(by_operator, Simulation(config, compiled=False).run(default_samples))


@pytest.mark.parametrize('member', [0, 5, 11])
@pytest.mark.parametrize('controller', CONTROLLERS)
def test_hand_grid_members_equal_python(member, controller):
    family = load_family(SCENARIOS / 'families' / 'hand_grid.yaml')
    members = family.members(DT)
    name, _, document = members[member % len(members)]
    fast, reference = both(config_for(controller),
                           lambda: operator_from_dict(document, DT, source=name))
    assert_runs_equal(fast, reference)


def test_disturbance_rejected_samples_and_the_exit_lookahead(default_samples):
    samples = default_samples.copy()
    samples[1000, 1] = np.nan          # rejected: the last good sample is used
    samples[1200, 0] = 1e6             # beyond the force range: rejected too
    samples[1300, 4] = np.inf          # a bad torque
    rng = np.random.default_rng(3)
    disturbance = rng.normal(0.0, 1e-3, (samples.shape[0], 5))
    config = config_for('two_dof', 5, {'virtual_model': {'situation.exit_lookahead_s': 0.05}})
    fast, reference = both(config, samples, disturbance=disturbance, start_ns=123)
    assert reference.meta['rejected_samples'] == 3
    assert_runs_equal(fast, reference)


def test_sensor_model_stays_python_and_equal(default_samples):
    config = config_for('model_following', 5, {'force_sensor': {
        'bandwidth.enabled': True, 'bias': (0.1, -0.2, 0.05, 0.0, 0.01, -0.01)}})
    fast, reference = both(config, default_samples)
    assert_runs_equal(fast, reference)


def test_imperfect_drive_runs_python():
    config = config_for('two_dof', 3, {'drive_sim': {'delay.command_s': 0.001}})
    assert not Simulation(config).compiled
    with pytest.raises(ValueError, match='imperfections'):
        Simulation(config, compiled=True)


SHIM = """
import sys, warnings
sys.modules['numba'] = None        # import numba now raises ImportError
warnings.simplefilter('always')
from chisel_analysis.config import load_config
from chisel_analysis.simulator import Simulation
from chisel_force_sensor.scenario import Scenario
import numpy as np
config = load_config({config!r}, {{'admittance': {{'controller': 'two_dof'}}}}, axes=3)
sim = Simulation(config)
run = sim.run(Scenario.from_yaml({scenario!r}).samples(0.001))
np.save({out!r}, run.drive_position_m)
print('compiled', sim.compiled)
"""


@pytest.mark.parametrize('how', ['import_fails', 'env_disables'])
def test_fallback_without_numba_is_one_line_and_the_python_result(tmp_path, how,
                                                                  default_samples):
    out = tmp_path / 'x.npy'
    env = dict(os.environ)
    code = SHIM.format(config=str(CONFIG), scenario=str(SCENARIO), out=str(out))
    if how == 'env_disables':
        env['CHISEL_NUMBA'] = '0'
        code = code.replace("sys.modules['numba'] = None", 'pass')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == 'compiled False'
    lines = [line for line in proc.stderr.splitlines() if 'compiled cycle unavailable' in line]
    assert len(lines) == 1, proc.stderr
    assert 'running the Python cores' in lines[0]
    reference = Simulation(config_for('two_dof'), compiled=False).run(default_samples)
    np.testing.assert_array_equal(np.load(out), reference.drive_position_m)
