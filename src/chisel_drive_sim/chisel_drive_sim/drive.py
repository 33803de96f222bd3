"""Servo drive model P_D (paper Eq 8) with the device's limits and imperfections.

``T_m dv/dt = -v + K_m (u + d)``, ``dx/dt = v`` per translational axis, advanced
with the exact zero-order-hold solution over one control period. The device
limits of docs/design.md, *Device limits*, are applied on top: the velocity command saturates at
the drive's maximum velocity and the carriage stops hard at the ends of travel.

A real drive's imperfections (:class:`~chisel_drive_sim.imperfections.DriveImperfections`:
command and measurement delay, friction, servo compliance, encoder, current
limit; docs/design.md, *The device model*) are off by default; then the drive
runs the ideal path, the arithmetic of Eq 8 alone. With any of them on it runs
the real path, still exact: the held input changes only at known instants
(a delayed command switching within the period), so each piece between them
is Eq 8's closed form with ``u + d`` held, and every state it reports is the
closed form evaluated at the instant it stands for.
"""

from dataclasses import dataclass
import math

import numpy as np

from chisel_common.lti import first_order_zoh
from chisel_common.vectors import as_floats

from .imperfections import DriveImperfections, disturbance, lag_response, quantize

__all__ = ['Drive', 'DriveImperfections', 'DriveStep']


@dataclass(frozen=True)
class DriveStep:
    """What happened in one drive step.

    Attributes
    ----------
    applied_command : numpy.ndarray
        Command actually applied over the step after limiting [m/s]; with a
        command delay, the command accepted now, which acts that much later.
    saturated : numpy.ndarray of bool
        Axes whose command was beyond the velocity limit.
    at_stop : numpy.ndarray of bool
        Axes that hit a hard stop during the step.
    rejected : bool
        The command held a non-finite value; zero was applied on those axes.
    """

    applied_command: np.ndarray
    saturated: np.ndarray
    at_stop: np.ndarray
    rejected: bool


