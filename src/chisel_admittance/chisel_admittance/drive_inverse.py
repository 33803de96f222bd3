"""Inverse of the drive (paper Eq 8) through its zero-order hold: the model-following feed-forward.

Over one period with the command ``u_k`` held, Eq 8 gives exactly
``v_d,k+1 = a v_d,k + (1 - a) K_m u_k`` with ``a = exp(-dt/T_m)``. Given the
wanted velocity now, ``w_k``, and one period later, ``w_k+1``, the command

``u_k = (w_k+1 - a w_k) / ((1 - a) K_m)
     = (w_k+1 + a / (1 - a) (w_k+1 - w_k)) / K_m``

makes ``v_d,k+1 = w_k+1`` whenever ``v_d,k = w_k``: a drive that starts at
``w_0`` moves at the wanted velocity at every sample instant, with no lag. It
is the discrete form of ``u = (w + T_m dw/dt) / K_m`` (``a / (1 - a) = T_m/dt -
1/2 + dt/(12 T_m) + ...``) with a forward difference. The wanted velocity is the
reference's, ``w = v_ref``, whose next value the virtual model computes (it
advances the reference with ``F_k`` held); the inverse uses the wanted velocity
``w_k``, not the measured ``v_d,k``, so it stays outside the position loop and
has no state (docs/design.md, *The model-following controller*).
"""

import math

from chisel_common.vectors import as_floats

__all__ = ['DriveInverse']


class DriveInverse:
    """Exact ZOH inverse of ``T_m dv/dt = -v + K_m u``, one channel per axis.

    Parameters
    ----------
    time_constant_s : array_like
        The controller's model of ``T_m`` per axis [s], > 0.
    gain : array_like
        The controller's model of ``K_m`` per axis, > 0.
    dt_s : float
        Control period [s], > 0.
    num_channels : int
    """

    def __init__(self, time_constant_s, gain, dt_s, num_channels=3):
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f'dt_s must be finite and > 0, got {dt_s}')
        self._n = int(num_channels)
        t_m = as_floats(time_constant_s, self._n)
        k_m = as_floats(gain, self._n)
        for name, values in (('time_constant_s', t_m), ('gain', k_m)):
            if not all(math.isfinite(v) and v > 0.0 for v in values):
                raise ValueError(f'{name} must be finite and > 0 on every axis, got {values}')
        self.time_constant_s, self.gain, self.dt_s = t_m, k_m, float(dt_s)
        # u = c0 w_k+1 - c1 w_k per axis.
        self._coef = []
        for t, k in zip(t_m, k_m):
            one_minus_a = -math.expm1(-self.dt_s / t)
            self._coef.append((1.0 / (one_minus_a * k), (1.0 - one_minus_a) / (one_minus_a * k)))

    def command_values(self, wanted_next, wanted):
        """Return the command that takes the drive from ``wanted`` now to ``wanted_next``.

        Parameters
        ----------
        wanted_next : list of float
            The wanted velocity one period later, ``w_k+1``, per axis.
        wanted : list of float
            The wanted velocity now, ``w_k`` (the drive's velocity if it has
            followed so far), per axis.
        """
        return [c0 * w1 - c1 * w0 for (c0, c1), w1, w0 in zip(self._coef, wanted_next, wanted)]
