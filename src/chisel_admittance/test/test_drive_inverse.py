import numpy as np
import pytest

from chisel_admittance.drive_inverse import DriveInverse

DT = 0.001


def test_the_drive_moves_at_the_wanted_velocity_at_every_sample_instant():
    # Eq 8 through its ZOH, with the inverse's own T_m and K_m: v_d,k+1 = w_k+1.
    t_m, k_m = np.array([0.00493, 0.00491, 0.00576]), np.array([1.0, 0.8, 1.2])
    a = np.exp(-DT / t_m)          # Eq 8's velocity over one period, u held
    inverse = DriveInverse(t_m, k_m, DT)
    t = np.arange(400) * DT
    wanted = np.column_stack([0.05 * np.sin(30.0 * t), 0.02 * t, 0.01 * (1 - np.cos(5 * t))])
    velocity, v = [], wanted[0]
    for k in range(len(t) - 1):
        velocity.append(v)
        u = np.array(inverse.command_values(wanted[k + 1].tolist(), wanted[k].tolist()))
        v = a * v + (1.0 - a) * k_m * u
    velocity.append(v)
    np.testing.assert_allclose(np.array(velocity), wanted, rtol=1e-9, atol=1e-15)


def test_a_wrong_drive_model_leaves_an_error_the_feedback_must_take():
    # The inverse's T_m 30 % short of the drive's: no longer exact (Eq 8 again).
    t_m = 0.005
    a = np.exp(-DT / t_m)
    inverse = DriveInverse(0.7 * t_m, 1.0, DT, num_channels=1)
    wanted = 0.05 * np.sin(30.0 * np.arange(200) * DT)
    v, err = wanted[0], []
    for k in range(len(wanted) - 1):
        v = a * v + (1.0 - a) * inverse.command_values([wanted[k + 1]], [wanted[k]])[0]
        err.append(v - wanted[k + 1])
    # Continuous: V/W = (1 + 0.7 T_m s)/(1 + T_m s), error (-0.3 T_m s)/(1 + T_m s) W:
    # amplitude 0.3 T_m 30 rad/s 0.05 m/s / |1 + 0.15 j| = 2.2 mm/s.
    expected = 0.3 * t_m * 30.0 * 0.05 / abs(1.0 + 30j * t_m)
    assert np.abs(err[50:]).max() == pytest.approx(expected, rel=0.05)


def test_command_is_the_continuous_inverse_to_first_order():
    # u = (w + T_m dw/dt) / K_m with dw/dt the forward difference:
    # a/(1-a) = 1/(exp(dt/T_m) - 1) = T_m/dt - 1/2 + dt/(12 T_m) - O((dt/T_m)^3).
    inverse = DriveInverse(0.005, 2.0, DT, num_channels=1)
    u = inverse.command_values([0.1 + 1.0 * DT], [0.1])        # dw/dt = 1 m/s^2
    a = np.exp(-DT / 0.005)
    np.testing.assert_allclose(u, [(0.101 + a / (1 - a) * DT) / 2.0], rtol=1e-12)
    assert u[0] == pytest.approx((0.101 + (0.005 - DT / 2 + DT**2 / 0.06) * 1.0) / 2.0, rel=1e-6)


@pytest.mark.parametrize('kwargs, match', [
    ({'time_constant_s': 0.0}, 'time_constant_s'),
    ({'gain': [1.0, -1.0, 1.0]}, 'gain'),
    ({'dt_s': 0.0}, 'dt_s'),
])
def test_bad_arguments_are_named(kwargs, match):
    args = dict(time_constant_s=0.005, gain=1.0, dt_s=DT)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        DriveInverse(**args)
