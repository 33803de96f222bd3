"""The force sensor model against closed forms (docs/design.md, "The force sensor model")."""

import math

import numpy as np
import pytest

from chisel_common.params import ParameterError, resolve_parameters
from chisel_drive_sim.drive import Drive
from chisel_force_sensor.parameters import FORCE_SENSOR_PARAMETERS, make_sensor_model
from chisel_force_sensor.sensor_model import SensorModel

DT = 0.001
RNG = np.random.default_rng(20)


def _wrenches(n):
    return RNG.normal(0.0, 5.0, size=(n, 6))


def _step_response(t, f_hz, zeta):
    """Unit step response of w^2 / (s^2 + 2 zeta w s + w^2), from rest at t = 0."""
    w = 2.0 * math.pi * f_hz
    if zeta == 1.0:
        return 1.0 - math.exp(-w * t) * (1.0 + w * t)
    wd = w * math.sqrt(1.0 - zeta * zeta)
    return 1.0 - math.exp(-zeta * w * t) * (math.cos(wd * t)
                                            + zeta / math.sqrt(1.0 - zeta * zeta)
                                            * math.sin(wd * t))


def test_all_off_is_the_identity():
    sensor = SensorModel(DT, tare_history_samples=50)
    assert sensor.ideal and not sensor.needs_motion
    for k, f in enumerate(_wrenches(300)):
        out = sensor.step(f, [0.01 * k, 0.0, -0.2] if k % 2 else None)
        np.testing.assert_array_equal(out, f)
        assert out is not f


def test_default_parameters_are_the_ideal_sensor():
    params = resolve_parameters(FORCE_SENSOR_PARAMETERS, {})
    assert make_sensor_model(params).ideal


def test_bias_adds_exactly():
    bias = np.array([0.5, -1.25, 3.0, 0.01, -0.02, 0.125])
    sensor = SensorModel(DT, bias=bias)
    for f in _wrenches(100):
        np.testing.assert_array_equal(sensor.step(f), f + bias)


def test_drift_is_its_rate_times_t():
    rate = np.array([0.1, -0.05, 0.2, 0.001, 0.002, -0.003])
    sensor = SensorModel(DT, drift_per_s=rate)
    zero = np.zeros(6)
    for k in range(2000):
        np.testing.assert_allclose(sensor.step(zero), rate * (k * DT), rtol=1e-15, atol=0.0)
    sensor.reset()
    np.testing.assert_array_equal(sensor.step(zero), zero)


# One (natural frequency, damping ratio) per component: underdamped and
# critically damped, slow enough to see and at the default's kHz.
RESONANCES = [(50.0, 0.2), (120.0, 0.05), (30.0, 1.0), (1500.0, 0.05), (80.0, 0.7), (10.0, 1.0)]


def test_resonance_step_response_is_the_analytic_one():
    f_hz, zeta = zip(*RESONANCES)
    sensor = SensorModel(DT, natural_frequency_hz=f_hz, damping_ratio=zeta)
    one = np.ones(6)
    for k in range(400):
        out = sensor.step(one)
        # The sample held over the period ending at t_k: the step began at t_-1.
        expected = [_step_response((k + 1) * DT, f, z) for f, z in RESONANCES]
        np.testing.assert_allclose(out, expected, rtol=1e-9, atol=0.0)


def test_resonance_scales_and_starts_at_rest_after_reset():
    sensor = SensorModel(DT, natural_frequency_hz=100.0, damping_ratio=0.3)
    first = [sensor.step(np.full(6, 2.0)).copy() for _ in range(20)]
    sensor.reset()
    again = [sensor.step(np.full(6, 2.0)) for _ in range(20)]
    np.testing.assert_array_equal(first, again)
    expected = [2.0 * _step_response((k + 1) * DT, 100.0, 0.3) for k in range(20)]
    np.testing.assert_allclose(np.array(first)[:, 3], expected, rtol=1e-9)


