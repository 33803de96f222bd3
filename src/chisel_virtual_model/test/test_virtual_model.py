import numpy as np
import pytest

from chisel_common.testing import held_input_response
from chisel_virtual_model.virtual_model import ModelParameters, VirtualModel, Walls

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


WALLS = Walls((-0.14,), (0.14,), 1.0e5, 900.0)


def test_a_push_beyond_the_wall_settles_at_its_static_deflection():
    # m x'' + (c + c_w) x' + k_w (x - 0.14) = F: at rest x = 0.14 + F / k_w.
    model = VirtualModel(CONTACT, AIR, DT, num_axes=1, walls=WALLS)
    model.reset(0.13)
    run(model, [20.0] * 3000, [False])
    np.testing.assert_allclose(model.position, [0.14 + 20.0 / 1.0e5], rtol=1e-9)
    np.testing.assert_allclose(model.velocity, [0.0], atol=1e-9)
    # The lower wall pushes back the same way.
    model.reset(-0.13)
    run(model, [-20.0] * 3000, [False])
    np.testing.assert_allclose(model.position, [-0.14 - 20.0 / 1.0e5], rtol=1e-9)


def test_beyond_the_wall_the_model_is_the_wall_oscillator():
    # From the wall at v0 with no force, m = 2, c = 20 + 900, k = 1e5 (just overdamped):
    # x - w = v0 (e^{r1 t} - e^{r2 t}) / (r1 - r2), r = -c/2m +- sqrt((c/2m)^2 - k/m) > 0.
    m, c, k, v0 = 2.0, 920.0, 1.0e5, 0.5
    root = np.sqrt((c / (2 * m))**2 - k / m)
    r1, r2 = -c / (2 * m) + root, -c / (2 * m) - root
    model = VirtualModel(CONTACT, AIR, DT, num_axes=1, walls=WALLS)
    model.reset(0.14, v0)
    model.advance([0.0], [False], [0.0])        # at the wall itself: still free (Eq 12)
    np.testing.assert_allclose(model.position, [0.14 - v0 * np.expm1(-10.0 * DT) / 10.0],
                               rtol=1e-12)
    model.reset(0.14 + 1e-12, v0)
    pos, vel = run(model, [0.0] * 50, [False])
    t = np.arange(50) * DT
    expected = v0 * (np.exp(r1 * t) - np.exp(r2 * t)) / (r1 - r2)
    np.testing.assert_allclose(pos[:, 0] - 0.14, expected, rtol=1e-6, atol=1e-11)
    np.testing.assert_allclose(vel[:, 0], v0 * (r1 * np.exp(r1 * t) - r2 * np.exp(r2 * t))
                               / (r1 - r2), rtol=1e-6, atol=1e-9)


def test_inside_the_walls_nothing_changes():
    bounded = VirtualModel(CONTACT, AIR, DT, walls=Walls((-0.14,) * 3, (0.14,) * 3, 1e5, 900.0))
    free = VirtualModel(CONTACT, AIR, DT)
    forces = np.random.default_rng(3).normal(0.0, 5.0, (500, 3))
    for model in (bounded, free):
        model.reset([0.0, -0.02, 0.1])
    a = run(bounded, forces, [False, True, False], z=[0.0, -0.02, 0.0])
    b = run(free, forces, [False, True, False], z=[0.0, -0.02, 0.0])
    assert np.abs(a[0]).max() < 0.14
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


@pytest.mark.parametrize('args, match', [
    (((0.1,), (0.1,), 1e5, 0.0), 'min_m must be below max_m'),
    (((-0.1,), (0.1,), 0.0, 0.0), 'stiffness_n_m'),
    (((-0.1,), (0.1,), 1e5, -1.0), 'damping_ns_m'),
])
def test_bad_walls_are_named(args, match):
    with pytest.raises(ValueError, match=match):
        Walls(*args)
    with pytest.raises(ValueError, match='expected 3 axes'):
        VirtualModel(CONTACT, AIR, DT, walls=Walls((-0.1,), (0.1,), 1e5, 0.0))
