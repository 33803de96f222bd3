import numpy as np
import pytest

from chisel_common.testing import held_input_response
from chisel_virtual_model.virtual_model import ModelParameters, VirtualModel

DT = 0.001
CONTACT = ModelParameters(100.0, 1.2e4, 3.6e5)   # Table 1 (a)
AIR = ModelParameters(2.0, 20.0, 0.0)            # Table 1 (b)


def contact_step(t):
    # Eq 10 with zeta = 1, w_n = 60, K = 1/k: x = K (1 - (1 + w_n t) e^{-w_n t})
    wn = 60.0
    return (1.0 / 3.6e5) * (1.0 - (1.0 + wn * t) * np.exp(-wn * t))


def contact_step_velocity(t):
    wn = 60.0
    return (1.0 / 3.6e5) * wn * wn * t * np.exp(-wn * t)


def air_step(t):
    # Eq 12: x = K (t - (1 - e^{-w_c t}) / w_c), K = 1/c, w_c = c/m = 10
    wc = 10.0
    return (1.0 / 20.0) * (t + np.expm1(-wc * t) / wc)


def air_step_velocity(t):
    return -(1.0 / 20.0) * np.expm1(-10.0 * t)


def run(model, forces, contact, z=0.0):
    pos, vel = [], []
    for f in forces:
        pos.append(model.position.copy())
        vel.append(model.velocity.copy())
        model.advance(f, contact, z)
    return np.array(pos), np.array(vel)


def test_table1_generalized_parameters():
    assert np.sqrt(CONTACT.stiffness_n_m / CONTACT.mass_kg) == pytest.approx(60.0)
    zeta = CONTACT.damping_ns_m / (2 * np.sqrt(CONTACT.mass_kg * CONTACT.stiffness_n_m))
    assert zeta == pytest.approx(1.0)
    assert AIR.damping_ns_m / AIR.mass_kg == pytest.approx(10.0)


@pytest.mark.parametrize('situation, contact, x_ref, v_ref', [
    ('contact', True, contact_step, contact_step_velocity),
    ('air', False, air_step, air_step_velocity),
])
def test_step_response_matches_analytic_solution(situation, contact, x_ref, v_ref):
    n = 1500
    model = VirtualModel(CONTACT, AIR, DT, num_axes=1)
    pos, vel = run(model, np.full((n, 1), 7.0), np.array([contact]))
    t = np.arange(n) * DT
    x, v = 7.0 * x_ref(t), 7.0 * v_ref(t)
    np.testing.assert_allclose(pos[:, 0], x, rtol=1e-9, atol=1e-9 * np.abs(x).max())
    np.testing.assert_allclose(vel[:, 0], v, rtol=1e-9, atol=1e-9 * np.abs(v).max())


@pytest.mark.parametrize('contact, x_ref', [(True, contact_step), (False, air_step)])
def test_held_sine_matches_continuous_solution(contact, x_ref):
    n = 1500
    t = np.arange(n) * DT
    f = 4.0 * np.sin(2 * np.pi * 3.0 * t)
    model = VirtualModel(CONTACT, AIR, DT, num_axes=1)
    pos, _ = run(model, f[:, None], np.array([contact]))
    ref = held_input_response(x_ref, f, DT)
    late = slice(n // 2, n)
    np.testing.assert_allclose(pos[late, 0], ref[late], rtol=0, atol=1e-9 * np.abs(ref).max())


def test_contact_spring_acts_about_the_supported_object():
    model = VirtualModel(CONTACT, AIR, DT, num_axes=1)
    z = 0.004
    model.reset(position_m=z)
    pos, _ = run(model, np.full((3000, 1), 36.0), np.array([True]), z=np.array([z]))
    assert pos[-1, 0] == pytest.approx(z + 36.0 / 3.6e5, rel=1e-6)


def test_modified_model_has_no_spring_eq19():
    model = VirtualModel(CONTACT, AIR, DT, num_axes=1, modified=True)
    n = 500
    pos, vel = run(model, np.full((n, 1), 12.0), np.array([True]))
    t = np.arange(n) * DT
    # m a + c v = F with m = 100, c = 1.2e4: a first-order lag plus integrator.
    wc, c = 120.0, 1.2e4
    expected = 12.0 / c * (t + np.expm1(-wc * t) / wc)
    np.testing.assert_allclose(pos[:, 0], expected, rtol=1e-9, atol=1e-9 * expected.max())


def test_switching_keeps_position_and_velocity():
    model = VirtualModel(CONTACT, AIR, DT, num_axes=2)
    for _ in range(100):
        model.advance([1.0, 1.0], [False, False], [0.0, 0.0])
    before = (model.position.copy(), model.velocity.copy())
    model.advance([0.0, 0.0], [True, False], [0.0, 0.0])
    # One step in either situation from the same state: position moves by ~v dt only.
    np.testing.assert_allclose(model.position, before[0] + before[1] * DT, rtol=1e-2)


@pytest.mark.parametrize('args, message', [
    ((0.0, 1.0, 1.0), 'mass_kg'), ((1.0, -1.0, 0.0), 'damping_ns_m'),
    ((1.0, 1.0, np.nan), 'stiffness_n_m'),
])
def test_bad_parameters(args, message):
    with pytest.raises(ValueError, match=message):
        ModelParameters(*args)
