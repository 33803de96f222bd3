"""Hand, mallet and operator: analytic references, order of sampling, one-line errors."""

import math
from pathlib import Path

import numpy as np
import pytest

from chisel_force_sensor.hand import (HandImpedance, IntendedMotion, Mallet, MalletBlow,
                                      Waypoint, min_jerk)
from chisel_force_sensor.operator import (HandOperator, ScriptedOperator, load_operator,
                                          operator_from_dict)
from chisel_force_sensor.scenario import Scenario, ScenarioError

WORKSPACE = Path(__file__).resolve().parents[3]
SCENARIOS = WORKSPACE / 'config' / 'scenarios'


def _pulse(mallet, dt, n, chisel_velocity=0.0):
    """Forces of ``n`` samples against a chisel moving at a constant velocity."""
    return np.array([mallet.force(k * dt, chisel_velocity * k * dt, chisel_velocity)
                     for k in range(n)])


# --------------------------------------------------------------------------- mallet
@pytest.mark.parametrize('m, k_c, v', [(0.3, 1.0e5, 0.43), (0.5, 3.0e4, 0.8), (0.2, 4.0e5, 0.3)])
def test_mallet_against_a_fixed_chisel_peak_and_duration(m, k_c, v):
    # Elastic impact of a mass on a linear spring: half a period of
    # sqrt(k_c/m), peak v sqrt(k_c m).
    dt = 1e-5
    mallet = Mallet(m, k_c, [MalletBlow(0.001, v)], dt)
    f = _pulse(mallet, dt, 4000)
    on = np.nonzero(f > 0.0)[0]
    duration = (on[-1] - on[0] + 1) * dt
    assert f.max() == pytest.approx(v * math.sqrt(k_c * m), rel=0.02)
    assert duration == pytest.approx(math.pi * math.sqrt(m / k_c), rel=0.02)


def test_mallet_samples_are_the_half_sine_at_the_sample_instants():
    # Contact begins between samples (t0 = 2.3 ms); the closed-form contact
    # gives the exact half-sine at every sample instant, here at 1 kHz.
    dt, m, k_c, v, t0 = 1e-3, 0.4, 2.0e4, 0.6, 0.0023
    w = math.sqrt(k_c / m)
    mallet = Mallet(m, k_c, [MalletBlow(t0, v)], dt)
    f = _pulse(mallet, dt, 40)
    t = np.arange(40) * dt
    tau = t - t0
    expected = np.where((tau >= 0) & (tau < math.pi / w), k_c * v / w * np.sin(w * tau), 0.0)
    np.testing.assert_allclose(f, expected, rtol=0, atol=1e-9 * k_c * v / w)
    # Momentum: the elastic blow transfers 2 m v to a fixed chisel.
    assert f.sum() * dt == pytest.approx(2.0 * m * v, rel=0.02)


def test_mallet_on_a_moving_chisel_sees_the_relative_speed():
    dt, m, k_c, v, vc = 1e-5, 0.3, 1.0e5, 0.5, 0.2
    mallet = Mallet(m, k_c, [MalletBlow(0.0, v)], dt)
    f = _pulse(mallet, dt, 2000, chisel_velocity=vc)
    assert f.max() == pytest.approx((v - vc) * math.sqrt(k_c * m), rel=0.02)
    # A chisel running away faster than the mallet is never hit.
    mallet = Mallet(m, k_c, [MalletBlow(0.0, v)], dt)
    assert not _pulse(mallet, dt, 200, chisel_velocity=0.6).any()


def test_mallet_blows_one_after_another():
    dt = 1e-4
    mallet = Mallet(0.3, 1.0e5, [MalletBlow(0.01, 0.4), MalletBlow(0.03, 0.5)], dt)
    f = _pulse(mallet, dt, 500)
    rising = np.nonzero(np.diff((f > 0).astype(int)) == 1)[0]
    assert len(rising) == 2
    assert f[:250].max() == pytest.approx(0.4 * math.sqrt(3e4), rel=0.02)
    assert f[250:].max() == pytest.approx(0.5 * math.sqrt(3e4), rel=0.02)
    with pytest.raises(ValueError, match='overlap'):
        Mallet(0.3, 1.0e5, [MalletBlow(0.01, 0.4), MalletBlow(0.012, 0.4)], dt)


