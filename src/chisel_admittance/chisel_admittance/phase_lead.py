"""Phase-lead compensator C (paper Eq 18), the 2 DOF controller's feedback.

``C(s) = k (1 + alpha T s) / (1 + T s) = k alpha + k (1 - alpha) / (1 + T s)``:
a direct term plus a first-order lag state ``q`` with ``T dq/dt = -q + e``.
The output at ``t_k`` is ``k alpha e_k + k (1 - alpha) q_k`` (docs/design.md,
*Discretization and the cycle*, step 5); ``q`` then advances with ``e_k`` held (exact ZOH).
"""

import numpy as np

from chisel_common.lti import first_order_zoh
from chisel_common.vectors import array_view, as_floats

__all__ = ['PhaseLead']


class PhaseLead:
    """Discrete phase-lead compensator, one channel per array element.

    Parameters
    ----------
    gain_per_s : float
        ``k`` > 0 [1/s] (position error [m] to velocity [m/s]).
    alpha : float
        ``alpha`` > 1.
    time_constant_s : float
        ``T`` > 0 [s].
    dt_s : float
        Control period [s].
    num_channels : int
    """

    def __init__(self, gain_per_s=3.0, alpha=1.46, time_constant_s=0.42, dt_s=0.001,
                 num_channels=3):
        if not (np.isfinite(gain_per_s) and gain_per_s > 0.0):
            raise ValueError(f'gain_per_s must be finite and > 0, got {gain_per_s}')
        if not (np.isfinite(alpha) and alpha > 1.0):
            raise ValueError(f'alpha must be finite and > 1 (a lead), got {alpha}')
        if not (np.isfinite(time_constant_s) and time_constant_s > 0.0):
            raise ValueError(f'time_constant_s must be finite and > 0, got {time_constant_s}')
        if not dt_s > 0.0:
            raise ValueError(f'dt_s must be > 0, got {dt_s}')
        self.gain_per_s, self.alpha = float(gain_per_s), float(alpha)
        self.time_constant_s, self.dt_s = float(time_constant_s), float(dt_s)
        a, b = first_order_zoh(self.time_constant_s, self.dt_s)
        self._a, self._b = float(a), float(b)
        self._n = int(num_channels)
        self.q = [0.0] * self._n

    lag_state = array_view('q', 'numpy.ndarray: The lag state ``q`` per channel (a copy).')

    def reset(self, value=0.0):
        """Set the lag state ``q``."""
        self.q = as_floats(value, self._n)

    def output_values(self, error):
        """``C`` applied to ``error`` (a list of floats) now, as a list of floats."""
        direct, lag = self.gain_per_s * self.alpha, self.gain_per_s * (1.0 - self.alpha)
        return [direct * e + lag * q for e, q in zip(error, self.q)]

    def output(self, error):
        """``C`` applied to ``error`` at this instant (direct term plus lag state)."""
        return np.array(self.output_values(as_floats(error, self._n)))

    def advance(self, error):
        """Advance the lag state one period with ``error`` held."""
        e = error if isinstance(error, list) else as_floats(error, self._n)
        a, b = self._a, self._b
        self.q = [a * q + b * x for q, x in zip(self.q, e)]
