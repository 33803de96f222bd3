"""ChiselingModel (one model cycle) against closed-form references and the blow rule.

References: Table 1 (b) in air, ``m dv/dt + c v = F`` from rest with ``F`` held,
gives ``v = F/c (1 - exp(-c t/m))`` and ``x = F/c (t - m/c (1 - exp(-c t/m)))``;
the low-pass filter gives ``F_v = F (1 - exp(-w_f t))``; a blow that ends moves
``z`` by Eq 15, ``6.38e-5 F_peak - 3.81e-4`` m, never negative, and ``z > delta`` is
the split (docs/design.md, "Blows, the supported object, the situation").
"""

import numpy as np
import pytest

from chisel_virtual_model.chiseling import ChiselingModel
from chisel_virtual_model.supported_object import BlowDetector, SupportedObject
from chisel_virtual_model.virtual_model import ModelParameters

DT = 0.001
CONTACT = ModelParameters(100.0, 1.2e4, 3.6e5)
AIR = ModelParameters(2.0, 20.0, 0.0)
BEHIND_TISSUE = [0.0, -0.02, 0.0]  # the drive 20 mm before the entry surface: in air


def _model(**kw):
    return ChiselingModel(CONTACT, AIR, 10.0, DT, chiseling_axis=1, **kw)


def _eq15(peak_n):
    return max(0.0, 6.38e-5 * peak_n - 3.81e-4)


