import numpy as np
import pytest

from chisel_admittance.admittance_law import AdmittanceLaw
from chisel_admittance.phase_lead import PhaseLead

DT = 0.001


def law(controller='two_dof', ramp=0.05):
    return AdmittanceLaw(PhaseLead(3.0, 1.46, 0.42, DT), controller, 0.76, ramp)


def test_two_dof_is_feedforward_plus_phase_lead_of_the_error():
    a = law()
    cmd = a.step([0.01, 0.0, 0.0], [0.0, 0.0, 0.0], [0.1, 0.2, 0.3], [9.0, 9.0, 9.0])
    # First cycle: lag state q = 0, so u = v_ff + k alpha e.
    np.testing.assert_allclose(cmd.velocity_m_s, [0.1 + 3.0 * 1.46 * 0.01, 0.2, 0.3])
    assert not cmd.rejected


def test_conventional_is_the_proper_model_velocity():
    a = law('conventional')
    cmd = a.step([0.01, 0.0, 0.0], [0.0, 0.0, 0.0], [0.1, 0.2, 0.3], [0.4, 0.5, 0.6])
    np.testing.assert_allclose(cmd.velocity_m_s, [0.4, 0.5, 0.6])


def test_command_is_limited_to_device_velocity():
    cmd = law().step([1.0, -1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(cmd.velocity_m_s, [0.76, -0.76, 0.0])
    assert cmd.limited.tolist() == [True, True, False]


def test_non_finite_input_gives_zero_and_keeps_state():
    a = law()
    a.step([0.01] * 3, [0.0] * 3, [0.0] * 3, [0.0] * 3)
    q = a.phase_lead.lag_state.copy()
    cmd = a.step([np.nan, 0.0, 0.0], [0.0] * 3, [0.0] * 3, [0.0] * 3)
    assert cmd.rejected and cmd.velocity_m_s.tolist() == [0.0, 0.0, 0.0]
    np.testing.assert_array_equal(a.phase_lead.lag_state, q)


def test_switching_law_ramps_without_a_jump():
    a = law('two_dof', ramp=0.05)
    args = ([0.002] * 3, [0.0] * 3, [0.05] * 3, [0.05] * 3)
    previous = a.step(*args).velocity_m_s[0]
    a.select('conventional')
    steps = []
    for _ in range(80):
        u = a.step(*args).velocity_m_s[0]
        steps.append(abs(u - previous))
        previous = u
    feedback = 3.0 * 0.002 * 1.46
    # 50 cycles of ramp: each step moves at most 1/50 of the feedback (plus lag drift).
    assert max(steps) < feedback / 50 * 1.5
    assert previous == pytest.approx(0.05)
    assert a.blend == 0.0


def test_unknown_controller_is_rejected():
    with pytest.raises(ValueError, match='controller must be one of two_dof, conventional'):
        law('pid')
    with pytest.raises(ValueError, match='controller'):
        law().select('pid')
