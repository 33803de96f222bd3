import numpy as np
import pytest

from chisel_common.testing import held_input_response
from chisel_virtual_model.low_pass import LowPassFilter

DT = 0.001
W_F = 10.0  # paper Eq 17


def run(filt, inputs):
    out = []
    for f in inputs:
        out.append(filt.output.copy())
        filt.advance(f)
    return np.array(out)


def test_step_response_matches_eq17_solution():
    n = 1000
    out = run(LowPassFilter(W_F, DT, 1), np.full((n, 1), 5.0))
    t = np.arange(n) * DT
    expected = -5.0 * np.expm1(-W_F * t)
    np.testing.assert_allclose(out[:, 0], expected, rtol=1e-9, atol=1e-9 * 5.0)


def test_held_sine_matches_continuous_solution_in_steady_state():
    n = 2000
    t = np.arange(n) * DT
    u = 3.0 * np.sin(2 * np.pi * 2.0 * t)
    out = run(LowPassFilter(W_F, DT, 1), u[:, None])[:, 0]
    ref = held_input_response(lambda s: -np.expm1(-W_F * s), u, DT)
    late = slice(n // 2, n)
    np.testing.assert_allclose(out[late], ref[late], rtol=0, atol=1e-9 * np.abs(ref).max())


def test_gain_at_cutoff_is_minus_3_db_eq3():
    # Continuous check of Eq 3 through the held-sine response at low frequency
    # relative to the sample rate: |L_F(w_f)| = 1/sqrt(2).
    n = 20000
    t = np.arange(n) * DT
    u = np.sin(W_F * t)
    out = run(LowPassFilter(W_F, DT, 1), u[:, None])[:, 0]
    late = slice(n // 2, n)
    basis = np.column_stack([np.sin(W_F * t[late]), np.cos(W_F * t[late])])
    (a, b), *_ = np.linalg.lstsq(basis, out[late], rcond=None)
    assert np.hypot(a, b) == pytest.approx(1 / np.sqrt(2), rel=1e-3)
    # Phase -45 deg, less half a sample of hold delay.
    expected = -45.0 - np.degrees(W_F * DT / 2)
    assert np.degrees(np.arctan2(b, a)) == pytest.approx(expected, abs=0.05)


@pytest.mark.parametrize('cutoff', [0.0, -1.0, np.inf, np.nan])
def test_bad_cutoff(cutoff):
    with pytest.raises(ValueError, match='cutoff_rad_s'):
        LowPassFilter(cutoff, DT)