@pytest.mark.parametrize('axis', [0, 1])
def test_in_air_the_reference_follows_the_first_order_response(axis):
    model = _model()
    force = 3.0
    f = [0.0, 0.0, 0.0]
    f[axis] = force
    outs = [model.step(f, BEHIND_TISSUE) for _ in range(1500)]
    t = np.arange(len(outs)) * DT
    m, c = AIR.mass_kg, AIR.damping_ns_m
    decay = -np.expm1(-c * t / m)
    v = np.array([o.reference_velocity_m_s[axis] for o in outs])
    x = np.array([o.reference_position_m[axis] for o in outs])
    np.testing.assert_allclose(v, force / c * decay, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(x, force / c * (t - m / c * decay), rtol=1e-9, atol=1e-15)
    assert not any(o.contact for o in outs)


@pytest.mark.parametrize('axis', [0, 1])
def test_the_next_state_is_the_first_order_response_one_period_on(axis):
    # Cycle k also gives the reference at t_k+1 (its ZOH step with F_k held): the
    # closed form at t + dt, and what cycle k+1 then outputs at t_k+1.
    model = _model()
    f = [0.0, 0.0, 0.0]
    f[axis] = 3.0
    outs = [model.step(f, BEHIND_TISSUE) for _ in range(500)]
    t = (np.arange(len(outs)) + 1) * DT
    m, c = AIR.mass_kg, AIR.damping_ns_m
    decay = -np.expm1(-c * t / m)
    v = np.array([o.reference_next_velocity_m_s[axis] for o in outs])
    x = np.array([o.reference_next_position_m[axis] for o in outs])
    np.testing.assert_allclose(v, 3.0 / c * decay, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(x, 3.0 / c * (t - m / c * decay), rtol=1e-9, atol=1e-15)
    for now, later in zip(outs, outs[1:]):
        assert np.array_equal(now.reference_next_velocity_m_s, later.reference_velocity_m_s)
        assert np.array_equal(now.reference_next_position_m, later.reference_position_m)


def test_the_next_state_in_contact_is_the_spring_s_step():
    # In the tissue (situation (a)) the next state is Eq 9's step with the spring,
    # m a + c v + k (x - z) = F, F held, from the reference's own state at t_k.
    # Table 1 (a) is critically damped (w_n = 60 rad/s): with d = x - z - F/k,
    # d(t) = (d0 + (v0 + w d0) t) exp(-w t), v(t) = (v0 - w t (v0 + w d0)) exp(-w t).
    model = _model()
    z = 0.002
    model.supported_object.position_m = z
    drive = [0.0, 0.003, 0.0]          # z <= x_d <= delta: in contact once F_v > 0
    force = 20.0                        # below the dead band: no blow
    outs = [model.step([0.0, force, 0.0], drive) for _ in range(30)]
    assert all(o.contact for o in outs[1:])
    m, c, k = CONTACT.mass_kg, CONTACT.damping_ns_m, CONTACT.stiffness_n_m
    w = np.sqrt(k / m)
    assert c == pytest.approx(2.0 * np.sqrt(k * m))
    for out in outs[1:]:
        d0 = out.reference_position_m[1] - z - force / k
        v0 = out.reference_velocity_m_s[1]
        decay = np.exp(-w * DT)
        x1 = z + force / k + (d0 + (v0 + w * d0) * DT) * decay
        v1 = (v0 - w * DT * (v0 + w * d0)) * decay
        assert out.reference_next_position_m[1] == pytest.approx(x1, rel=1e-9, abs=1e-15)
        assert out.reference_next_velocity_m_s[1] == pytest.approx(v1, rel=1e-9, abs=1e-15)


def test_the_filtered_force_is_the_held_low_pass_response():
    model = _model()
    outs = [model.step([0.0, 5.0, 0.0], BEHIND_TISSUE) for _ in range(400)]
    t = np.arange(len(outs)) * DT
    f_v = np.array([o.filtered_force_n[1] for o in outs])
    np.testing.assert_allclose(f_v, 5.0 * -np.expm1(-10.0 * t), rtol=1e-12, atol=1e-15)


def _blow(model, peak, drive=(0.0, 0.0, 0.0)):
    """Push a blow of ``peak`` N through the model; return the outputs of its samples."""
    return [model.step([0.0, f, 0.0], list(drive)) for f in (0.5 * peak, peak, 0.5 * peak, 0.0)]


def test_a_blow_that_ends_advances_z_by_eq15_at_that_cycle():
    model = _model()
    outs = _blow(model, 70.0)
    assert [o.blow_peak_n for o in outs] == [0.0, 0.0, 0.0, 70.0]  # ends below F_d - h = 28
    assert [o.supported_position_m for o in outs[:3]] == [0.0, 0.0, 0.0]
    assert outs[3].blow_advance_m == pytest.approx(_eq15(70.0), rel=1e-12)
    assert outs[3].supported_position_m == pytest.approx(0.004085, rel=1e-12)
    assert not outs[3].split


def test_a_blow_never_moves_z_backwards():
    # A dead band of 2 N lets a 4 N blow through; Eq 15 gives 6.38e-5*4 - 3.81e-4 < 0.
    model = _model(blow_detector=BlowDetector(2.0, 1.0))
    outs = [model.step([0.0, f, 0.0], [0.0, 0.0, 0.0]) for f in (4.0, 0.0)]
    assert outs[1].blow_peak_n == 4.0
    assert outs[1].blow_advance_m == 0.0 and outs[1].supported_position_m == 0.0


def test_a_blow_with_the_drive_before_z_does_not_advance():
    model = _model()
    outs = _blow(model, 80.0, drive=BEHIND_TISSUE)
    assert outs[3].blow_peak_n == 80.0 and outs[3].blow_advance_m == 0.0
    assert outs[3].supported_position_m == 0.0


def test_blows_split_the_tissue_when_z_passes_its_width():
    model = _model(supported_object=SupportedObject(width_m=0.01))
    z = 0.0
    for peak in (70.0, 75.0):
        outs = _blow(model, peak, drive=(0.0, z, 0.0))
        z += _eq15(peak)
        assert outs[3].supported_position_m == pytest.approx(z, rel=1e-12)
        assert not outs[3].split
    outs = _blow(model, 80.0, drive=(0.0, z, 0.0))
    z += _eq15(80.0)
    assert z > 0.01
    assert outs[3].split and outs[3].supported_position_m == pytest.approx(z, rel=1e-12)
    # Split is latched: the chiseling axis stays in air, further blows do nothing.
    after = _blow(model, 80.0, drive=(0.0, 0.005, 0.0))
    assert all(o.split and not o.contact for o in after)
    assert after[3].blow_advance_m == 0.0


def test_contact_holds_with_pressing_force_between_z_and_delta():
    model = _model()
    outs = [model.step([0.0, 1.0, 0.0], [0.0, 0.002, 0.0]) for _ in range(3)]
    # F_v is 0 at k = 0 (the filter's state), positive after: Eq 14 needs F_v > 0.
    assert [o.contact for o in outs] == [False, True, True]
    outs = [model.step([0.0, 1.0, 0.0], [0.0, 0.02, 0.0]) for _ in range(2)]
    assert not any(o.contact for o in outs)  # beyond delta


def test_bad_samples_are_rejected_and_the_last_good_one_used():
    model = _model()
    model.step([1.0, 2.0, 3.0], BEHIND_TISSUE)
    out = model.step([np.nan, 0.0, 0.0], BEHIND_TISSUE)
    assert out.rejected and list(out.force_n) == [1.0, 2.0, 3.0]
    out = model.step([0.0, 2500.0, 0.0], BEHIND_TISSUE)
    assert out.rejected and model.rejected_samples == 2


def test_resync_starts_the_models_from_the_drive_state_and_keeps_the_tissue():
    # Closed form in air from x0, v0 with F held: v = F/c + (v0 - F/c) e^(-ct/m),
    # x = x0 + F t / c + (v0 - F/c) m/c (1 - e^(-ct/m)).
    model = _model()
    for f in (0.5 * 70.0, 70.0, 0.5 * 70.0, 0.0):  # a blow at the surface advances z
        model.step([0.0, f, 0.0], [0.0, 0.0, 0.0])
    z = model.supported_object.position_m
    assert z == pytest.approx(_eq15(70.0))
    for _ in range(50):
        model.step([2.0, 0.0, 0.0], BEHIND_TISSUE)
    filtered = list(model.low_pass.values)
    x0, v0 = [0.03, -0.05, 0.01], [-0.04, 0.0, 0.02]
    model.resync(x0, v0)
    assert model.supported_object.position_m == z
    assert model.low_pass.values == filtered
    outs = [model.step([2.0, 0.0, 0.0], BEHIND_TISSUE) for _ in range(800)]
    t = np.arange(len(outs)) * DT
    m, c, force = AIR.mass_kg, AIR.damping_ns_m, 2.0
    decay = -np.expm1(-c * t / m)
    for name in ('reference', 'proper_feedforward'):
        # The reference is driven by the raw force (2 N held); the feed-forward
        # models by F_v, which is not: check their start only.
        pos = np.array([getattr(o, f'{name}_position_m') for o in outs])
        vel = np.array([getattr(o, f'{name}_velocity_m_s') for o in outs])
        np.testing.assert_allclose(pos[0], x0, rtol=0, atol=1e-15)
        np.testing.assert_allclose(vel[0], v0, rtol=0, atol=1e-15)
    v = np.array([o.reference_velocity_m_s[0] for o in outs])
    x = np.array([o.reference_position_m[0] for o in outs])
    np.testing.assert_allclose(v, force / c + (v0[0] - force / c) * (1 - decay), rtol=1e-9,
                               atol=1e-15)
    np.testing.assert_allclose(x, x0[0] + force / c * t + (v0[0] - force / c) * m / c * decay,
                               rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(outs[0].feedforward_position_m, x0, rtol=0, atol=1e-15)


def _pressed_model(lookahead_s):
    model = _model(supported_object=SupportedObject(exit_lookahead_s=lookahead_s))
    model.step([0.0, 1.0, 0.0], [0.0, 30e-6, 0.0])   # F_v becomes > 0
    return model


@pytest.mark.parametrize('lookahead_s, expected', [(0.0, True), (4e-3, True), (6e-3, False)])
def test_the_model_judges_the_drive_by_its_velocity_over_the_last_period(lookahead_s,
                                                                         expected):
    # The drive 30 um in the tissue, then 25 um: 5 mm/s out over the 1 ms period.
    # With tau = 4 ms it stops 5 um in (contact), with 6 ms 5 um before z (air).
    model = _pressed_model(lookahead_s)
    assert model.step([0.0, 1.0, 0.0], [0.0, 30e-6, 0.0]).contact
    assert model.step([0.0, 1.0, 0.0], [0.0, 25e-6, 0.0]).contact is expected


def test_reset_and_resync_start_the_drive_velocity_from_the_new_position():
    # A jump of the drive across a reset or a re-sync is no velocity: no exit.
    model = _pressed_model(0.02)
    model.resync([0.0, 1e-6, 0.0], [0.0, 0.0, 0.0])
    assert model.step([0.0, 1.0, 0.0], [0.0, 1e-6, 0.0]).contact
    model.reset([0.0, 5e-6, 0.0])
    model.step([0.0, 1.0, 0.0], [0.0, 5e-6, 0.0])
    assert model.step([0.0, 1.0, 0.0], [0.0, 5e-6, 0.0]).contact


@pytest.mark.parametrize('model_contact', [False, True])
def test_a_reference_in_the_tissue_feels_it_though_the_drive_is_in_air(model_contact):
    # The drive stays 1 mm before the tissue (Eq 14: air) while a constant 1 N
    # pushes the models in from 0.1 mm before it. Judged on the drive alone the
    # reference runs through the tissue at F / c_air; with model_contact it meets
    # the spring where its own position reaches z and settles at z + F / k_c
    # (docs/design.md, *Contact without chatter*).
    model = _model(supported_object=SupportedObject(model_contact=model_contact))
    model.reset([0.0, -1e-3, 0.0])
    model.reference.reset([0.0, -1e-4, 0.0])
    force = 1.0
    for _ in range(2000):
        out = model.step([0.0, force, 0.0], [0.0, -1e-3, 0.0])
        assert not out.contact
    x_ref = out.reference_position_m[1]
    if model_contact:
        assert x_ref == pytest.approx(force / CONTACT.stiffness_n_m, rel=1e-6)
    else:
        assert x_ref > 0.015   # 2 s at about 10 mm/s
    # The feed-forward models keep Eq 14 on the drive: in air throughout.
    assert out.feedforward_position_m[1] > 0.015


def _entering(lag_s):
    """A model whose proper feed-forward model is 0.3 mm ahead of a drive about to enter."""
    model = _model(entry_sync_lag_s=lag_s)
    model.reset([0.0, -2e-5, 0.0])
    model.proper_feedforward.x[1] = 3e-4      # the lead it gained on a slowed drive
    model.step([0.0, 1.0, 0.0], [0.0, -2e-5, 0.0])   # in air; F_v becomes > 0
    return model


def test_the_proper_feedforward_model_enters_contact_where_the_drive_will_rest():
    # The drive moves from 20 um before the surface to 10 um in over the period
    # (v_d = 30 mm/s): at the switch the model is put at x_d + lag v_d, its
    # velocity kept (docs/design.md, *Contact without chatter*).
    lag, v_d = 0.0054, 0.03
    synced, printed = _entering(lag), _entering(None)
    a = synced.step([0.0, 1.0, 0.0], [0.0, 1e-5, 0.0])
    b = printed.step([0.0, 1.0, 0.0], [0.0, 1e-5, 0.0])
    assert a.contact and b.contact
    assert a.proper_feedforward_position_m[1] == pytest.approx(1e-5 + lag * v_d, rel=1e-12)
    assert b.proper_feedforward_position_m[1] > 2.9e-4      # printed: its own lead kept
    for name in ('reference_position_m', 'feedforward_position_m', 'reference_velocity_m_s',
                 'feedforward_velocity_m_s', 'proper_feedforward_velocity_m_s'):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    # Only the switch re-syncs: the next cycle in contact continues from there.
    again = synced.step([0.0, 1.0, 0.0], [0.0, 2e-5, 0.0])
    assert again.contact
    assert again.proper_feedforward_position_m[1] != pytest.approx(2e-5 + lag * 0.01, rel=1e-6)
    assert abs(again.proper_feedforward_position_m[1] - a.proper_feedforward_position_m[1]) \
        < 1e-4
    # Out (beyond delta) and in again: a new switch, a new re-sync.
    assert not synced.step([0.0, 1.0, 0.0], [0.0, 0.02, 0.0]).contact
    synced.step([0.0, 1.0, 0.0], [0.0, -1e-5, 0.0])
    back = synced.step([0.0, 1.0, 0.0], [0.0, 1e-5, 0.0])
    assert back.contact
    assert back.proper_feedforward_position_m[1] == pytest.approx(1e-5 + lag * 0.02, rel=1e-12)


def test_a_negative_entry_lag_is_refused():
    with pytest.raises(ValueError, match='entry_sync_lag_s must be >= 0'):
        _model(entry_sync_lag_s=-0.001)
