import numpy as np
import pytest

from chisel_admittance.phase_lead import PhaseLead
from chisel_common.testing import held_input_response

DT = 0.001
K, ALPHA, T = 3.0, 1.46, 0.42  # paper Eq 18


def lag_step(t):
    return -np.expm1(-t / T)


def run(lead, errors):
    out = []
    for e in errors:
        out.append(lead.output(e).copy())
        lead.advance(e)
    return np.array(out)


def test_step_response_matches_eq18():
    n = 3000
    out = run(PhaseLead(K, ALPHA, T, DT, 1), np.full((n, 1), 0.002))[:, 0]
    t = np.arange(n) * DT
    # C(s)/s inverse transform: k (1 + (alpha - 1) e^{-t/T}) for t > 0, k alpha at t = 0+.
    expected = 0.002 * K * (1.0 + (ALPHA - 1.0) * np.exp(-t / T))
    np.testing.assert_allclose(out, expected, rtol=1e-9)


def test_held_sine_matches_continuous_solution():
    n = 4000
    t = np.arange(n) * DT
    e = 1e-3 * np.sin(2 * np.pi * 1.5 * t)
    out = run(PhaseLead(K, ALPHA, T, DT, 1), e[:, None])[:, 0]
    expected = K * ALPHA * e + K * (1 - ALPHA) * held_input_response(lag_step, e, DT)
    late = slice(n // 2, n)
    np.testing.assert_allclose(out[late], expected[late], rtol=0,
                               atol=1e-9 * np.abs(expected).max())


def test_low_and_high_frequency_gains():
    lead = PhaseLead(K, ALPHA, T, DT, 1)
    out = run(lead, np.full((20000, 1), 1.0))
    assert out[0, 0] == pytest.approx(K * ALPHA)      # high-frequency gain k alpha
    assert out[-1, 0] == pytest.approx(K, rel=1e-12)  # DC gain k


@pytest.mark.parametrize('kw, message', [
    (dict(gain_per_s=0.0), 'gain_per_s'), (dict(alpha=1.0), 'alpha'),
    (dict(time_constant_s=-1.0), 'time_constant_s'), (dict(dt_s=0.0), 'dt_s'),
])
def test_bad_parameters(kw, message):
    with pytest.raises(ValueError, match=message):
        PhaseLead(**kw)


# Integral action (docs/design.md, "The model-following controller"):
# C(s) = k (1 + alpha T s)/(1 + T s) + k w_i / s.
K_MF, W_I = 30.0, 8.0


def test_integral_step_response_is_the_lead_plus_a_ramp():
    n = 2000
    e0 = 0.002
    out = run(PhaseLead(K_MF, ALPHA, T, DT, 1, integral_per_s=W_I), np.full((n, 1), e0))[:, 0]
    t = np.arange(n) * DT
    # Inverse transform of C(s)/s: k (1 + (alpha - 1) e^{-t/T}) + k w_i t; the sum
    # s_k = k dt e0 is exact at the samples (the error held over each period).
    expected = e0 * K_MF * (1.0 + (ALPHA - 1.0) * np.exp(-t / T) + W_I * t)
    np.testing.assert_allclose(out, expected, rtol=1e-9)


def test_integral_holds_at_zero_grows_with_the_weight_and_reset_clears_it():
    lead = PhaseLead(K_MF, ALPHA, T, DT, 2, integral_per_s=W_I)
    for _ in range(10):
        lead.advance([1e-3, 1e-3], [0.0, 0.25])
    np.testing.assert_allclose(lead.integral_state, [0.0, 10 * 0.25 * DT * 1e-3], rtol=1e-12)
    lead.reset([5e-4, 0.0])
    np.testing.assert_array_equal(lead.integral_state, [0.0, 0.0])
    np.testing.assert_array_equal(lead.lag_state, [5e-4, 0.0])


def test_zero_corner_is_eq18_bit_for_bit():
    errors = 1e-3 * np.sin(np.arange(500)[:, None] * 0.01 + np.arange(3))
    plain = run(PhaseLead(K_MF, ALPHA, T, DT, 3), errors)
    zero = run(PhaseLead(K_MF, ALPHA, T, DT, 3, integral_per_s=0.0), errors)
    np.testing.assert_array_equal(plain, zero)


@pytest.mark.parametrize('value', [-1.0, float('nan'), float('inf')])
def test_bad_integral_corner(value):
    with pytest.raises(ValueError, match='integral_per_s'):
        PhaseLead(integral_per_s=value)