# --------------------------------------------------------------------------- hand
def test_hand_force_is_spring_and_damper_about_the_intent():
    hand = HandImpedance((100.0, 300.0, 50.0), (2.0, 10.0, 1.0))
    f = hand.force([0.01, 0.002, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.004], [0.05, 0.0, 0.0])
    assert f == pytest.approx([100 * 0.01 - 2 * 0.05, 300 * 0.002 + 10 * 0.1, -50 * 0.004])


def test_min_jerk_intent():
    # Flash and Hogan: half way at s = 1/2 with peak speed 1.875 D/T.
    intent = IntendedMotion({'y': [Waypoint(1.0, -0.02), Waypoint(2.0, 0.0)],
                             'x': [Waypoint(0.0, 0.0), Waypoint(0.5, 0.01, 'linear')]})
    p, v = intent.evaluate(1, 1.5)
    assert p == pytest.approx(-0.01) and v == pytest.approx(1.875 * 0.02)
    assert intent.evaluate(1, 0.2) == (-0.02, 0.0)
    assert intent.evaluate(1, 3.0) == (0.0, 0.0)
    assert intent.evaluate(0, 0.25) == pytest.approx((0.005, 0.02))
    assert not intent.has_axis(2)
    assert min_jerk(0.0) == (0.0, 0.0) and min_jerk(1.0) == pytest.approx((1.0, 0.0))


def test_intent_on_arrays_is_the_scalar_evaluation_bit_for_bit():
    intent = IntendedMotion({'y': [Waypoint(0.3, -0.02), Waypoint(1.0, 0.0),
                                   Waypoint(1.4, 0.004, 'linear'), Waypoint(2.0, 0.003)],
                             'x': [Waypoint(0.5, 0.01)]})
    # Before, at and after every waypoint, and at the sample instants k dt.
    t = np.concatenate([np.arange(2500) * 0.001, [0.3, 1.0, 1.4, 2.0, -1.0, 9.0]])
    for i in (0, 1):
        p, v = intent.evaluate_many(i, t)
        expected = np.array([intent.evaluate(i, float(tj)) for tj in t])
        assert np.array_equal(p, expected[:, 0]) and np.array_equal(v, expected[:, 1])


def _hand_doc(**sections):
    body = {'name': 'h', 'duration_s': 1.0,
            'hand': {'stiffness_n_m': 300.0, 'damping_ns_m': [8.0, 10.0, 8.0],
                     'intent': {'y': [{'time_s': 0.0, 'position_m': 0.01}]}}}
    body.update(sections)
    return {'scenario': body}


def test_hand_operator_sample_uses_the_drive_state_and_adds_the_script():
    doc = _hand_doc(channels={'fx': [{'type': 'constant', 'start_s': 0.0, 'end_s': 1.0,
                                      'value': 0.5}],
                              'tz': [{'type': 'constant', 'start_s': 0.0, 'end_s': 1.0,
                                      'value': 0.1}]})
    op = load_operator(doc, 0.001)
    assert isinstance(op, HandOperator) and op.closed_loop
    w0 = op.sample(0, 0.0, [0.001, -0.02, 0.003], [0.0, 0.0, 0.0])
    # x and z hold where they were grabbed (sample 0); y aims at 10 mm.
    np.testing.assert_allclose(w0, [0.5, 300 * 0.03, 0.0, 0.0, 0.0, 0.1], atol=1e-12)
    w1 = op.sample(1, 0.001, [0.002, -0.02, 0.003], [0.1, 0.2, 0.0])
    np.testing.assert_allclose(w1, [0.5 - 300 * 0.001 - 8 * 0.1, 300 * 0.03 - 10 * 0.2, 0.0,
                                    0.0, 0.0, 0.1], atol=1e-12)
    # The same k with the same drive state again: the same wrench.
    np.testing.assert_array_equal(op.sample(1, 0.001, [0.002, -0.02, 0.003], [0.1, 0.2, 0.0]),
                                  w1)
    with pytest.raises(ValueError, match='in order'):
        op.sample(5, 0.005, [0, 0, 0], [0, 0, 0])
    with pytest.raises(ValueError, match='another drive state'):
        op.sample(1, 0.001, [0, 0, 0], [0, 0, 0])
    op.reset()
    np.testing.assert_array_equal(op.sample(0, 0.0, [0.001, -0.02, 0.003], [0, 0, 0]), w0)


