"""Tests for :mod:`chisel_force_sensor.scenario` (plain pytest, no ROS)."""

import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from chisel_force_sensor.scenario import (
    BLOCK_SIZE, CHANNELS, Blow, Scenario, ScenarioError, load_scenario)

# dt values that are powers of two make t_k = k * dt exact, so the boundary tests
# below test the interval semantics and not float rounding.
DT = 0.25


def one_profile(profile, channel='fy', duration_s=4.0, **extra):
    """Scenario with one profile on one channel and no noise."""
    body = {'name': 'test', 'duration_s': duration_s,
            'channels': {channel: [profile]}}
    body.update(extra)
    return Scenario.from_dict({'scenario': body})


def value_at(scenario, t_s, dt_s=DT, channel='fy'):
    k = round(t_s / dt_s)
    assert k * dt_s == t_s, 'test instants must be sample instants'
    return scenario.sample(k, dt_s)[CHANNELS.index(channel)]


# ---------------------------------------------------------------- profile values
def test_constant_value_and_half_open_interval():
    s = one_profile({'type': 'constant', 'start_s': 0.5, 'end_s': 1.0, 'value': 2.5})
    assert value_at(s, 0.25) == 0.0
    assert value_at(s, 0.5) == 2.5   # start included
    assert value_at(s, 0.75) == 2.5
    assert value_at(s, 1.0) == 0.0   # end excluded


def test_ramp_ends_and_midpoint():
    s = one_profile({'type': 'ramp', 'start_s': 1.0, 'end_s': 2.0, 'from': 2.0, 'to': -1.0})
    dt = 1.0 / 1024
    assert value_at(s, 1.0, dt) == 2.0
    np.testing.assert_allclose(value_at(s, 1.5, dt), 0.5, rtol=0, atol=1e-15)
    # The last sample before the end lies one dt short of 'to' on the line.
    np.testing.assert_allclose(value_at(s, 2.0 - dt, dt), -1.0 + 3.0 * dt, atol=1e-14)
    assert value_at(s, 2.0, dt) == 0.0
    assert value_at(s, 1.0 - dt, dt) == 0.0


def test_sine_quarter_period_phase_offset_and_local_time():
    # 0.5 Hz: period 2 s, quarter period 0.5 s after start_s.
    s = one_profile({'type': 'sine', 'start_s': 1.0, 'end_s': 4.0, 'amplitude': 3.0,
                     'frequency_hz': 0.5})
    np.testing.assert_allclose(value_at(s, 1.5), 3.0, rtol=1e-15)
    np.testing.assert_allclose(value_at(s, 2.0), 0.0, atol=1e-15)
    np.testing.assert_allclose(value_at(s, 2.5), -3.0, rtol=1e-15)
    assert value_at(s, 1.0) == 0.0  # sin(0) at the start: local time, not absolute
    s = one_profile({'type': 'sine', 'start_s': 0.0, 'end_s': 4.0, 'amplitude': 3.0,
                     'frequency_hz': 0.5, 'phase_rad': math.pi / 2, 'offset': 1.0})
    np.testing.assert_allclose(value_at(s, 0.0), 4.0, rtol=1e-15)   # cos(0)
    np.testing.assert_allclose(value_at(s, 1.0), -2.0, rtol=1e-15)  # cos(pi)


def test_chirp_instantaneous_phase():
    # f0 = 0, f1 = 2 Hz over T = 2 s: phi(tau) = 2 pi (tau**2 / 2) = pi tau**2.
    s = one_profile({'type': 'chirp', 'start_s': 1.0, 'end_s': 3.0, 'amplitude': 2.0,
                     'f0_hz': 0.0, 'f1_hz': 2.0})
    dt = 1.0 / 1024
    np.testing.assert_allclose(value_at(s, 1.5, dt), 2.0 * math.sin(math.pi / 4), rtol=1e-14)
    np.testing.assert_allclose(value_at(s, 2.0, dt), 0.0, atol=1e-14)       # phi = pi
    np.testing.assert_allclose(value_at(s, 2.5, dt), 2.0 * math.sin(2.25 * math.pi),
                               rtol=1e-14)
    assert value_at(s, 3.0, dt) == 0.0
    # f0 = 1, f1 = 3 Hz over T = 1 s: phi(tau) = 2 pi (tau + tau**2); at tau = 0.25
    # that is 2 pi * 0.3125 = 0.625 pi.
    s = one_profile({'type': 'chirp', 'start_s': 0.0, 'end_s': 1.0, 'amplitude': 1.0,
                     'f0_hz': 1.0, 'f1_hz': 3.0, 'offset': 0.5})
    np.testing.assert_allclose(value_at(s, 0.25), 0.5 + math.sin(0.625 * math.pi),
                               rtol=1e-14)


