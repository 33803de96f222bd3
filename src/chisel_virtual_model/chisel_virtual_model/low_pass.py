"""Low-pass filter L_F on the measured force (paper Eq 17)."""

import numpy as np

from chisel_common.lti import first_order_zoh
from chisel_common.vectors import array_view, as_floats

__all__ = ['LowPassFilter']


class LowPassFilter:
    """``dF_v/dt = -w_f F_v + w_f F``, exact ZOH, one channel per array element.

    Parameters
    ----------
    cutoff_rad_s : float
        Cut-off angular frequency ``w_f`` [rad/s], > 0.
    dt_s : float
        Sample period [s].
    num_channels : int
        Number of independent channels (axes).
    """

    def __init__(self, cutoff_rad_s, dt_s, num_channels=3):
        if not cutoff_rad_s > 0.0 or not np.isfinite(cutoff_rad_s):
            raise ValueError(f'cutoff_rad_s must be finite and > 0, got {cutoff_rad_s}')
        if not dt_s > 0.0:
            raise ValueError(f'dt_s must be > 0, got {dt_s}')
        self.cutoff_rad_s = float(cutoff_rad_s)
        self.dt_s = float(dt_s)
        a, b = first_order_zoh(1.0 / self.cutoff_rad_s, self.dt_s)
        self._a, self._b = float(a), float(b)
        self._n = int(num_channels)
        self.values = [0.0] * self._n

    output = array_view('values', 'numpy.ndarray: The filter state, ``F_v`` per channel (a copy).')

    def reset(self, value=0.0):
        """Set the filter state (its output) to ``value``."""
        self.values = as_floats(value, self._n)

    def advance(self, force):
        """Advance one period with ``force`` held (a list of floats is fastest)."""
        a, b = self._a, self._b
        f = force if isinstance(force, list) else as_floats(force, self._n)
        self.values = [a * y + b * u for y, u in zip(self.values, f)]
