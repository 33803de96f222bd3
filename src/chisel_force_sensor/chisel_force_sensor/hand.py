"""The operator's hand and mallet as mechanical systems (ROS-free, plain Python floats).

Model and parameter values: ``docs/operators.md``. In short, per translational
axis ``i`` (x, y, z):

Hand impedance around an intended motion (equilibrium-point view of posture,
Mussa-Ivaldi, Hogan and Bizzi 1985)::

    F_h,i = K_h,i (x_int,i(t) - x_d,i) + B_h,i (v_int,i(t) - v_d,i)

``x_d, v_d`` are the drive's measured position and velocity at the sample
instant, ``x_int, v_int`` the hand's intended position and velocity. The hand's
own mass is **not** modelled: its inertial force ``-M_h a_d`` needs the drive's
acceleration at ``t_k``, which Eq 8 only gives through the command ``u_k`` that
is computed from this very sample (an algebraic loop); see docs/operators.md.

Mallet: a point mass ``m_m`` arriving at the chisel head with speed ``v_m``
(ground frame) and touching it through a linear contact spring ``k_c``. The
compression ``delta = x_m - x_c`` obeys ``m_m delta'' = -k_c delta - m_m a_c``;
the force on the chisel is ``k_c delta`` while ``delta > 0``. Over one period the
chisel is taken to move at its measured velocity (``a_c = 0``), so the
compression rotates exactly at ``w = sqrt(k_c/m_m)`` (closed form, no
integration error); at each sample the compression is re-anchored to the
measured chisel position. Against a fixed chisel this is the textbook elastic
impact: a half-sine of peak ``v_m sqrt(k_c m_m)`` lasting ``pi sqrt(m_m/k_c)``.
After the mallet separates the blow is over (the hand withdraws the mallet).
"""

from bisect import bisect_right
import math
from typing import NamedTuple

import numpy as np

__all__ = ['AXES', 'HandImpedance', 'Waypoint', 'IntendedMotion', 'MalletBlow', 'Mallet',
           'min_jerk']

AXES = ('x', 'y', 'z')


class HandImpedance(NamedTuple):
    """Stiffness ``K_h`` [N/m] and damping ``B_h`` [N*s/m] of the hand, per axis x y z."""

    stiffness_n_m: tuple
    damping_ns_m: tuple

    def force(self, x_int, v_int, x_d, v_d):
        """Return the hand force per axis (list of 3 floats) [N].

        Parameters
        ----------
        x_int, v_int : sequence of float
            Intended position [m] and velocity [m/s] per axis.
        x_d, v_d : sequence of float
            The drive's measured position [m] and velocity [m/s] per axis.
        """
        return [k * (xi - xd) + b * (vi - vd) for k, b, xi, vi, xd, vd in
                zip(self.stiffness_n_m, self.damping_ns_m, x_int, v_int, x_d, v_d)]


class Waypoint(NamedTuple):
    """A point of the intended trajectory on one axis.

    ``shape`` is how the hand moves from the previous waypoint to this one:
    ``'min_jerk'`` (Flash and Hogan 1985; zero velocity and acceleration at both
    ends) or ``'linear'`` (constant velocity).
    """

    time_s: float
    position_m: float
    shape: str = 'min_jerk'


def min_jerk(s):
    """Return the minimum-jerk position and velocity shapes at ``s`` in [0, 1].

    ``p(s) = 10 s^3 - 15 s^4 + 6 s^5`` and ``dp/ds = 30 s^2 - 60 s^3 + 30 s^4``
    (Flash and Hogan 1985); the peak of ``dp/ds`` is 1.875 at ``s = 1/2``.
    """
    s2 = s * s
    return s2 * s * (10.0 + s * (-15.0 + 6.0 * s)), s2 * (30.0 + s * (-60.0 + 30.0 * s))


class IntendedMotion:
    """The hand's intended position and velocity per axis, a function of time alone.

    Parameters
    ----------
    waypoints : dict
        ``{axis: [Waypoint, ...]}`` with times strictly increasing. Before the
        first waypoint the hand holds the first position, after the last the
        last one. An axis without waypoints returns ``None``: the operator then
        holds the position where it grabbed the chisel.
    """

    def __init__(self, waypoints):
        self._axes = []
        for axis in AXES:
            points = waypoints.get(axis) or ()
            times = [p.time_s for p in points]
            if any(b <= a for a, b in zip(times, times[1:])):
                raise ValueError(f'{axis}: waypoint times must increase strictly')
            self._axes.append(tuple(points) if points else None)
        self._times = [None if p is None else [w.time_s for w in p] for p in self._axes]

    def has_axis(self, i):
        """Return whether axis ``i`` (0, 1, 2) has an intended trajectory."""
        return self._axes[i] is not None

    def evaluate(self, i, t):
        """Return ``(position, velocity)`` intended on axis ``i`` at time ``t`` [s]."""
        points = self._axes[i]
        j = bisect_right(self._times[i], t)
        if j == 0:
            return points[0].position_m, 0.0
        if j == len(points):
            return points[-1].position_m, 0.0
        a, b = points[j - 1], points[j]
        duration = b.time_s - a.time_s
        s = (t - a.time_s) / duration
        span = b.position_m - a.position_m
        if b.shape == 'linear':
            return a.position_m + span * s, span / duration
        p, dp = min_jerk(s)
        return a.position_m + span * p, span * dp / duration

    def evaluate_many(self, i, t):
        """Return ``(positions, velocities)`` on axis ``i`` at the times ``t`` [s].

        Element ``j`` is :meth:`evaluate` ``(i, t[j])`` bit for bit: the same
        operations in the same order, on arrays (``numpy.searchsorted`` with
        ``side='right'`` is ``bisect_right``).
        """
        points = self._axes[i]
        t = np.asarray(t, dtype=np.float64)
        j = np.searchsorted(np.asarray(self._times[i]), t, side='right')
        pos = np.empty(t.shape)
        vel = np.zeros(t.shape)
        pos[j == 0] = points[0].position_m
        pos[j == len(points)] = points[-1].position_m
        for m in range(1, len(points)):
            inside = j == m
            if not inside.any():
                continue
            a, b = points[m - 1], points[m]
            duration = b.time_s - a.time_s
            s = (t[inside] - a.time_s) / duration
            span = b.position_m - a.position_m
            if b.shape == 'linear':
                pos[inside] = a.position_m + span * s
                vel[inside] = span / duration
                continue
            p, dp = min_jerk(s)
            pos[inside] = a.position_m + span * p
            vel[inside] = span * dp / duration
        return pos, vel


