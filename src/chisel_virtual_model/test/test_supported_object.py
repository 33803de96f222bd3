import numpy as np
import pytest

from chisel_virtual_model.chiseling import ChiselingModel
from chisel_virtual_model.supported_object import BlowDetector, SupportedObject
from chisel_virtual_model.virtual_model import ModelParameters

DT = 0.001


def eq15(peak):
    return 6.38e-5 * peak - 3.81e-4


def test_blow_detector_reports_peak_once_at_the_end_with_hysteresis():
    det = BlowDetector(30.0, 2.0)
    forces = [0, 10, 29.9, 30, 55, 70, 40, 29, 28.5, 27.9, 20, 0]
    peaks = [det.step(f) for f in forces]
    assert peaks == [0, 0, 0, 0, 0, 0, 0, 0, 0, 70, 0, 0]


def test_force_below_dead_band_is_no_blow():
    det = BlowDetector(30.0, 2.0)
    assert all(det.step(f) == 0 for f in [0, 29.99, 15, 29.99, 0])


def test_chattering_around_the_dead_band_is_one_blow():
    det = BlowDetector(30.0, 2.0)
    peaks = [det.step(f) for f in [31, 29, 31, 28.5, 31, 27]]
    assert peaks == [0, 0, 0, 0, 0, 31]


def test_blow_advances_z_by_eq15_once():
    obj = SupportedObject(0.01)
    assert obj.on_blow(70.0, drive_position_m=0.0) == pytest.approx(eq15(70.0))
    assert obj.position_m == pytest.approx(eq15(70.0))
    assert not obj.split


def test_no_advance_when_z_is_ahead_of_the_drive():
    obj = SupportedObject(0.01)
    obj.on_blow(70.0, 0.0)
    z = obj.position_m
    assert obj.on_blow(70.0, drive_position_m=z - 1e-4) == 0.0
    assert obj.position_m == z


def test_weak_blow_never_moves_z_backwards():
    obj = SupportedObject(0.01)
    assert obj.advance_for(5.0) == 0.0  # Eq 15 is negative below 5.97 N
    assert obj.on_blow(5.0, 0.0) == 0.0


def test_split_when_z_passes_the_width_then_no_contact():
    obj = SupportedObject(0.01)
    for peak in (70.0, 75.0):
        obj.on_blow(peak, obj.position_m)
    assert not obj.split
    obj.on_blow(80.0, obj.position_m)
    assert obj.position_m == pytest.approx(eq15(70) + eq15(75) + eq15(80))
    assert obj.position_m > 0.01 and obj.split
    assert not obj.in_contact(5.0, obj.position_m)
    assert obj.on_blow(80.0, obj.position_m) == 0.0


@pytest.mark.parametrize('f_v, x_d, expected', [
    (1.0, 0.0, True),        # at the entry surface
    (1.0, 0.005, True),
    (1.0, 0.01, True),       # at delta
    (1.0, -1e-6, False),     # in front of the tissue
    (1.0, 0.0101, False),    # beyond delta
    (0.0, 0.002, False),     # no pushing force (F_v > 0 is strict)
    (-1.0, 0.002, False),
])
def test_eq14_situation(f_v, x_d, expected):
    assert SupportedObject(0.01).in_contact(f_v, x_d) is expected


def test_eq14_uses_z_after_an_advance():
    obj = SupportedObject(0.01)
    obj.on_blow(70.0, 0.0)
    z = obj.position_m
    assert not obj.in_contact(1.0, z - 1e-6)
    assert obj.in_contact(1.0, z)


def make_model():
    return ChiselingModel(ModelParameters(100.0, 1.2e4, 3.6e5), ModelParameters(2.0, 20.0),
                          10.0, DT, chiseling_axis=1)


def test_contact_begins_where_eq14_says_in_the_cycle():
    model = make_model()
    model.reset(np.zeros(3))
    # F_v is the filter state: zero in cycle 0 -> air, positive from cycle 1 on.
    out0 = model.step([0.0, 2.0, 0.0], [0.0, -0.001, 0.0])
    out1 = model.step([0.0, 2.0, 0.0], [0.0, -0.001, 0.0])
    out2 = model.step([0.0, 2.0, 0.0], [0.0, 0.0, 0.0])
    assert (out0.contact, out1.contact, out2.contact) == (False, False, True)
    assert out1.filtered_force_n[1] > 0.0


