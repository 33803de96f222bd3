"""Inverse of the drive (paper Eq 8) through its zero-order hold: the model-following feed-forward.

Over one period with the command ``u_k`` held, Eq 8 gives exactly
``v_d,k+1 = a v_d,k + (1 - a) K_m u_k`` with ``a = exp(-dt/T_m)``. The
command that makes the drive's velocity one period later equal a wanted
velocity ``w_k``, given that it equalled ``w_k-1`` now, is

``u_k = (w_k - a w_k-1) / ((1 - a) K_m)
     = (w_k + a / (1 - a) (w_k - w_k-1)) / K_m``,

the discrete form of ``u = (w + T_m dw/dt) / K_m`` (``a / (1 - a) = T_m/dt - 1/2
+ dt/(12 T_m) + ...``): a drive that starts at ``w_0`` then moves at ``v_d,k+1 = w_k``
for every ``k`` (docs/design.md, *The model-following controller*).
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
        # u = c0 w_k - c1 w_k-1 per axis.
        self._coef = []
        for t, k in zip(t_m, k_m):
            one_minus_a = -math.expm1(-self.dt_s / t)
            self._coef.append((1.0 / (one_minus_a * k), (1.0 - one_minus_a) / (one_minus_a * k)))
        self.previous = None

    def reset(self):
        """Forget the previous wanted velocity (the next call assumes it was the same)."""
        self.previous = None

    def command_values(self, wanted):
        """Return the command for ``wanted`` (a list of floats) this period, without advancing."""
        prev = wanted if self.previous is None else self.previous
        return [c0 * w - c1 * p for (c0, c1), w, p in zip(self._coef, wanted, prev)]

    def advance(self, wanted):
        """Remember ``wanted`` as the previous wanted velocity."""
        self.previous = list(wanted)