class MalletBlow(NamedTuple):
    """One mallet blow: contact starts at ``time_s`` with mallet speed ``speed_m_s``."""

    time_s: float
    speed_m_s: float


class Mallet:
    """Mallet blows on one axis through a linear contact spring.

    Parameters
    ----------
    mass_kg : float
        Mallet mass ``m_m`` [kg], > 0.
    contact_stiffness_n_m : float
        Linear contact stiffness ``k_c`` [N/m], > 0.
    blows : sequence of MalletBlow
        In time order; each starts after the previous one's contact would have
        ended against a fixed chisel.
    dt_s : float
        Sample period [s] (the step over which the contact is advanced).

    Notes
    -----
    Call :meth:`force` once per sample, in order: it returns the contact force
    at the sample instant and then advances the mallet over the period.
    """

    def __init__(self, mass_kg, contact_stiffness_n_m, blows, dt_s):
        if not (mass_kg > 0.0 and contact_stiffness_n_m > 0.0 and dt_s > 0.0):
            raise ValueError('mass_kg, contact_stiffness_n_m and dt_s must be > 0')
        self.mass_kg = float(mass_kg)
        self.contact_stiffness_n_m = float(contact_stiffness_n_m)
        self.omega_rad_s = math.sqrt(self.contact_stiffness_n_m / self.mass_kg)
        self.blows = tuple(blows)
        self.dt_s = float(dt_s)
        for a, b in zip(self.blows, self.blows[1:]):
            if b.time_s < a.time_s + self.contact_duration_s:
                raise ValueError('blows overlap: each must start after the previous'
                                 f' contact ({self.contact_duration_s:g} s) has ended')
        self.reset()

    @property
    def contact_duration_s(self):
        """float: Contact time against a fixed chisel, ``pi sqrt(m_m/k_c)`` [s]."""
        return math.pi / self.omega_rad_s

    def peak_force_n(self, relative_speed_m_s):
        """Peak force against a fixed chisel at this impact speed, ``v sqrt(k_c m_m)`` [N]."""
        return relative_speed_m_s * math.sqrt(self.contact_stiffness_n_m * self.mass_kg)

    def reset(self):
        """Forget the blows in progress; the next call starts at the first blow."""
        self._next = 0          # index of the next blow to start
        self._active = False    # a mallet is in flight towards or against the head
        self._x = 0.0           # mallet position and velocity (ground frame)
        self._v = 0.0

    def force(self, t_s, chisel_position_m, chisel_velocity_m_s):
        """Return the contact force at ``t_s`` [N] and advance over one period.

        Parameters
        ----------
        t_s : float
            Time of this sample [s].
        chisel_position_m, chisel_velocity_m_s : float
            The chisel's (drive's) measured position and velocity on the blow axis.
        """
        xc, vc = chisel_position_m, chisel_velocity_m_s
        w = self.omega_rad_s
        if not self._active and self._next < len(self.blows) \
                and t_s >= self.blows[self._next].time_s:
            blow = self.blows[self._next]
            self._next += 1
            # Contact began at blow.time_s (between samples, in general): the
            # compression since then, with the chisel at its measured velocity.
            delta, rate = _contact(0.0, blow.speed_m_s - vc, t_s - blow.time_s, w)
            # A blow that ended between two samples, or a chisel running away
            # faster than the mallet, leaves no sample.
            if delta > 0.0 or (delta == 0.0 and rate > 0.0):
                self._active = True
                self._x, self._v = xc + delta, vc + rate
        if not self._active:
            return 0.0
        delta = self._x - xc
        force = self.contact_stiffness_n_m * delta if delta > 0.0 else 0.0
        delta, rate = _contact(delta, self._v - vc, self.dt_s, w)
        if delta <= 0.0 and rate <= 0.0:
            self._active = False  # separated within this period: the blow is over
        self._x = xc + vc * self.dt_s + delta
        self._v = vc + rate
        return force


def _contact(delta, rate, tau, w):
    """Advance the compression ``(delta, rate)`` by ``tau``, exactly.

    In contact (``delta > 0``, or ``delta == 0`` closing) the compression is a
    harmonic oscillation at ``w``; once it returns to zero the mallet flies
    free (constant relative velocity).
    """
    if tau <= 0.0:
        return delta, rate
    if delta < 0.0 or (delta == 0.0 and rate <= 0.0):
        return delta + rate * tau, rate
    # delta(t) = A sin(w t + phi), A = hypot(delta, rate/w); zero again at
    # w t = pi - phi: the contact ends there.
    amplitude = math.hypot(delta, rate / w)
    phi = math.atan2(delta, rate / w)
    t_end = (math.pi - phi) / w
    if tau < t_end:
        c, s = math.cos(w * tau), math.sin(w * tau)
        return delta * c + rate / w * s, -delta * w * s + rate * c
    release = -amplitude * w   # relative velocity at separation
    return release * (tau - t_end), release