def test_inertial_force_on_a_velocity_ramp():
    accel = np.array([0.5, -2.0, 1.5, 3.0, -4.0])    # m/s^2, then rad/s^2
    mass, inertia = 0.3, 0.002
    sensor = SensorModel(DT, inertial_mass_kg=mass, inertial_inertia_kg_m2=inertia)
    assert sensor.needs_motion
    hand = np.array([1.0, 2.0, 3.0, 0.1, 0.2, 0.3])
    for k in range(500):
        out = sensor.step(hand, accel * (k * DT))
        if k == 0:
            np.testing.assert_array_equal(out, hand)   # at rest before the run
            continue
        expected = hand - np.array([mass * accel[0], mass * accel[1], mass * accel[2], 0.0,
                                    inertia * accel[3], inertia * accel[4]])
        np.testing.assert_allclose(out, expected, rtol=1e-9, atol=1e-12)


def test_inertial_force_follows_the_drive_from_rest():
    # Eq 8 from rest with u held: v_k = K u (1 - e^(-k dt/T)), so the mean
    # acceleration over the last period is K u e^(-(k-1) dt/T) (1 - e^(-dt/T)) / dt.
    t_m, k_m, u = np.array([0.00493, 0.00491, 0.00576]), 1.0, np.array([0.1, -0.2, 0.05])
    drive = Drive(t_m, [k_m] * 3, DT, 0.76, [-0.145] * 3, [0.145] * 3, [0.0] * 3)
    mass = 0.4
    sensor = SensorModel(DT, inertial_mass_kg=mass)
    zero = np.zeros(6)
    for k in range(60):
        out = sensor.step(zero, drive.velocity)
        drive.step(u)
        if k == 0:
            continue
        a = k_m * u * np.exp(-(k - 1) * DT / t_m) * -np.expm1(-DT / t_m) / DT
        np.testing.assert_allclose(out[:3], -mass * a, rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(out[3:], 0.0)


def test_inertial_force_needs_the_velocity():
    sensor = SensorModel(DT, inertial_mass_kg=0.1)
    with pytest.raises(ValueError, match='drive_velocity'):
        sensor.step(np.zeros(6))


def test_tare_removes_the_bias_at_rest():
    bias = np.array([1.0, -2.0, 0.5, 0.01, 0.02, -0.03])
    sensor = SensorModel(DT, bias=bias, tare_history_samples=100)
    rest = [0.0, 0.0, 0.0]
    hand = _wrenches(200) * 0.01
    for f in hand[:100]:
        sensor.step(f, rest)
    result = sensor.tare(100)
    assert result.success, result.message
    np.testing.assert_allclose(result.offset, bias + hand[:100].mean(axis=0), rtol=1e-12)
    for f in hand[100:]:
        np.testing.assert_allclose(sensor.step(f, rest), f + bias - result.offset,
                                   rtol=1e-12, atol=1e-15)
    # A second tare averages the untared readings: it replaces the first.
    again = sensor.tare(100)
    np.testing.assert_allclose(again.offset, bias + hand[100:].mean(axis=0), rtol=1e-12)


@pytest.mark.parametrize('effects', [{}, {'bias': [1.0, -2.0, 0.5, 0.01, 0.02, -0.03]},
                                     {'natural_frequency_hz': 300.0, 'damping_ratio': 0.3}])
def test_step_values_is_step_as_a_list(effects):
    # The node's list step against step(): before and after a tare (the
    # history it keeps is the same readings), with and without an effect on.
    lists, arrays = (SensorModel(DT, tare_history_samples=60, **effects) for _ in range(2))
    assert lists.ideal == (not effects)
    rest = [0.0, 0.0, 0.0, 0.0, 0.0]
    for k, f in enumerate(_wrenches(400)):
        if k == 100:
            a, b = lists.tare(60), arrays.tare(60)
            assert a.success and b.success
            np.testing.assert_array_equal(a.offset, b.offset)
        got = lists.step_values(f.tolist(), rest)
        assert type(got) is list and len(got) == 6
        assert got == arrays.step(f, rest).tolist(), k
    with pytest.raises(ValueError, match=r'wrench must have shape \(6,\), got \(5,\)'):
        lists.step_values([0.0] * 5, rest)
    with pytest.raises(ValueError, match='3 or 5'):
        lists.step_values([0.0] * 6, [0.0])


def test_tare_refuses_when_the_chisel_moves():
    sensor = SensorModel(DT, bias=0.5, tare_history_samples=50, tare_max_speed_m_s=1e-3,
                         tare_max_rate_rad_s=1e-2)
    for k in range(50):
        sensor.step(np.zeros(6), [0.0, 0.002 if k == 10 else 0.0, 0.0, 0.0, 0.0])
    result = sensor.tare(50)
    assert not result.success and 'moves' in result.message
    np.testing.assert_array_equal(result.offset, 0.0)
    np.testing.assert_array_equal(sensor.step(np.zeros(6), [0.0] * 5), 0.5)
    assert sensor.tare(40).success      # the moving sample left the window
    for _ in range(50):
        sensor.step(np.zeros(6), [0.0, 0.0, 0.0, 0.0, -0.05])
    assert 'turns' in sensor.tare(50).message


def test_tare_refuses_without_a_window():
    sensor = SensorModel(DT, tare_history_samples=20)
    for _ in range(10):
        sensor.step(np.zeros(6), [0.0] * 3)
    assert 'only 10 samples' in sensor.tare(20).message
    assert 'longer than' in sensor.tare(21).message
    sensor.step(np.zeros(6))
    assert 'not measured' in sensor.tare(5).message
    with pytest.raises(ValueError, match='window_samples'):
        sensor.tare(0)


@pytest.mark.parametrize('kwargs, name', [
    ({'bias': [0.0] * 5}, 'bias'),
    ({'drift_per_s': [math.nan] * 6}, 'drift_per_s'),
    ({'natural_frequency_hz': 0.0}, 'natural_frequency_hz'),
    ({'natural_frequency_hz': 100.0, 'damping_ratio': -1.0}, 'damping_ratio'),
    ({'inertial_mass_kg': -0.1}, 'inertial_mass_kg'),
    ({'inertial_inertia_kg_m2': math.inf}, 'inertial_inertia_kg_m2'),
    ({'tare_history_samples': 1.5}, 'tare_history_samples'),
    ({'tare_max_speed_m_s': -1.0}, 'tare_max_speed_m_s'),
])
def test_construction_names_the_bad_argument(kwargs, name):
    with pytest.raises(ValueError, match=name):
        SensorModel(DT, **kwargs)


def test_step_checks_its_inputs():
    sensor = SensorModel(DT)
    with pytest.raises(ValueError, match='wrench'):
        sensor.step(np.zeros(3))
    with pytest.raises(ValueError, match='drive_velocity'):
        sensor.step(np.zeros(6), [0.0] * 4)


@pytest.mark.parametrize('name, value', [
    ('bias', (0.0,) * 5),
    ('drift_per_s', (100.0,) * 6),
    ('bandwidth.natural_frequency_hz', (0.0,) * 6),
    ('bandwidth.damping_ratio', (0.0,) * 6),
    ('inertial_mass_kg', -1.0),
    ('tare.window_samples', 0),
])
def test_bad_parameters_are_one_line_errors(name, value):
    with pytest.raises(ParameterError, match=name.replace('.', r'\.')) as err:
        resolve_parameters(FORCE_SENSOR_PARAMETERS, {name: value})
    assert '\n' not in str(err.value)


def test_parameters_build_the_model():
    params = resolve_parameters(FORCE_SENSOR_PARAMETERS, {
        'bias': (1.0, 0.0, 0.0, 0.0, 0.0, 0.0), 'bandwidth.enabled': True,
        'inertial_mass_kg': 0.2, 'tare.window_samples': 10})
    sensor = make_sensor_model(params)
    assert not sensor.ideal and sensor.needs_motion
    np.testing.assert_array_equal(sensor.natural_frequency_hz, 1500.0)
    assert sensor.tare_history_samples == 10