def test_model_rejects_non_finite_and_out_of_range_samples():
    model = make_model()
    model.reset(np.zeros(3))
    model.step([0.0, 1.0, 0.0], np.zeros(3))
    for bad in ([np.nan, 0, 0], [0, np.inf, 0], [0, 0, 5000.0]):
        out = model.step(bad, np.zeros(3))
        assert out.rejected and np.all(np.isfinite(out.force_n))
        assert out.force_n.tolist() == [0.0, 1.0, 0.0]
    assert model.rejected_samples == 3
    assert np.all(np.isfinite(model.reference.position))


def test_a_blow_counts_with_the_drive_within_the_contact_tolerance():
    exact = SupportedObject(0.01)
    tolerant = SupportedObject(0.01, contact_tolerance_m=2e-5)
    # The drive 5 um before the surface when the blow ends (a light hold bounces).
    assert exact.on_blow(70.0, -5e-6) == 0.0
    assert tolerant.on_blow(70.0, -5e-6) == pytest.approx(6.38e-5 * 70.0 - 3.81e-4)
    # Further out it is no contact, whatever the tolerance.
    assert SupportedObject(0.01, contact_tolerance_m=2e-5).on_blow(70.0, -21e-6) == 0.0
    with pytest.raises(ValueError, match='contact_tolerance_m'):
        SupportedObject(0.01, contact_tolerance_m=-1.0)


@pytest.mark.parametrize('x_d, v_d, expected', [
    (25e-6, -1e-3, True),    # moving out at 1 mm/s: stops 20 um further out, still in
    (15e-6, -1e-3, False),   # ... would stop 5 um before the surface: out already
    (5e-6, -1e-4, True),     # slower: stops 2 um further out
    (1e-6, -1e-4, False),
    (0.0, 0.0, True),        # at rest: the printed Eq 14
    (0.0, 0.5, True),        # moving in: the printed Eq 14, however fast
    (-1e-6, 0.5, False),
    (0.0101, -1e-3, False),  # beyond delta, whatever the velocity
])
def test_eq14_judges_a_drive_moving_out_by_its_stopping_point(x_d, v_d, expected):
    # tau = 20 ms: in contact while z <= x_d + tau min(v_d, 0) (docs/design.md,
    # "Contact without chatter"); z = 0.
    obj = SupportedObject(0.01, exit_lookahead_s=0.02)
    assert obj.in_contact(1.0, x_d, v_d) is expected


@pytest.mark.parametrize('v_d', [-10.0, -1e-3, 0.0, 1e-3])
def test_without_lookahead_eq14_is_the_printed_one_at_any_velocity(v_d):
    obj = SupportedObject(0.01)
    assert obj.exit_lookahead_s == 0.0
    assert obj.in_contact(1.0, 0.0, v_d) and not obj.in_contact(1.0, -1e-9, v_d)


@pytest.mark.parametrize('bad', [-1e-3, float('nan'), float('inf')])
def test_the_lookahead_must_be_finite_and_not_negative(bad):
    with pytest.raises(ValueError, match='exit_lookahead_s'):
        SupportedObject(0.01, exit_lookahead_s=bad)


def test_the_reference_is_in_contact_by_its_own_position_only_with_model_contact():
    obj = SupportedObject(0.01, model_contact=True)
    assert obj.model_in_contact(False, 1.0, 0.0)          # at z = 0: in
    assert obj.model_in_contact(False, 1.0, 0.01)         # at delta
    assert not obj.model_in_contact(False, 1.0, -1e-9)    # before z
    assert not obj.model_in_contact(False, 1.0, 0.0101)   # past the tissue
    assert not obj.model_in_contact(False, 0.0, 0.005)    # F_v not > 0
    assert obj.model_in_contact(True, 0.0, -1.0)          # Eq 14 on the drive decides too
    obj.position_m, obj.split = 0.0105, True
    assert not obj.model_in_contact(False, 1.0, 0.0106)   # split: air
    assert not SupportedObject(0.01).model_in_contact(False, 1.0, 0.005)  # the printed rule