def test_blow_half_sine():
    s = one_profile({'type': 'blow', 'time_s': 2.0, 'peak': 80.0, 'width_s': 0.5})
    assert value_at(s, 1.75) == 0.0
    assert value_at(s, 2.0) == 0.0                       # sin(0) at the start
    np.testing.assert_allclose(value_at(s, 2.25), 80.0, rtol=1e-15)  # middle: the peak
    np.testing.assert_allclose(value_at(s, 2.125, 1.0 / 64), 80.0 * math.sin(math.pi / 4),
                               rtol=1e-15)
    assert value_at(s, 2.5) == 0.0                       # end excluded
    assert s.blows() == [Blow('fy', 2.0, 80.0, 0.5)]


def test_profiles_add_and_land_on_their_channel():
    s = Scenario.from_dict({'scenario': {
        'name': 'sum', 'duration_s': 2.0, 'channels': {
            'fy': [{'type': 'constant', 'start_s': 0.0, 'end_s': 1.0, 'value': 2.0},
                   {'type': 'sine', 'start_s': 0.5, 'end_s': 2.0, 'amplitude': 1.0,
                    'frequency_hz': 0.5}],
            'tz': [{'type': 'constant', 'start_s': 0.25, 'end_s': 0.75, 'value': -0.5}]}}})
    np.testing.assert_allclose(s.sample(2, DT), [0, 2.0, 0, 0, 0, -0.5], atol=0)
    # t = 0.75: constant 2 plus sine at tau = 0.25, i.e. sin(pi/4); tz ended.
    np.testing.assert_allclose(s.sample(3, DT), [0, 2.0 + math.sin(math.pi / 4), 0, 0, 0, 0],
                               rtol=1e-15)
    # t = 1.0: the constant has ended (end excluded), the sine is at its crest.
    np.testing.assert_allclose(s.sample(4, DT), [0, 1.0, 0, 0, 0, 0], rtol=1e-15)


def test_blows_listed_in_time_order():
    s = Scenario.from_dict({'scenario': {
        'name': 'blows', 'duration_s': 3.0, 'channels': {
            'fy': [{'type': 'blow', 'time_s': 2.0, 'peak': 60.0, 'width_s': 0.01},
                   {'type': 'blow', 'time_s': 1.0, 'peak': 40.0, 'width_s': 0.02}],
            'fx': [{'type': 'blow', 'time_s': 1.5, 'peak': 5.0, 'width_s': 0.01}]}}})
    assert s.blows() == [('fy', 1.0, 40.0, 0.02), ('fx', 1.5, 5.0, 0.01),
                         ('fy', 2.0, 60.0, 0.01)]


# ---------------------------------------------------------------- sampling
def test_num_samples():
    s = one_profile({'type': 'constant', 'start_s': 0.0, 'end_s': 1.0, 'value': 1.0},
                    duration_s=9.0)
    assert s.num_samples(0.001) == 9000   # 9.0 / 0.001 is not exactly 9000 in floats
    assert s.num_samples(0.3) == 30
    assert s.num_samples(4.0) == 3        # k * dt < 9: k = 0, 1, 2
    assert s.num_samples(100.0) == 1
    assert s.samples(0.001).shape == (9000, 6)


def test_past_the_end_is_zero_plus_noise():
    s = one_profile({'type': 'constant', 'start_s': 0.0, 'end_s': 4.0, 'value': 1.0})
    n = s.num_samples(DT)
    assert s.sample(n - 1, DT)[1] == 1.0
    np.testing.assert_array_equal(s.sample(n, DT), np.zeros(6))
    np.testing.assert_array_equal(s.sample(10 ** 9, DT), np.zeros(6))
    noisy = one_profile({'type': 'constant', 'start_s': 0.0, 'end_s': 4.0, 'value': 1.0},
                        noise={'force_std_n': 1.0, 'seed': 3})
    quiet = Scenario.from_dict({'scenario': {'name': 'n', 'duration_s': 4.0,
                                             'noise': {'force_std_n': 1.0, 'seed': 3}}})
    np.testing.assert_array_equal(noisy.sample(n + 5, DT), quiet.sample(n + 5, DT))


