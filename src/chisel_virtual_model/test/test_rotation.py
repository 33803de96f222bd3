"""The rotational virtual model of phi_y, phi_z against closed-form answers."""

import math

import numpy as np
import pytest

from chisel_virtual_model.chiseling import ChiselingModel
from chisel_virtual_model.rotation import RotationalModel
from chisel_virtual_model.virtual_model import ModelParameters, Walls

DT = 0.001
AIR = ModelParameters(0.05, 0.5)            # J [kg m^2], c [N m s/rad]
CUT = ModelParameters(0.36, 14.4, 144.0)    # in the cut: + k [N m/rad]


def _model(**kw):
    return RotationalModel(CUT, AIR, 10.0, DT, **kw)


def test_a_held_torque_in_air_spins_up_as_the_first_order_solution():
    # J dw/dt + c w = tau: w(t) = tau/c (1 - exp(-c t / J)), phi = integral of w.
    model, tau = _model(), 0.2
    n = 300
    for _ in range(n):
        model.advance([tau, -tau], [0.0, 0.0], in_cut=False)
    t = n * DT
    a = AIR.damping_ns_m / AIR.mass_kg
    w = tau / AIR.damping_ns_m * (1.0 - math.exp(-a * t))
    phi = tau / AIR.damping_ns_m * (t - (1.0 - math.exp(-a * t)) / a)
    ref = model.reference
    assert ref.v == pytest.approx([w, -w], rel=1e-12)
    assert ref.x == pytest.approx([phi, -phi], rel=1e-12)


def test_in_the_cut_the_blade_settles_at_tau_over_k_from_the_angle_it_entered_with():
    model = _model()
    entry = [0.1, -0.2]
    model.reset(entry)
    for _ in range(3000):   # 3 s: omega_n = 20 rad/s, critically damped
        model.advance([1.44, 0.72], entry, in_cut=True)
    assert model.rest_angle_rad == entry
    expected = [entry[0] + 1.44 / 144.0, entry[1] + 0.72 / 144.0]
    assert model.reference.x == pytest.approx(expected, abs=1e-9)
    # The modified model (Eq 19) has no spring: it keeps turning.
    assert model.feedforward.x[0] > expected[0] + 0.01


def test_the_rest_angle_is_the_drive_angle_at_the_first_cycle_in_the_cut():
    model = _model()
    model.advance([0.0, 0.0], [0.3, 0.4], in_cut=False)
    model.advance([0.0, 0.0], [0.5, 0.6], in_cut=True)
    model.advance([0.0, 0.0], [0.7, 0.8], in_cut=True)
    assert model.rest_angle_rad == [0.5, 0.6]
    model.advance([0.0, 0.0], [0.9, 1.0], in_cut=False)
    model.advance([0.0, 0.0], [1.1, 1.2], in_cut=True)
    assert model.rest_angle_rad == [1.1, 1.2]


def test_the_torque_is_clipped_to_the_display_range():
    clipped, exact = _model(torque_limit_nm=7.5), _model(torque_limit_nm=7.5)
    for _ in range(50):
        clipped.advance([20.0, -9.0], [0.0, 0.0], in_cut=False)
        exact.advance([7.5, -7.5], [0.0, 0.0], in_cut=False)
    assert clipped.reference.x == exact.reference.x
    assert clipped.low_pass.values == exact.low_pass.values
    with pytest.raises(ValueError, match='torque_limit_nm'):
        _model(torque_limit_nm=0.0)


def test_a_wall_holds_the_wanted_angle_before_the_stop():
    walls = Walls((-1.047198, -1.047198), (1.047198, 1.047198), 2500.0, 22.0)
    model = _model(walls=walls)
    for _ in range(5000):
        model.advance([7.5, -7.5], [0.0, 0.0], in_cut=False)
    # At rest against the wall spring: 7.5 N m / 2500 N m/rad beyond it.
    assert model.reference.x == pytest.approx([1.047198 + 0.003, -1.047198 - 0.003], abs=1e-6)


def _chiseling(rotation=None):
    air, contact = ModelParameters(2.0, 20.0), ModelParameters(100.0, 1.2e4, 3.6e5)
    return ChiselingModel(contact, air, 10.0, DT, rotation=rotation)


def test_five_axes_leave_the_translations_bit_for_bit():
    three, five = _chiseling(), _chiseling(_model())
    rng = np.random.default_rng(3)
    x3, x5 = [0.0, -0.02, 0.0], [0.0, -0.02, 0.0, 0.1, -0.1]
    three.reset(x3)
    five.reset(x5)
    for k in range(2000):
        f = rng.normal(0.0, 2.0, 3)
        f[1] += 40.0 if k % 400 == 200 else 0.0   # blows
        a = three.step(f, x3)
        b = five.step(list(f) + [0.3, -0.2], x5)
        for name in ('reference_position_m', 'feedforward_velocity_m_s', 'filtered_force_n'):
            assert np.array_equal(getattr(a, name), getattr(b, name)[:3])
        assert (a.contact, a.split) == (b.contact, b.split)
    assert b.reference_position_m.shape == (5,)


def test_a_bad_torque_is_rejected_like_a_bad_force():
    model = _chiseling(_model())
    model.reset([0.0] * 5)
    model.step([0.0, 0.0, 0.0, 0.1, 0.1], [0.0] * 5)
    out = model.step([0.0, 0.0, 0.0, math.nan, 0.1], [0.0] * 5)
    assert out.rejected and model.rejected_samples == 1
    out = model.step([0.0, 0.0, 0.0, 500.0, 0.1], [0.0] * 5)   # beyond the 100 N m range
    assert out.rejected and model.rejected_samples == 2
    assert out.force_n.tolist() == [0.0, 0.0, 0.0, 0.1, 0.1]