class Drive:
    """Velocity-controlled servo drives, one first-order lag plus integrator per axis.

    Parameters
    ----------
    time_constant_s : array_like
        ``T_m`` per axis [s], > 0.
    gain : array_like
        ``K_m`` per axis [(m/s)/(m/s)], > 0.
    dt_s : float
        Control period [s].
    velocity_limit : float or array_like
        Largest velocity command the drive accepts, for all axes or per axis,
        in the axis's unit: [m/s] for a translation, [rad/s] for a rotation.
    travel_min_m, travel_max_m : array_like
        Hard stops per axis [m].
    initial_position_m : array_like
        Position at ``reset()`` [m].
    imperfections : DriveImperfections, optional
        A real drive's delays, friction, encoder and current limit; None (or
        every field off) is the ideal drive of Eq 8.
    """

    def __init__(self, time_constant_s, gain, dt_s, velocity_limit,
                 travel_min_m, travel_max_m, initial_position_m, imperfections=None):
        self.time_constant_s = _positive('time_constant_s', time_constant_s)
        self.gain = _positive('gain', gain, like=self.time_constant_s)
        if not dt_s > 0.0:
            raise ValueError(f'dt_s must be > 0, got {dt_s}')
        self.dt_s = float(dt_s)
        n = self.time_constant_s.shape
        limits = np.broadcast_to(np.asarray(velocity_limit, float), n)
        if not np.all(limits > 0.0):
            raise ValueError(f'velocity_limit must be > 0, got {velocity_limit}')
        self.velocity_limit = float(limits[0]) if np.ndim(velocity_limit) == 0 \
            else limits.copy()
        self._limits = limits.tolist()
        self.travel_min_m = np.broadcast_to(np.asarray(travel_min_m, float), n).copy()
        self.travel_max_m = np.broadcast_to(np.asarray(travel_max_m, float), n).copy()
        if np.any(self.travel_min_m >= self.travel_max_m):
            raise ValueError('travel_min_m must be below travel_max_m on every axis')
        self.initial_position_m = np.broadcast_to(np.asarray(initial_position_m, float), n).copy()
        if np.any((self.initial_position_m < self.travel_min_m)
                  | (self.initial_position_m > self.travel_max_m)):
            raise ValueError('initial_position_m must lie within the travel on every axis')
        # Exact ZOH of [x, v]: v' = a v + (1-a) K u,
        # x' = x + T (1-a) v + K (dt - T (1-a)) u.
        a, one_minus_a = first_order_zoh(self.time_constant_s, self.dt_s)
        cxv = self.time_constant_s * one_minus_a
        # Per-axis coefficients as Python floats: with three axes, scalar
        # arithmetic is several times faster than numpy on 3-element arrays,
        # and this runs at 1 kHz in the node (docs/results.md, core timings).
        self._coef = tuple(zip(a.tolist(), (one_minus_a * self.gain).tolist(), cxv.tolist(),
                               (self.gain * (self.dt_s - cxv)).tolist(),
                               self.travel_min_m.tolist(), self.travel_max_m.tolist()))
        self._n = len(self._coef)
        self._time_constant = self.time_constant_s.tolist()
        self._gain = self.gain.tolist()
        # hold()'s per-axis constants: T_m, K_m, the velocity limit, the stops.
        self._hold_axes = tuple(zip(self._time_constant, self._gain, self._limits,
                                    self.travel_min_m.tolist(), self.travel_max_m.tolist()))
        self.imperfections = imperfections or DriveImperfections()
        self._ideal = self.imperfections.is_ideal()
        if not self._ideal:
            self._setup_real(a, one_minus_a)
        self.reset()

    @property
    def num_axes(self):
        """Number of axes."""
        return len(self._coef)

    @property
    def position(self):
        """numpy.ndarray: Measured position per axis [m] (a copy).

        What the drive reports: with a measurement delay or an encoder, not
        the carriage's true position (:attr:`true_position`). Assigning puts
        the carriage there (true and measured; the past is taken as at rest).
        """
        return np.array(self._xm)

    @position.setter
    def position(self, value):
        self._x = as_floats(value, self._n)
        self._xm = self._x
        if not self._ideal:
            self._forget_past()

    @property
    def velocity(self):
        """numpy.ndarray: Measured velocity per axis [m/s] (a copy); see :attr:`position`."""
        return np.array(self._vm)

    @velocity.setter
    def velocity(self, value):
        self._v = as_floats(value, self._n)
        self._vm = self._v
        if not self._ideal:
            self._forget_past()

    @property
    def true_position(self):
        """numpy.ndarray: The carriage's true position per axis now [m] (a copy)."""
        return np.array(self._x)

    @property
    def true_velocity(self):
        """numpy.ndarray: The carriage's true velocity per axis now [m/s] (a copy)."""
        return np.array(self._v)

    @property
    def state(self):
        """Measured ``(position, velocity)`` per axis as lists of floats [m], [m/s].

        Not copies, but never mutated: every step replaces both lists, so a
        caller may keep them (the node encodes them without a numpy round trip).
        """
        return self._xm, self._vm

    def reset(self, position_m=None):
        """Put the drive at rest at ``position_m`` (default: the initial position)."""
        self._v = self._vm = [0.0] * self.num_axes
        self.position = self.initial_position_m if position_m is None else position_m

    def step(self, command_m_s, disturbance_m_s=0.0, force_n=None):
        """Advance one period with the command held; return a :class:`DriveStep`.

        Parameters
        ----------
        command_m_s : array_like
            Velocity command ``u`` per axis [m/s]. Non-finite entries are
            replaced by zero (and reported): a NaN never moves the carriage.
        disturbance_m_s : float or array_like
            Disturbance ``d`` added at the drive input [m/s].
        force_n : array_like, optional
            The operator's force per axis [N] (a rotation's torque [N m]), held
            over the period; only the servo compliance uses it (none: zero).
        """
        if not self._ideal:
            return self._advance_real(self.dt_s, command_m_s, disturbance_m_s, force_n)
        return self._advance(self._coef, command_m_s, disturbance_m_s)

    def advance(self, command_m_s, duration_s, disturbance_m_s=0.0, force_n=None):
        """Advance ``duration_s`` (any length >= 0) with the command held.

        The realtime drive applies a command the moment it arrives: it advances
        from the last event to that instant with the previous command, then
        holds the new one (docs/graph.md, "Realtime"). Same exact solution and
        limits as :meth:`step`; ``advance(u, dt_s)`` equals ``step(u)``.
        """
        duration_s = float(duration_s)
        if not duration_s >= 0.0:
            raise ValueError(f'duration_s must be >= 0, got {duration_s}')
        if not self._ideal:
            return self._advance_real(duration_s, command_m_s, disturbance_m_s, force_n)
        if duration_s == self.dt_s:
            return self.step(command_m_s, disturbance_m_s)
        coef = []
        for (_, _, _, _, lo, hi), t_m, k_m in zip(self._coef, self._time_constant,
                                                  self._gain):
            one_minus_a = -math.expm1(-duration_s / t_m)
            cxv = t_m * one_minus_a
            coef.append((1.0 - one_minus_a, one_minus_a * k_m, cxv,
                         k_m * (duration_s - cxv), lo, hi))
        return self._advance(coef, command_m_s, disturbance_m_s)

    def hold(self, command_m_s, duration_s, force_n=None):
        """Advance ``duration_s`` (>= 0) with the command held, as :meth:`advance`; report nothing.

        The realtime node's step: it advances the plant twice a cycle (to the
        deadline, to the command's arrival) and uses no :class:`DriveStep`.
        The ideal drive's span is computed in one pass over the axes, the
        same operations in the same order as :meth:`advance` (the results are
        equal to the bit; docs/results.md, "The drive's realtime step");
        ``command_m_s`` is a sequence of one float per axis.
        """
        if not self._ideal or duration_s == self.dt_s:
            self.advance(command_m_s, duration_s, force_n=force_n)
            return
        if not duration_s >= 0.0:
            raise ValueError(f'duration_s must be >= 0, got {duration_s}')
        expm1, isfinite = math.expm1, math.isfinite
        xs, vs = self._x, self._v
        x_new, v_new = [], []
        for i, (t_m, k_m, limit, lo, hi) in enumerate(self._hold_axes):
            u = command_m_s[i]
            if not isfinite(u):
                u = 0.0
            elif abs(u) > limit:
                u = limit if u > 0.0 else -limit
            total = u + 0.0  # advance's u + d, with d = 0 (the sign of a zero too)
            one_minus_a = -expm1(-duration_s / t_m)
            cxv = t_m * one_minus_a
            v = vs[i]
            x = xs[i] + cxv * v + k_m * (duration_s - cxv) * total
            v = (1.0 - one_minus_a) * v + one_minus_a * k_m * total
            if x < lo:
                x, v = lo, max(v, 0.0)
            elif x > hi:
                x, v = hi, min(v, 0.0)
            x_new.append(x)
            v_new.append(v)
        self._x = self._xm = x_new
        self._v = self._vm = v_new

    def _advance(self, coefficients, command_m_s, disturbance_m_s):
        n = self.num_axes
        u_in = as_floats(command_m_s, n)
        d_in = as_floats(disturbance_m_s, n)
        applied, saturated, at_stop = [], [], []
        rejected = False
        x_new, v_new = [], []
        for i, ((a, bv, cxv, bx, lo, hi), limit) in enumerate(zip(coefficients, self._limits)):
            u = u_in[i]
            if not math.isfinite(u):
                u, rejected = 0.0, True
            sat = abs(u) > limit
            if sat:
                u = limit if u > 0.0 else -limit
            total = u + d_in[i]
            x = self._x[i] + cxv * self._v[i] + bx * total
            v = a * self._v[i] + bv * total
            stop = False
            # A hard stop: the carriage stays at the end of travel and loses
            # the velocity that pushes into it.
            if x < lo:
                x, v, stop = lo, max(v, 0.0), True
            elif x > hi:
                x, v, stop = hi, min(v, 0.0), True
            applied.append(u)
            saturated.append(sat)
            at_stop.append(stop)
            x_new.append(x)
            v_new.append(v)
        self._x = self._xm = x_new
        self._v = self._vm = v_new
        return DriveStep(np.array(applied), np.array(saturated), np.array(at_stop), rejected)

    # ------------------------------------------------------------ the real drive
    def _setup_real(self, a, one_minus_a):
        imp = self.imperfections
        per = imp.per_axis(self._n)
        for name in ('command_delay_s', 'measurement_delay_s'):
            if np.ndim(getattr(imp, name)) != 0:
                raise ValueError(f'{name} must be one value for all axes')
        self._command_delay = float(imp.command_delay_s)
        self._measurement_delay = float(imp.measurement_delay_s)
        limits = [lim if lim > 0.0 else math.inf for lim in per['acceleration_limit_m_s2']]
        self._lag = tuple(zip(self._time_constant, self._gain, limits))
        self._friction = tuple(zip(per['coulomb_m_s'], per['coulomb_smoothing_m_s'],
                                   per['viscous'], per['ripple_m_s'], per['ripple_period_m'],
                                   per['compliance_m_s_per_n']))
        self._resolution = per['encoder_resolution_m']
        # d is sampled at the start of a period and held over it, so the
        # friction's slope is a feedback of the sampled loop: v' = (a - (1 - a)
        # K (viscous + coulomb / v_s)) v near rest. A pole at or beyond -1
        # would be an artefact of the hold (the continuous drive is stable).
        for i, (alpha, beta, k_m, fr) in enumerate(zip(a.tolist(), one_minus_a.tolist(),
                                                       self._gain, self._friction)):
            coulomb, smoothing, viscous, ripple = fr[:4]
            slope = viscous + (coulomb + ripple) / smoothing   # the largest along the lead
            if beta * k_m * slope >= 1.0 + alpha:
                raise ValueError(
                    f'friction on axis {i}: viscous + (coulomb + ripple) /'
                    f' coulomb_smoothing_m_s = {slope:g} makes the sampled drive unstable'
                    f' (must be < {(1.0 + alpha) / (beta * k_m):g} at this T_m, K_m, dt)')
        # Times of the real path are seconds since the last reset; instants
        # closer than this are one (a delay of whole periods lands on a sample).
        self._eps = 1e-9 * self.dt_s

    def _forget_past(self):
        """Start the real path's time and history here: the carriage held still."""
        self._t = 0.0
        # Commands waiting for their delay [(effective time, command)], the
        # command the plant sees now, and the trajectory as pieces of Eq 8:
        # (start, end, x, v, held input) per piece, start and end in seconds.
        self._pending = []
        self._input = [0.0] * self._n
        self._history = []
        self._measure()

    def _advance_real(self, duration_s, command_m_s, disturbance_m_s, force_n):
        n = self._n
        u_in = as_floats(command_m_s, n)
        d_in = as_floats(disturbance_m_s, n)
        f_in = [0.0] * n if force_n is None else as_floats(force_n, n)
        applied, saturated = [], []
        rejected = False
        for u, limit in zip(u_in, self._limits):
            if not math.isfinite(u):
                u, rejected = 0.0, True
            sat = abs(u) > limit
            if sat:
                u = limit if u > 0.0 else -limit
            applied.append(u)
            saturated.append(sat)
        # Eq 1's d: the caller's plus the drive's own, from the true state at
        # the start of the span, held over it (docs/design.md, *The device model*).
        d = [d_i + disturbance(x, v, f, *fr) for d_i, x, v, f, fr in
             zip(d_in, self._x, self._v, f_in, self._friction)]
        t, end = self._t, self._t + duration_s
        if applied != (self._pending[-1][1] if self._pending else self._input):
            self._pending.append((t + self._command_delay, applied))
        at_stop = [False] * n
        eps = self._eps
        while True:
            while self._pending and self._pending[0][0] <= t + eps:
                self._input = self._pending.pop(0)[1]
            if t >= end - eps:
                break
            # The held input switches where a delayed command takes effect.
            t_next = min(end, self._pending[0][0]) if self._pending else end
            if t_next > end - eps:
                t_next = end
            w = [u + d_i for u, d_i in zip(self._input, d)]
            self._history.append((t, t_next, self._x, self._v, w))
            x_new, v_new = [], []
            axes = zip(self._x, self._v, w, self._lag, self._coef)
            for i, (x, v, w_i, lag, coef) in enumerate(axes):
                x, v = lag_response(x, v, w_i, t_next - t, *lag)
                x, v, stop = _hard_stop(x, v, coef[4], coef[5])
                at_stop[i] = at_stop[i] or stop
                x_new.append(x)
                v_new.append(v)
            self._x, self._v = x_new, v_new
            t = t_next
        self._t = end
        # Keep the pieces the measurement can still look back into.
        oldest = end - self._measurement_delay - self.dt_s - eps
        while self._history and self._history[0][1] < oldest:
            self._history.pop(0)
        self._measure()
        return DriveStep(np.array(applied), np.array(saturated), np.array(at_stop), rejected)

    def _true_at(self, t):
        """Return the true ``(x, v)`` lists at ``t`` (now or in the past), by the closed form."""
        if t >= self._t - self._eps:
            return self._x, self._v
        for t_0, t_1, x_0, v_0, w in reversed(self._history):
            if t >= t_0:
                out = [_hard_stop(*lag_response(x, v, w_i, min(t, t_1) - t_0, *lag), *coef[4:6])
                       for x, v, w_i, lag, coef in zip(x_0, v_0, w, self._lag, self._coef)]
                return [o[0] for o in out], [o[1] for o in out]
        # Before the first piece the carriage was at rest where that piece starts.
        if self._history:
            return self._history[0][2], [0.0] * self._n
        return self._x, [0.0] * self._n

    def _measure(self):
        """Set what the drive reports now: the state at ``t - delay``, through the encoder."""
        t = self._t - self._measurement_delay
        x, v = self._true_at(t)
        if any(self._resolution):
            # Real drives report the backward difference of encoder positions.
            x_back = self._true_at(t - self.dt_s)[0]
            xq, vq = [], []
            for x_i, v_i, xb, r in zip(x, v, x_back, self._resolution):
                if r > 0.0:
                    q = quantize(x_i, r)
                    xq.append(q)
                    vq.append((q - quantize(xb, r)) / self.dt_s)
                else:
                    xq.append(x_i)
                    vq.append(v_i)
            x, v = xq, vq
        self._xm, self._vm = list(x), list(v)


def _hard_stop(x, v, lo, hi):
    """Hold the carriage at an end of travel; it loses the velocity into it."""
    if x < lo:
        return lo, max(v, 0.0), True
    if x > hi:
        return hi, min(v, 0.0), True
    return x, v, False


def _positive(name, value, like=None):
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if like is not None:
        arr = np.broadcast_to(arr, like.shape).copy()
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise ValueError(f'{name} must be finite and > 0, got {value!r}')
    return arr