def test_scripted_operator_is_the_scenario_bit_for_bit():
    op = load_operator(SCENARIOS / 'default.yaml', 0.001)
    assert isinstance(op, ScriptedOperator) and not op.closed_loop
    ref = Scenario.from_yaml(SCENARIOS / 'default.yaml').samples(0.001)
    assert op.num_samples() == ref.shape[0]
    for k in (0, 1, 1023, 1024, 4601, ref.shape[0] - 1):
        np.testing.assert_array_equal(op.sample(k, k * 0.001, [9.0] * 3, [9.0] * 3), ref[k])


def test_shipped_hand_scenario_loads():
    op = load_operator(SCENARIOS / 'hand_default.yaml', 0.001)
    assert isinstance(op, HandOperator) and len(op.mallet.blows) == 3


@pytest.mark.parametrize('change, path, message', [
    ({'hand': {'stiffness_n_m': -1.0, 'damping_ns_m': 1.0}}, 'scenario.hand.stiffness_n_m',
     'must be >= 0'),
    ({'hand': {'stiffness_n_m': [1.0, 2.0], 'damping_ns_m': 1.0}},
     'scenario.hand.stiffness_n_m', 'list of 3'),
    ({'hand': {'stiffness_n_m': 1.0, 'damping_ns_m': 1.0, 'stifness': 2}},
     'scenario.hand.stifness', 'unknown key'),
    ({'hand': {'stiffness_n_m': 1.0, 'damping_ns_m': 1.0,
               'intent': {'y': [{'time_s': 0.5, 'position_m': 0.0},
                                {'time_s': 0.5, 'position_m': 0.1}]}}},
     'scenario.hand.intent.y[1].time_s', 'must be > the previous'),
    ({'hand': {'stiffness_n_m': 1.0, 'damping_ns_m': 1.0,
               'intent': {'y': [{'time_s': 0.5, 'position_m': 0.0, 'shape': 'cubic'}]}}},
     'scenario.hand.intent.y[0].shape', 'unknown shape'),
    ({'mallet': {'mass_kg': 0.3, 'contact_stiffness_n_m': 1e5,
                 'blows': [{'time_s': 0.999, 'speed_m_s': 0.4}]}},
     'scenario.mallet.blows[0].time_s', 'ends after duration_s'),
    ({'mallet': {'mass_kg': 0.0, 'contact_stiffness_n_m': 1e5}}, 'scenario.mallet.mass_kg',
     'must be > 0'),
    ({'mallet': {'mass_kg': 0.3, 'contact_stiffness_n_m': 1e5, 'channel': 'tx'}},
     'scenario.mallet.channel', 'unknown channel'),
])
def test_bad_operator_sections_are_one_line_errors(change, path, message):
    doc = _hand_doc()
    doc['scenario'].pop('hand')
    doc['scenario'].update(change)
    with pytest.raises(ScenarioError) as info:
        operator_from_dict(doc, 0.001, source='op.yaml')
    text = str(info.value)
    assert '\n' not in text and text.startswith(f'op.yaml: {path}: ') and message in text


def test_scenario_alone_refuses_a_hand_with_a_pointer_to_the_operator():
    with pytest.raises(ScenarioError, match='load_operator') as info:
        Scenario.from_dict(_hand_doc())
    assert info.value.path == 'scenario.hand'


def test_scripted_errors_in_a_hand_scenario_keep_their_path():
    doc = _hand_doc(channels={'fy': [{'type': 'blow', 'time_s': 0.5, 'peak': 1.0,
                                      'width_s': -0.1}]})
    with pytest.raises(ScenarioError, match=r'scenario\.channels\.fy\[0\]\.width_s'):
        operator_from_dict(doc, 0.001)
