import numpy as np
import pytest

from chisel_admittance.admittance_law import AdmittanceLaw
from chisel_admittance.drive_inverse import DriveInverse
from chisel_admittance.phase_lead import PhaseLead

DT = 0.001
T_M = (0.00493, 0.00491, 0.00576)


def law(controller='two_dof', ramp=0.05, model_following=False, integral_per_s=0.0,
        integral_speed=float('inf')):
    mf = (PhaseLead(30.0, 1.46, 0.42, DT, integral_per_s=integral_per_s),
          DriveInverse(T_M, 1.0, DT)) if model_following else None
    return AdmittanceLaw(PhaseLead(3.0, 1.46, 0.42, DT), controller, 0.76, ramp,
                         model_following=mf, integral_speed=integral_speed)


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
    assert a.weights == (0.0, 1.0, 0.0)


def test_unknown_controller_is_rejected():
    with pytest.raises(ValueError, match='controller must be one of two_dof, conventional'):
        law('pid')
    with pytest.raises(ValueError, match='controller'):
        law().select('pid')


def test_model_following_is_drive_inverse_of_the_reference_plus_its_lead():
    # u_k = (v_ref,k+1 - a v_ref,k) / ((1 - a) K_m) + C_mf e_k, a = exp(-dt/T_m) (Eq 8).
    a = law('model_following', model_following=True)
    a_x = np.exp(-DT / T_M[0])
    v_ref, v_next = [0.01, 0.02, -0.03], [0.02, 0.02, -0.03]
    cmd = a.step([0.001, 0.0, 0.0], [0.0] * 3, [9.0] * 3, [9.0] * 3, v_ref, v_next)
    # Lag state 0: the lead is k alpha e; a constant wanted velocity needs u = v/K_m.
    expected = (0.02 - a_x * 0.01) / (1.0 - a_x) + 30.0 * 1.46 * 0.001
    np.testing.assert_allclose(cmd.velocity_m_s, [expected, 0.02, -0.03], rtol=1e-12)
    cmd = a.step([0.0] * 3, [0.0] * 3, [9.0] * 3, [9.0] * 3, v_next, v_next)
    q = (1.0 - np.exp(-DT / 0.42)) * 0.001       # the lag state after e = 1 mm held
    np.testing.assert_allclose(cmd.velocity_m_s, [0.02 + 30.0 * (1.0 - 1.46) * q, 0.02, -0.03],
                               rtol=1e-12)


def test_model_following_feedforward_makes_the_drive_move_at_the_reference_velocity():
    # The drive of Eq 8 through its ZOH, v_d,k+1 = a v_d,k + (1 - a) K_m u_k, driven by
    # the law's feed-forward (its command without the lead's part): with the
    # controller's T_m, K_m the drive's, v_d,k = v_ref,k at every sample instant. With
    # the lead in, the velocity error obeys Eq 8 driven by the lead alone:
    # eps_k+1 = a eps_k + (1 - a) K_m u_fb,k.
    t = np.arange(600) * DT
    v_ref = np.column_stack([0.05 * np.sin(30.0 * t), 0.2 * t**2, 0.01 * (1 - np.cos(5 * t))])
    x_ref = np.cumsum(v_ref, axis=0) * DT + 0.001 * np.sin(7.0 * t)[:, None]
    a = np.exp(-DT / np.array(T_M))
    for feedforward_only in (True, False):
        ctl = law('model_following', model_following=True)
        v, x = v_ref[0].copy(), np.zeros(3)
        velocity, feedback = [], []
        for k in range(len(t) - 1):
            cmd = ctl.step(x_ref[k], x, [0.0] * 3, [0.0] * 3, v_ref[k], v_ref[k + 1])
            velocity.append(v)
            feedback.append(cmd.feedback_m_s)
            u = cmd.velocity_m_s - (cmd.feedback_m_s if feedforward_only else 0.0)
            x = x + u * DT + (v - u) * np.array(T_M) * (1.0 - a)   # Eq 8, K_m = 1
            v = a * v + (1.0 - a) * u
        velocity.append(v)
        eps = np.array(velocity) - v_ref
        if feedforward_only:
            assert np.abs(eps).max() < 1e-9 * np.abs(v_ref).max()
        else:
            predicted = a * eps[:-1] + (1.0 - a) * np.array(feedback)
            assert np.abs(eps).max() > 1e-6        # the lead acts on x_ref's wobble
            np.testing.assert_allclose(eps[1:], predicted, rtol=0, atol=1e-12)


def test_model_following_needs_its_parts_and_the_reference_velocities():
    with pytest.raises(ValueError, match='controller must be one of two_dof, conventional,'):
        law('model_following')
    a = law(model_following=True)
    with pytest.raises(ValueError, match='reference_velocity_m_s and reference_next_velocity'):
        a.step([0.0] * 3, [0.0] * 3, [0.0] * 3, [0.0] * 3)
    with pytest.raises(ValueError, match='reference_next_velocity_m_s'):
        a.step([0.0] * 3, [0.0] * 3, [0.0] * 3, [0.0] * 3, [0.0] * 3)
    cmd = a.step([0.0] * 3, [0.0] * 3, [0.0] * 3, [0.0] * 3, [np.nan, 0.0, 0.0], [0.0] * 3)
    assert cmd.rejected
    cmd = a.step([0.0] * 3, [0.0] * 3, [0.0] * 3, [0.0] * 3, [0.0] * 3, [0.0, np.inf, 0.0])
    assert cmd.rejected