def rich_scenario(seed=11, duration_s=2.5):
    return Scenario.from_dict({'scenario': {
        'name': 'rich', 'duration_s': duration_s,
        'noise': {'force_std_n': 0.05, 'torque_std_nm': 0.002, 'seed': seed},
        'channels': {
            'fy': [{'type': 'constant', 'start_s': 0.0, 'end_s': 1.0, 'value': 2.0},
                   {'type': 'ramp', 'start_s': 1.0, 'end_s': 1.5, 'from': 2.0, 'to': -1.0},
                   {'type': 'sine', 'start_s': 0.0, 'end_s': 2.0, 'amplitude': 1.0,
                    'frequency_hz': 0.5, 'phase_rad': 0.3, 'offset': 0.1},
                   {'type': 'chirp', 'start_s': 0.2, 'end_s': 2.4, 'amplitude': 1.0,
                    'f0_hz': 0.1, 'f1_hz': 5.0},
                   {'type': 'blow', 'time_s': 1.2345, 'peak': 80.0, 'width_s': 0.01}],
            'tx': [{'type': 'sine', 'start_s': 0.1, 'end_s': 2.5, 'amplitude': 0.2,
                    'frequency_hz': 3.0}]}}})


def test_sample_equals_samples_bit_for_bit_in_any_order():
    dt = 0.001
    s = rich_scenario()
    all_samples = s.samples(dt)
    n = s.num_samples(dt)
    assert n == 2500 > 2 * BLOCK_SIZE   # crosses block boundaries
    in_order = np.array([s.sample(k, dt) for k in range(n)])
    assert np.array_equal(in_order, all_samples)
    fresh = rich_scenario()
    order = np.random.default_rng(0).permutation(n)
    shuffled = np.empty_like(all_samples)
    for k in order:
        shuffled[k] = fresh.sample(int(k), dt)
    assert np.array_equal(shuffled, all_samples)
    # A returned sample is a copy: changing it changes nothing inside.
    row = s.sample(7, dt)
    row[:] = 1e9
    assert np.array_equal(s.sample(7, dt), all_samples[7])
    # The node's list of the same sample, kept (prefetched) blocks or not.
    assert [fresh.sample_list(k, dt) for k in range(n)] == all_samples.tolist()
    kept = rich_scenario()
    kept.prefetch(dt, n)
    listed = kept.sample_list(7, dt)
    listed[:] = [1e9] * 6
    assert [kept.sample_list(k, dt) for k in range(n)] == all_samples.tolist()


def test_prefetched_blocks_are_the_same_samples_and_are_not_evaluated_again(monkeypatch):
    # A realtime sensor evaluates the run's blocks before it samples; sampling
    # then evaluates nothing inside the covered range, and returns the values
    # samples() returns, bit for bit (and after the range, as before).
    dt = 0.001
    want = rich_scenario().samples(dt)
    s = rich_scenario()
    s.prefetch(dt, 2 * BLOCK_SIZE)
    evaluated = []
    evaluate = s._evaluate_block
    monkeypatch.setattr(s, '_evaluate_block', lambda b, d: evaluated.append(b) or evaluate(b, d))
    got = np.array([s.sample(k, dt) for k in range(len(want))])
    assert np.array_equal(got, want)
    assert evaluated == [2]  # the block past the prefetched two, at its first sample
    row = s.sample(5, dt)  # a copy, as ever
    row[:] = 1e9
    assert np.array_equal(s.sample(5, dt), want[5])


def test_noise_is_deterministic_and_seeded():
    dt = 0.001
    a = rich_scenario(seed=11).samples(dt)
    b = rich_scenario(seed=11).samples(dt)
    c = rich_scenario(seed=12).samples(dt)
    assert np.array_equal(a, b)
    assert not np.any(a == c)


