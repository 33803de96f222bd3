"""A real drive's imperfections around Eq 8: delay, friction, encoder, current limit.

docs/design.md, *The device model: delay, friction, quantization, limits*. Each
is off by default; with all of them off :class:`~chisel_drive_sim.drive.Drive`
runs its ideal code path, unchanged. The closed forms here are the ROS-free
maths the drive's real path is built from:

- :func:`lag_response`: Eq 8 from any state over any span with ``u + d`` held,
  with or without an acceleration limit — exact, no integration error;
- :func:`disturbance`: the drive's own part of ``d`` in Eq 1 (Coulomb, viscous,
  screw ripple, servo compliance), evaluated from the true state;
- :func:`quantize`: the encoder's reported position.
"""

from dataclasses import dataclass, fields
import math

import numpy as np

__all__ = ['DriveImperfections', 'disturbance', 'lag_response', 'quantize']


@dataclass(frozen=True)
class DriveImperfections:
    """What makes the drive differ from Eq 8 alone; every default is "off".

    Per-axis entries take a scalar (every axis) or one value per axis; a
    rotation's values are in rad where a translation's are in m.

    Attributes
    ----------
    command_delay_s : float
        Transport delay of the command into the drive [s], >= 0, any value.
    measurement_delay_s : float
        Delay of the measured state out of the drive [s], >= 0: the drive
        reports its state at ``t - measurement_delay_s``.
    coulomb_m_s : float or array_like
        Coulomb friction as an equivalent velocity disturbance [m/s], >= 0:
        ``d = -coulomb tanh(v / coulomb_smoothing_m_s)``.
    coulomb_smoothing_m_s : float or array_like
        ``v_s`` of that tanh [m/s], > 0: the friction is 76 % of its level at
        ``|v| = v_s`` and within 1e-8 of it beyond ``10 v_s``.
    viscous : float or array_like
        Viscous friction, the fraction of the velocity fed back: ``d = -viscous v``.
    ripple_m_s, ripple_period_m : float or array_like
        Screw ripple [m/s], [m] (> 0): the Coulomb level varies along the lead,
        ``coulomb + ripple sin(2 pi x / ripple_period)``, as a ball screw's
        preload drag does; ``ripple <= coulomb``, since friction cannot push.
    compliance_m_s_per_n : float or array_like
        Finite servo stiffness: the operator's force ``F`` adds ``d = c F``
        [(m/s)/N; a rotation's (rad/s)/(N m)].
    encoder_resolution_m : float or array_like
        Encoder increment [m], >= 0; 0 reports the exact position and velocity.
    acceleration_limit_m_s2 : float or array_like
        Current limit as ``|dv/dt| <= limit`` [m/s^2], >= 0; 0 is no limit.
    """

    command_delay_s: float = 0.0
    measurement_delay_s: float = 0.0
    coulomb_m_s: object = 0.0
    coulomb_smoothing_m_s: object = 5e-3
    viscous: object = 0.0
    ripple_m_s: object = 0.0
    ripple_period_m: object = 5e-3
    compliance_m_s_per_n: object = 0.0
    encoder_resolution_m: object = 0.0
    acceleration_limit_m_s2: object = 0.0

    #: Fields that only shape another one (no effect while that one is zero).
    SHAPES = ('coulomb_smoothing_m_s', 'ripple_period_m')

    def per_axis(self, n):
        """Every field as a list of ``n`` floats, validated; ``{name: list}``.

        Raises
        ------
        ValueError
            Naming the field, if a value is negative, non-finite, or a shape
            (smoothing, ripple period) is not > 0.
        """
        out = {}
        for f in fields(self):
            values = np.broadcast_to(np.asarray(getattr(self, f.name), float), (n,))
            if not np.all(np.isfinite(values)):
                raise ValueError(f'{f.name} must be finite, got {getattr(self, f.name)!r}')
            if f.name in self.SHAPES and np.any(values <= 0.0):
                raise ValueError(f'{f.name} must be > 0, got {getattr(self, f.name)!r}')
            if np.any(values < 0.0):
                raise ValueError(f'{f.name} must be >= 0, got {getattr(self, f.name)!r}')
            out[f.name] = values.tolist()
        if any(r > c for r, c in zip(out['ripple_m_s'], out['coulomb_m_s'])):
            raise ValueError(f'ripple_m_s (friction.ripple_m_s) must be <= coulomb_m_s'
                             f' (friction.coulomb_m_s) on every axis: the Coulomb level varies'
                             f' by it, and friction cannot push; got {self.ripple_m_s!r}'
                             f' against {self.coulomb_m_s!r}')
        return out

    def is_ideal(self):
        """Return True when every imperfection is off (the shapes do not count)."""
        return all(not np.any(np.asarray(getattr(self, f.name), float))
                   for f in fields(self) if f.name not in self.SHAPES)


def lag_response(x, v, w, h, time_constant_s, gain, acceleration_limit=math.inf):
    """State after ``h`` seconds of Eq 8 with ``w = u + d`` held: exact closed form.

    ``T dv/dt = -v + K w`` with ``dv/dt`` clipped to ``+-A``. The unclipped
    acceleration ``(K w - v) / T`` shrinks in magnitude along the solution, so
    the clip acts, if at all, first: a ramp at ``+-A`` until ``|K w - v| = A T``
    (after ``t_1 = (|K w - v_0| - A T) / A``), then the exponential of Eq 8
    from there, whose acceleration stays below ``A``.

    Parameters
    ----------
    x, v : float
        Position [m] and velocity [m/s] at the start.
    w : float
        Held input ``u + d`` [m/s].
    h : float
        Span [s], >= 0.
    time_constant_s, gain : float
        ``T_m``, ``K_m``.
    acceleration_limit : float
        ``A`` [m/s^2], > 0; ``math.inf`` for none.

    Returns
    -------
    tuple of float
        ``(x, v)`` at the end.
    """
    v_inf = gain * w
    e = v_inf - v
    if abs(e) > acceleration_limit * time_constant_s:
        a = acceleration_limit if e > 0.0 else -acceleration_limit
        t_1 = (abs(e) - acceleration_limit * time_constant_s) / acceleration_limit
        if h <= t_1:
            return x + h * (v + 0.5 * a * h), v + a * h
        x += t_1 * (v + 0.5 * a * t_1)
        v += a * t_1
        h -= t_1
    g = -math.expm1(-h / time_constant_s)
    return x + v_inf * h + (v - v_inf) * time_constant_s * g, v + (v_inf - v) * g


def disturbance(x, v, force, coulomb, smoothing, viscous, ripple, ripple_period,
                compliance):
    """Return the drive's own part of ``d`` (Eq 1) at ``x``, ``v`` [m/s].

    ``d = -(coulomb + ripple sin(2 pi x / ripple_period)) tanh(v / smoothing)
    - viscous v + compliance F``: friction opposes the motion, its level
    varies along the screw's lead, and the operator's force ``F`` pushes the
    velocity-controlled carriage along it. At rest (``v = 0``) only ``c F``
    remains.
    """
    d = compliance * force
    if coulomb:
        level = coulomb
        if ripple:
            level += ripple * math.sin(2.0 * math.pi * x / ripple_period)
        d -= level * math.tanh(v / smoothing)
    if viscous:
        d -= viscous * v
    return d


def quantize(x, resolution):
    """Return the encoder's position: the nearest multiple of ``resolution`` (> 0)."""
    return round(x / resolution) * resolution
