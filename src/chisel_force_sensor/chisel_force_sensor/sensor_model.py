"""The force sensor's own dynamics: what a real 6-axis sensor reads (ROS-free).

The operator (:mod:`chisel_force_sensor.operator`) gives the force the hand
applies to the chisel; :class:`SensorModel` turns it into the sample the graph
sees (docs/design.md, "The force sensor model")::

    F_s = H(F_h - m a) + b + r t_k - b_tare

per wrench component ``fx fy fz tx ty tz`` [N, N m]:

* ``m a``: the inertial force of the chisel mass on the hand's side of the
  sensor's measuring plane (``m a = F_h - F_s``), ``a`` the drive's mean
  acceleration over the last period, ``(v_k - v_k-1) / dt``; with five axes
  the rotations' ``J alpha`` on ``ty``, ``tz`` too;
* ``H``: the sensor's resonance, ``y'' + 2 zeta w_n y' + w_n^2 y = w_n^2 u``,
  exact zero-order hold with the sample held over the period that ends at
  ``t_k`` (so that a sensor far faster than the loop reads the sample itself);
* ``b``: a constant bias; ``r t_k``: a linear drift from ``reset()``;
* ``b_tare``: the offset the last successful :meth:`SensorModel.tare` found.

Every effect is off by default, and with all of them off (and no tare)
:meth:`SensorModel.step` returns a copy of its input, bit for bit.
"""

from collections import deque
from dataclasses import dataclass
import math

import numpy as np

from chisel_common.lti import zoh_discretize
from chisel_common.topics import WRENCH_COLUMNS, joint_names

__all__ = ['SensorModel', 'TareResult', 'WRENCH_SIZE', 'motion_refusal']

#: Components of a wrench: fx fy fz [N], tx ty tz [N m].
WRENCH_SIZE = 6


@dataclass(frozen=True)
class TareResult:
    """The outcome of :meth:`SensorModel.tare`.

    Attributes
    ----------
    success : bool
        The offset was estimated and is subtracted from now on.
    message : str
        Why it was refused, or what was found.
    offset : numpy.ndarray
        The offset subtracted from now on, shape ``(6,)`` [N, N m] (the previous
        one if refused).
    """

    success: bool
    message: str
    offset: np.ndarray