def test_noise_depends_on_k_only():
    s = Scenario.from_dict({'scenario': {'name': 'n', 'duration_s': 1.0,
                                         'noise': {'force_std_n': 1.0, 'seed': 5}}})
    np.testing.assert_array_equal(s.sample(1500, 0.001), s.sample(1500, 0.0005))


def test_noise_statistics():
    force_std, torque_std = 0.05, 0.002
    s = Scenario.from_dict({'scenario': {
        'name': 'noise', 'duration_s': 20.0,
        'noise': {'force_std_n': force_std, 'torque_std_nm': torque_std, 'seed': 7}}})
    x = s.samples(0.001)
    n = x.shape[0]
    assert n == 20000
    expected = np.array([force_std] * 3 + [torque_std] * 3)
    np.testing.assert_allclose(x.std(axis=0), expected, rtol=0.05)
    # Mean within 4 standard errors of 0.
    assert np.all(np.abs(x.mean(axis=0)) < 4.0 * expected / math.sqrt(n))
    # Axes are independent of each other.
    corr = np.corrcoef(x.T)
    assert np.all(np.abs(corr - np.eye(6)) < 0.05)


def test_no_noise_section_means_exact_profile_values():
    s = one_profile({'type': 'constant', 'start_s': 0.0, 'end_s': 4.0, 'value': 1.5})
    x = s.samples(DT)
    np.testing.assert_array_equal(x, np.tile([0, 1.5, 0, 0, 0, 0], (x.shape[0], 1)))
    assert s.noise == (0.0, 0.0, 0)


def test_sample_arguments_are_checked():
    s = rich_scenario()
    with pytest.raises(ValueError, match='k'):
        s.sample(-1, 0.001)
    with pytest.raises(TypeError, match='k'):
        s.sample(1.0, 0.001)
    with pytest.raises(ValueError, match='k'):
        s.sample_list(-1, 0.001)
    with pytest.raises(ValueError, match='dt_s'):
        s.sample(0, 0.0)
    with pytest.raises(ValueError, match='dt_s'):
        s.samples(float('nan'))


# ---------------------------------------------------------------- files
GOOD_YAML = """\
scenario:
  name: default
  description: free text
  duration_s: 9.0
  noise:
    force_std_n: 0.05
    torque_std_nm: 2e-3
    seed: 7
  channels:
    fy:
      - {type: constant, start_s: 0.0, end_s: 1.0, value: 2.0}
      - {type: blow, time_s: 5.0, peak: 80.0, width_s: 1e-2}
"""


def test_from_yaml_and_load_scenario(tmp_path):
    path = tmp_path / 'default.yaml'
    path.write_text(GOOD_YAML)
    s = Scenario.from_yaml(path)
    assert (s.name, s.description, s.duration_s) == ('default', 'free text', 9.0)
    assert s.noise == (0.05, 0.002, 7)   # '2e-3' read as the float it means
    assert s.blows() == [('fy', 5.0, 80.0, 0.01)]
    assert s.source == str(path)
    assert np.array_equal(load_scenario(str(path)).samples(0.001), s.samples(0.001))
    assert load_scenario(s) is s
    with pytest.raises(TypeError):
        load_scenario(42)


def bad_profile(profile_line):
    return GOOD_YAML.replace('{type: constant, start_s: 0.0, end_s: 1.0, value: 2.0}',
                             profile_line)


