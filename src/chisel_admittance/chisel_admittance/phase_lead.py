"""Phase-lead compensator C (paper Eq 18), the 2 DOF controller's feedback.

``C(s) = k (1 + alpha T s) / (1 + T s) = k alpha + k (1 - alpha) / (1 + T s)``:
a direct term plus a first-order lag state ``q`` with ``T dq/dt = -q + e``.
The output at ``t_k`` is ``k alpha e_k + k (1 - alpha) q_k`` (docs/design.md,
*Discretization and the cycle*, step 5); ``q`` then advances with ``e_k`` held (exact ZOH).

Beyond the paper, the model-following law's lead has integral action
(docs/design.md, *The model-following controller*, "Integral action"):
``C(s) = k (1 + alpha T s) / (1 + T s) + k w_i / s``, output ``... + k w_i s_k``
with ``s_k+1 = s_k + g dt e_k``; the law sets ``g``: 0 on an axis whose
command was limited (anti-windup) or whose reference moves (conditional
integration), the law's weight otherwise. ``w_i = 0`` (the default, the
paper's lead) is Eq 18 exactly.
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
    integral_per_s : float
        ``w_i`` >= 0 [1/s], the integral's corner (0: none, Eq 18).
    """

    def __init__(self, gain_per_s=3.0, alpha=1.46, time_constant_s=0.42, dt_s=0.001,
                 num_channels=3, integral_per_s=0.0):
        if not (np.isfinite(gain_per_s) and gain_per_s > 0.0):
            raise ValueError(f'gain_per_s must be finite and > 0, got {gain_per_s}')
        if not (np.isfinite(alpha) and alpha > 1.0):
            raise ValueError(f'alpha must be finite and > 1 (a lead), got {alpha}')
        if not (np.isfinite(time_constant_s) and time_constant_s > 0.0):
            raise ValueError(f'time_constant_s must be finite and > 0, got {time_constant_s}')
        if not dt_s > 0.0:
            raise ValueError(f'dt_s must be > 0, got {dt_s}')
        if not (np.isfinite(integral_per_s) and integral_per_s >= 0.0):
            raise ValueError(f'integral_per_s must be finite and >= 0, got {integral_per_s}')
        self.gain_per_s, self.alpha = float(gain_per_s), float(alpha)
        self.integral_per_s = float(integral_per_s)
        self.time_constant_s, self.dt_s = float(time_constant_s), float(dt_s)
        a, b = first_order_zoh(self.time_constant_s, self.dt_s)
        self._a, self._b = float(a), float(b)
        self._n = int(num_channels)
        self.q = [0.0] * self._n
        self.s = [0.0] * self._n

    lag_state = array_view('q', 'numpy.ndarray: The lag state ``q`` per channel (a copy).')
    integral_state = array_view(
        's', 'numpy.ndarray: The integral ``s`` of the error per channel [m s] (a copy).')

    def reset(self, value=0.0):
        """Set the lag state ``q``; clear the integral."""
        self.q = as_floats(value, self._n)
        self.s = [0.0] * self._n

    def output_values(self, error):
        """``C`` applied to ``error`` (a list of floats) now, as a list of floats."""
        direct, lag = self.gain_per_s * self.alpha, self.gain_per_s * (1.0 - self.alpha)
        if self.integral_per_s == 0.0:
            return [direct * e + lag * q for e, q in zip(error, self.q)]
        integral = self.gain_per_s * self.integral_per_s
        return [direct * e + lag * q + integral * s for e, q, s in zip(error, self.q, self.s)]

    def output(self, error):
        """``C`` applied to ``error`` at this instant (direct term plus lag state)."""
        return np.array(self.output_values(as_floats(error, self._n)))

    def advance(self, error, integrate=None):
        """Advance the states one period with ``error`` held.

        ``integrate`` is the integral's ``g`` per channel (default 1): 0 holds
        the integral (a limited command, a moving reference), the law's
        weight otherwise.
        """
        e = error if isinstance(error, list) else as_floats(error, self._n)
        a, b = self._a, self._b
        self.q = [a * q + b * x for q, x in zip(self.q, e)]
        if self.integral_per_s != 0.0:
            g = [1.0] * self._n if integrate is None else integrate
            dt = self.dt_s
            self.s = [s + w * dt * x for s, w, x in zip(self.s, g, e)]