class SensorModel:
    """Bias, drift, resonance and inertial force of a 6-axis force/torque sensor.

    Parameters
    ----------
    dt_s : float
        Sample period [s], > 0.
    bias : array_like, shape (6,)
        Constant offset per component [N, N m].
    drift_per_s : array_like, shape (6,)
        Drift rate per component [N/s, N m/s]; the drift is ``drift_per_s * t_k``
        with ``t_k = k dt_s`` counted from :meth:`reset`.
    natural_frequency_hz : array_like, shape (6,) or float, optional
        Resonance per component [Hz], > 0; None: no resonance (infinite
        bandwidth).
    damping_ratio : array_like, shape (6,) or float
        Damping ratio of the resonance per component, > 0.
    inertial_mass_kg : float
        Mass between the measuring plane and where the hand acts [kg], >= 0.
    inertial_inertia_kg_m2 : float
        Its inertia about the rotation axes phi_y, phi_z [kg m^2], >= 0 (used
        only when the drive has five axes).
    tare_history_samples : int
        Samples kept for :meth:`tare`, >= 0 (the longest window it can use).
    tare_max_speed_m_s : float
        :meth:`tare` refuses if a translation moved faster than this in the
        window [m/s], >= 0.
    tare_max_rate_rad_s : float
        The same for the rotations [rad/s], >= 0.
    """

    def __init__(self, dt_s, *, bias=(0.0,) * WRENCH_SIZE, drift_per_s=(0.0,) * WRENCH_SIZE,
                 natural_frequency_hz=None, damping_ratio=1.0, inertial_mass_kg=0.0,
                 inertial_inertia_kg_m2=0.0, tare_history_samples=0,
                 tare_max_speed_m_s=1e-3, tare_max_rate_rad_s=1e-2):
        if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f'dt_s must be finite and > 0, got {dt_s!r}')
        self.dt_s = float(dt_s)
        self.bias = _wrench('bias', bias)
        self.drift_per_s = _wrench('drift_per_s', drift_per_s)
        self.inertial_mass_kg = _non_negative('inertial_mass_kg', inertial_mass_kg)
        self.inertial_inertia_kg_m2 = _non_negative('inertial_inertia_kg_m2',
                                                    inertial_inertia_kg_m2)
        self.tare_max_speed_m_s = _non_negative('tare_max_speed_m_s', tare_max_speed_m_s)
        self.tare_max_rate_rad_s = _non_negative('tare_max_rate_rad_s', tare_max_rate_rad_s)
        if isinstance(tare_history_samples, bool) or not isinstance(tare_history_samples, int) \
                or tare_history_samples < 0:
            raise ValueError('tare_history_samples must be an integer >= 0, got'
                             f' {tare_history_samples!r}')
        self.tare_history_samples = tare_history_samples
        self.natural_frequency_hz = None
        self.damping_ratio = None
        if natural_frequency_hz is not None:
            self.natural_frequency_hz = _wrench('natural_frequency_hz', natural_frequency_hz,
                                                positive=True)
            self.damping_ratio = _wrench('damping_ratio', damping_ratio, positive=True)
            self._discretize()
        self._has_bias = bool(np.any(self.bias != 0.0))
        self._has_drift = bool(np.any(self.drift_per_s != 0.0))
        self._has_inertia = self.inertial_mass_kg > 0.0 or self.inertial_inertia_kg_m2 > 0.0
        self._ideal = not (self._has_bias or self._has_drift or self._has_inertia
                           or self.natural_frequency_hz is not None)
        self.reset()

    @property
    def ideal(self):
        """bool: Every effect is off: :meth:`step` returns its input (until a tare)."""
        return self._ideal

    @property
    def needs_motion(self):
        """bool: :meth:`step` needs the drive's velocity (the inertial force is on)."""
        return self._has_inertia

    @property
    def offset(self):
        """numpy.ndarray: The tare offset subtracted from every sample [N, N m] (a copy)."""
        return self._offset.copy()

    def _discretize(self):
        # One second-order block per component, exact ZOH of
        # d/dt [y, y'] = [[0, 1], [-w^2, -2 zeta w]] [y, y'] + [0, w^2] u.
        phi = np.empty((2, 2, WRENCH_SIZE))
        gamma = np.empty((2, WRENCH_SIZE))
        for i, (f, zeta) in enumerate(zip(self.natural_frequency_hz, self.damping_ratio)):
            w = 2.0 * math.pi * f
            p, g = zoh_discretize([[0.0, 1.0], [-w * w, -2.0 * zeta * w]], [0.0, w * w],
                                  self.dt_s)
            phi[:, :, i] = p
            gamma[:, i] = g[:, 0]
        self._phi, self._gamma = phi, gamma

    def reset(self):
        """Start a run: the sensor unloaded and at rest, no drift yet, no tare, no history."""
        self._k = 0
        self._y = np.zeros(WRENCH_SIZE)
        self._dy = np.zeros(WRENCH_SIZE)
        self._last_velocity = None
        self._offset = np.zeros(WRENCH_SIZE)
        self._tared = False
        self._history = deque(maxlen=self.tare_history_samples)

    def step(self, wrench, drive_velocity=None):
        """Return the sensor's reading of sample ``k`` (the ``k``-th call since :meth:`reset`).

        Parameters
        ----------
        wrench : array_like, shape (6,)
            The hand's force on the chisel at ``t_k``, ``fx fy fz`` [N], ``tx ty tz``
            [N m].
        drive_velocity : sequence of float, optional
            The drive's measured velocity at ``t_k`` per axis (3: x y z [m/s]; 5:
            and phi_y phi_z [rad/s]). Required when :attr:`needs_motion`; without
            it :meth:`tare` cannot check that the chisel is at rest.

        Returns
        -------
        numpy.ndarray
            Shape ``(6,)``, a new array.
        """
        raw = np.array(wrench, dtype=float)
        if raw.shape != (WRENCH_SIZE,):
            raise ValueError(f'wrench must have shape (6,), got {raw.shape}')
        velocity = None if drive_velocity is None else [float(v) for v in drive_velocity]
        if velocity is not None and len(velocity) not in (3, 5):
            raise ValueError(f'drive_velocity must hold 3 or 5 values, got {len(velocity)}')
        if self._has_inertia:
            if velocity is None:
                raise ValueError('drive_velocity is required: the inertial force is on')
            raw = raw - self._inertial_force(velocity)
        if self.natural_frequency_hz is not None:
            raw = self._resonance(raw)
        if self._has_bias:
            raw = raw + self.bias
        if self._has_drift:
            raw = raw + self.drift_per_s * (self._k * self.dt_s)
        self._last_velocity = velocity
        self._k += 1
        if self.tare_history_samples:
            self._history.append((raw.copy(), velocity))
        return raw - self._offset if self._tared else raw

    def step_values(self, wrench, drive_velocity=None):
        """Return :meth:`step` as a list of six floats; ``wrench`` a list of six floats.

        The realtime node's step. An ideal sensor (:attr:`ideal`) reads the
        sample itself, less the tare offset, in list arithmetic (the same
        float64 operations as :meth:`step`'s arrays); the history keeps the
        list, so neither the caller nor this object may change it afterwards.
        Any effect on: :meth:`step`, converted.
        """
        if not self._ideal:
            return self.step(wrench, drive_velocity).tolist()
        if len(wrench) != WRENCH_SIZE:
            raise ValueError(f'wrench must have shape (6,), got ({len(wrench)},)')
        velocity = None if drive_velocity is None else list(drive_velocity)
        if velocity is not None and len(velocity) not in (3, 5):
            raise ValueError(f'drive_velocity must hold 3 or 5 values, got {len(velocity)}')
        self._last_velocity = velocity
        self._k += 1
        if self.tare_history_samples:
            self._history.append((wrench, velocity))
        if self._tared:
            return [w - o for w, o in zip(wrench, self._offset.tolist())]
        return wrench

    def _inertial_force(self, velocity):
        # The drive's mean acceleration over [t_k-1, t_k]; zero at the first
        # sample (the run starts at rest).
        force = np.zeros(WRENCH_SIZE)
        last = self._last_velocity
        if last is None or len(last) != len(velocity):
            return force
        for i, name in enumerate(joint_names(len(velocity))):
            inertia = self.inertial_mass_kg if i < 3 else self.inertial_inertia_kg_m2
            force[WRENCH_COLUMNS[name]] = inertia * ((velocity[i] - last[i]) / self.dt_s)
        return force

    def _resonance(self, u):
        # Advance over the period ending at t_k with u held, then read y(t_k).
        phi, gamma, y, dy = self._phi, self._gamma, self._y, self._dy
        y_new = phi[0, 0] * y + phi[0, 1] * dy + gamma[0] * u
        self._dy = phi[1, 0] * y + phi[1, 1] * dy + gamma[1] * u
        self._y = y_new
        return y_new.copy()

    def tare(self, window_samples):
        """Zero the sensor: subtract the mean reading of the last ``window_samples`` samples.

        The window must lie at rest: every drive axis slower than
        ``tare_max_speed_m_s`` (translations) and ``tare_max_rate_rad_s``
        (rotations) at every sample of it, measured (a sample taken without the
        drive's velocity cannot be checked). The mean is of the readings before
        any earlier tare, so a second tare replaces the first.

        Parameters
        ----------
        window_samples : int
            Samples to average, 1 to ``tare_history_samples``.

        Returns
        -------
        TareResult
            Refused (``success`` False, the reason in ``message``, the offset
            unchanged) if the window is not available or not at rest.
        """
        if isinstance(window_samples, bool) or not isinstance(window_samples, int) \
                or window_samples < 1:
            raise ValueError(f'window_samples must be an integer >= 1, got {window_samples!r}')
        refuse = None
        if window_samples > self.tare_history_samples:
            refuse = (f'a window of {window_samples} samples is longer than the'
                      f' {self.tare_history_samples} kept')
        elif len(self._history) < window_samples:
            refuse = (f'only {len(self._history)} samples since the start, the window needs'
                      f' {window_samples}')
        if refuse is None:
            window = list(self._history)[-window_samples:]
            refuse = motion_refusal([v for _, v in window], self.tare_max_speed_m_s,
                                    self.tare_max_rate_rad_s)
        if refuse is not None:
            return TareResult(False, f'tare refused: {refuse}', self.offset)
        self._offset = np.mean([reading for reading, _ in window], axis=0)
        self._tared = True
        return TareResult(True, f'tared over {window_samples} samples at rest',
                          self.offset)


