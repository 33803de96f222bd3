import numpy as np
import pytest

from chisel_common.lti import first_order_zoh, zoh_discretize
from chisel_common.testing import held_input_response


def test_zoh_of_double_integrator_matches_closed_form():
    dt = 0.01
    phi, gamma = zoh_discretize([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], dt)
    np.testing.assert_allclose(phi, [[1.0, dt], [0.0, 1.0]], rtol=0, atol=1e-16)
    np.testing.assert_allclose(gamma, [[dt * dt / 2], [dt]], rtol=1e-14)


def test_first_order_zoh_matches_exponential_and_keeps_precision():
    a, b = first_order_zoh(0.42, 0.001)
    assert a == pytest.approx(np.exp(-0.001 / 0.42), rel=1e-15)
    assert a + b == pytest.approx(1.0, abs=1e-16)
    _, tiny = first_order_zoh(1e6, 1e-6)
    assert tiny == pytest.approx(1e-12, rel=1e-9)


def test_zoh_rejects_bad_period_and_shapes():
    with pytest.raises(ValueError, match='dt_s'):
        zoh_discretize([[0.0]], [[1.0]], 0.0)
    with pytest.raises(ValueError, match='rows'):
        zoh_discretize([[0.0]], [[1.0], [2.0]], 0.1)
    with pytest.raises(ValueError, match='square'):
        zoh_discretize([[0.0, 1.0]], [[1.0]], 0.1)
    with pytest.raises(ValueError, match='finite'):
        zoh_discretize([[np.nan]], [[1.0]], 0.1)


def test_held_input_response_of_integrator_is_running_sum():
    u = np.array([1.0, 2.0, -1.0, 0.5])
    y = held_input_response(lambda t: t, u, 0.1)
    np.testing.assert_allclose(y, 0.1 * np.concatenate([[0.0], np.cumsum(u)[:-1]]),
                               rtol=1e-14, atol=1e-16)


def test_a_repeated_discretization_is_the_same_and_callers_cannot_change_it():
    a = np.array([[0.0, 1.0], [-4.0, -0.4]])
    b = np.array([[0.0], [1.0]])
    phi, gamma = zoh_discretize(a, b, 1e-3)
    expected_phi, expected_gamma = phi.copy(), gamma.copy()
    phi[:] = 0.0            # a caller scribbling on its result
    gamma[:] = 0.0
    again_phi, again_gamma = zoh_discretize(a.copy(), b.copy(), 1e-3)
    assert np.array_equal(again_phi, expected_phi)
    assert np.array_equal(again_gamma, expected_gamma)
    other, _ = zoh_discretize(a, b, 2e-3)   # another period is another exponential
    assert not np.array_equal(other, expected_phi)