BAD_FILES = {
    'unknown channel': (
        GOOD_YAML.replace('    fy:', '    fq:'), 'scenario.channels.fq', 'unknown channel'),
    'unknown profile type': (
        bad_profile('{type: step, start_s: 0.0, end_s: 1.0, value: 2.0}'),
        'scenario.channels.fy[0].type', "unknown profile type 'step'"),
    'unknown key': (
        bad_profile('{type: constant, start_s: 0.0, end_s: 1.0, vale: 2.0}'),
        'scenario.channels.fy[0].vale', 'unknown key'),
    'negative width': (
        GOOD_YAML.replace('width_s: 1e-2', 'width_s: -0.01'),
        'scenario.channels.fy[1].width_s', 'must be > 0, got -0.01'),
    'end before start': (
        bad_profile('{type: ramp, start_s: 1.0, end_s: 0.5, from: 0, to: 1}'),
        'scenario.channels.fy[0].end_s', 'must be > start_s'),
    'end after duration': (
        bad_profile('{type: constant, start_s: 0.0, end_s: 9.5, value: 2.0}'),
        'scenario.channels.fy[0].end_s', 'must be <= duration_s'),
    'blow after duration': (
        GOOD_YAML.replace('time_s: 5.0', 'time_s: 8.995'),
        'scenario.channels.fy[1].width_s', 'after duration_s'),
    'missing field': (
        bad_profile('{type: sine, start_s: 0.0, end_s: 1.0, amplitude: 2.0}'),
        'scenario.channels.fy[0].frequency_hz', 'missing required field'),
    'missing type': (
        bad_profile('{start_s: 0.0, end_s: 1.0, value: 2.0}'),
        'scenario.channels.fy[0].type', 'missing required field'),
    'non-numeric': (
        bad_profile('{type: constant, start_s: 0.0, end_s: 1.0, value: two}'),
        'scenario.channels.fy[0].value', "must be a number, got 'two'"),
    'bool is not a number': (
        bad_profile('{type: constant, start_s: 0.0, end_s: 1.0, value: true}'),
        'scenario.channels.fy[0].value', 'must be a number'),
    'NaN': (
        bad_profile('{type: constant, start_s: 0.0, end_s: 1.0, value: .nan}'),
        'scenario.channels.fy[0].value', 'must be finite'),
    'zero duration': (
        GOOD_YAML.replace('duration_s: 9.0', 'duration_s: 0'),
        'scenario.duration_s', 'must be > 0'),
    'negative noise std': (
        GOOD_YAML.replace('force_std_n: 0.05', 'force_std_n: -0.05'),
        'scenario.noise.force_std_n', 'must be >= 0'),
    'non-integer seed': (
        GOOD_YAML.replace('seed: 7', 'seed: 7.5'), 'scenario.noise.seed', 'must be an integer'),
    'missing name': (
        GOOD_YAML.replace('  name: default\n', ''), 'scenario.name', 'missing required field'),
    'unknown scenario key': (
        GOOD_YAML.replace('  duration_s:', '  durations: 1\n  duration_s:'),
        'scenario.durations', 'unknown key'),
    'channel not a list': (
        GOOD_YAML.replace('    fy:\n', '    fx: 3\n    fy:\n'),
        'scenario.channels.fx', 'must be a list'),
    'duplicate key': (
        GOOD_YAML.replace('  duration_s: 9.0\n', '  duration_s: 9.0\n  duration_s: 5.0\n'),
        'line 5', 'duplicate key'),
    'not YAML': ('scenario: [unclosed\n', 'line', 'not valid YAML'),
    'no scenario key': ('name: x\n', 'name', 'unknown key'),
}


@pytest.mark.parametrize('text, path, message', BAD_FILES.values(), ids=BAD_FILES.keys())
def test_bad_file_names_the_field(tmp_path, text, path, message):
    file = tmp_path / 'bad.yaml'
    file.write_text(text)
    with pytest.raises(ScenarioError) as info:
        Scenario.from_yaml(file)
    text = str(info.value)
    assert '\n' not in text
    assert str(file) in text
    assert path in text
    assert message in text


def test_missing_file_names_the_file(tmp_path):
    file = tmp_path / 'nowhere.yaml'
    with pytest.raises(ScenarioError, match='nowhere.yaml'):
        load_scenario(file)


def test_bad_dict_names_the_field():
    with pytest.raises(ScenarioError) as info:
        Scenario.from_dict({'scenario': {'name': 'x', 'duration_s': 1.0,
                                         'channels': {'fy': [{'type': 'blow', 'time_s': 0.5,
                                                              'peak': 9.0, 'width_s': -0.01}]}}})
    assert str(info.value) == '<dict>: scenario.channels.fy[0].width_s: must be > 0, got -0.01'
    assert info.value.path == 'scenario.channels.fy[0].width_s'
    with pytest.raises(ScenarioError, match='scenario: missing required field'):
        Scenario.from_dict({})


def test_core_does_not_import_rclpy():
    code = textwrap.dedent("""
        import sys
        import chisel_force_sensor.scenario
        assert 'rclpy' not in sys.modules
    """)
    subprocess.run([sys.executable, '-c', code], check=True, env=None)