def motion_refusal(velocities, max_speed_m_s, max_rate_rad_s):
    """Return why a zeroing over these drive velocities must be refused, or None at rest.

    Parameters
    ----------
    velocities : sequence of (sequence of float or None)
        The drive's measured velocity at each sample of the window (3: x y z
        [m/s]; 5: and phi_y phi_z [rad/s]); None where it was not measured.
    max_speed_m_s, max_rate_rad_s : float
        The fastest a translation, a rotation may move at rest.
    """
    if any(velocity is None for velocity in velocities):
        return "the drive's velocity was not measured in the window"
    speed = max((abs(v) for velocity in velocities for v in velocity[:3]), default=0.0)
    rate = max((abs(v) for velocity in velocities for v in velocity[3:]), default=0.0)
    if speed > max_speed_m_s:
        return f'the chisel moves: {speed:.3g} m/s, above {max_speed_m_s:g} m/s'
    if rate > max_rate_rad_s:
        return f'the chisel turns: {rate:.3g} rad/s, above {max_rate_rad_s:g} rad/s'
    return None


def _wrench(name, value, positive=False):
    arr = np.broadcast_to(np.asarray(value, dtype=float), (WRENCH_SIZE,)).copy() \
        if np.ndim(value) == 0 else np.asarray(value, dtype=float).copy()
    if arr.shape != (WRENCH_SIZE,):
        raise ValueError(f'{name} must hold 6 values (fx fy fz tx ty tz), got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise ValueError(f'{name} must be finite, got {value!r}')
    if positive and np.any(arr <= 0.0):
        raise ValueError(f'{name} must be > 0, got {value!r}')
    return arr


def _non_negative(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or value < 0.0:
        raise ValueError(f'{name} must be a finite number >= 0, got {value!r}')
    return float(value)