def test_the_paper_laws_do_not_read_the_reference_velocities():
    # Bit for bit the same command whatever v_ref and v_ref,k+1 are (finite).
    rng = np.random.default_rng(3)
    for controller in ('two_dof', 'conventional'):
        plain, mf = law(controller), law(controller, model_following=True)
        for _ in range(50):
            x_ref, x_d, v_ff, v_ffp = (rng.normal(0.0, 0.01, 3) for _ in range(4))
            a = plain.step(x_ref, x_d, v_ff, v_ffp)
            b = mf.step(x_ref, x_d, v_ff, v_ffp, rng.normal(0.0, 1.0, 3), rng.normal(0.0, 1.0, 3))
            assert np.array_equal(a.velocity_m_s, b.velocity_m_s)


@pytest.mark.parametrize('first, second', [('two_dof', 'model_following'),
                                           ('model_following', 'conventional'),
                                           ('conventional', 'model_following')])
def test_switching_to_and_from_model_following_ramps_without_a_jump(first, second):
    a = law(first, ramp=0.05, model_following=True)
    args = ([0.002] * 3, [0.0] * 3, [0.05] * 3, [0.04] * 3, [0.03] * 3, [0.03] * 3)
    commands = [a.step(*args).velocity_m_s[0] for _ in range(5)]
    a.select(second)
    # Halfway, change the mind: the weights still sum to 1.
    for _ in range(25):
        commands.append(a.step(*args).velocity_m_s[0])
        assert sum(a.weights) == pytest.approx(1.0, abs=1e-12)
    a.select(first)
    for _ in range(80):
        commands.append(a.step(*args).velocity_m_s[0])
        assert sum(a.weights) == pytest.approx(1.0, abs=1e-12)
    other = law(second, model_following=True)
    difference = abs(commands[4] - [other.step(*args) for _ in range(5)][-1].velocity_m_s[0])
    # A switch is spread over 50 cycles: no step is more than a 50th of the laws'
    # difference (plus the lag states' drift over one cycle).
    assert max(abs(np.diff(commands))) < difference / 50 * 1.5
    assert a.blend == 1.0 and a.weights[a.available.index(first)] == 1.0


def test_model_following_integral_holds_where_limited_and_grows_with_the_weight():
    # docs/design.md, "Integral action": s_k+1 = s_k + g dt e_k, g = the law's weight,
    # 0 on an axis whose command is limited (anti-windup).
    zero = [0.0] * 3
    a = law('model_following', model_following=True, integral_per_s=2.0)
    # x: a 1 m error saturates the command; y: 1 mm does not; z: none.
    cmd = a.step([1.0, 1e-3, 0.0], zero, zero, zero, zero, zero)
    assert cmd.limited.tolist() == [True, False, False]
    np.testing.assert_allclose(a.mf_lead.integral_state, [0.0, DT * 1e-3, 0.0], rtol=1e-12)
    # The next output carries k w_i s on y: 30 * 2 * 1e-6 above the lead alone.
    lead_only = law('model_following', model_following=True)
    lead_only.step([1.0, 1e-3, 0.0], zero, zero, zero, zero, zero)
    args = ([0.0, 1e-3, 0.0], zero, zero, zero, zero, zero)
    difference = a.step(*args).velocity_m_s - lead_only.step(*args).velocity_m_s
    np.testing.assert_allclose(difference, [0.0, 30.0 * 2.0 * DT * 1e-3, 0.0], rtol=1e-9,
                               atol=1e-15)
    # With 2 DOF selected (model following's weight 0) the integral does not move,
    # so selecting model following later starts it from zero.
    b = law('two_dof', model_following=True, integral_per_s=2.0)
    for _ in range(100):
        b.step([0.0, 1e-3, 0.0], zero, zero, zero, zero, zero)
    np.testing.assert_array_equal(b.mf_lead.integral_state, [0.0, 0.0, 0.0])
    # restart() (after a broken loop) clears it; copy_state_from() carries it.
    c = law('model_following', model_following=True, integral_per_s=2.0)
    c.copy_state_from(a)
    np.testing.assert_array_equal(c.mf_lead.integral_state, a.mf_lead.integral_state)
    a.restart([0.0, 1e-3, 0.0])
    np.testing.assert_array_equal(a.mf_lead.integral_state, [0.0, 0.0, 0.0])


def test_model_following_integral_holds_while_the_reference_moves():
    # Conditional integration: the integral is for the static offset; while the
    # reference moves faster than integral_speed the lag is the lead's alone.
    zero = [0.0] * 3
    a = law('model_following', model_following=True, integral_per_s=2.0, integral_speed=0.005)
    moving = [0.004, 0.006, -0.006]     # x below the speed, y and z above it
    a.step([1e-3] * 3, zero, zero, zero, moving, moving)
    np.testing.assert_allclose(a.mf_lead.integral_state, [DT * 1e-3, 0.0, 0.0], rtol=1e-12)
    a.step([1e-3] * 3, zero, zero, zero, zero, zero)
    np.testing.assert_allclose(a.mf_lead.integral_state, [2 * DT * 1e-3, DT * 1e-3, DT * 1e-3],
                               rtol=1e-12)
    with pytest.raises(ValueError, match='integral_speed'):
        law(model_following=True, integral_speed=-1.0)
