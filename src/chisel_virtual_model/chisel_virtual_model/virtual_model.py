"""The virtual model P_V (paper Eq 9) and the modified model (Eq 19), per axis.

``m a + c (v - dz/dt) + k (x - z) = F`` with the parameters of Table 1 chosen per
axis and per cycle by the situation (Eq 14). ``z`` is piecewise constant
(docs/design.md, *Blows, the supported object, the situation*), so over one
period the model is an LTI system in ``(x - z, v)`` driven by the held force:
advanced with its exact ZOH equivalent. The discretization of both situations is computed once, at
construction; switching only selects which one applies, and the states ``x``
and ``v`` carry over unchanged.

Workspace walls (docs/design.md, *Workspace walls*): optionally each model
meets a stiff spring-damper wall at each end of the device's travel, a few
millimetres before the drive's hard stops. Over a period in which the model's
own position at ``t_k`` lies beyond a wall, the model is advanced in
``(x - wall, v)`` with the air mass, the air damping plus the wall's and the
wall's stiffness (a third situation, discretized up front like the others);
inside the walls nothing changes.
"""

from dataclasses import dataclass

import numpy as np

from chisel_common.lti import zoh_discretize
from chisel_common.vectors import array_view, as_floats

__all__ = ['ModelParameters', 'VirtualModel', 'Walls']


@dataclass(frozen=True)
class ModelParameters:
    """Mass-damper-spring parameters of one situation (Table 1).

    Attributes
    ----------
    mass_kg : float
        ``m`` > 0.
    damping_ns_m : float
        ``c`` >= 0 [N s/m].
    stiffness_n_m : float
        ``k`` >= 0 [N/m]; 0 in air (Eq 12).
    """

    mass_kg: float
    damping_ns_m: float
    stiffness_n_m: float = 0.0

    def __post_init__(self):
        for name in ('mass_kg', 'damping_ns_m', 'stiffness_n_m'):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0.0 or (name == 'mass_kg' and value == 0.0):
                bound = '> 0' if name == 'mass_kg' else '>= 0'
                raise ValueError(f'{name} must be finite and {bound}, got {value}')

    def without_spring(self):
        """Return the same mass and damper with ``k = 0`` (modified model, Eq 19/20)."""
        return ModelParameters(self.mass_kg, self.damping_ns_m, 0.0)

    def discretize(self, dt_s):
        """Exact ZOH ``(Phi, Gamma)`` of the state ``(x - z, v)`` with input ``F``."""
        m, c, k = self.mass_kg, self.damping_ns_m, self.stiffness_n_m
        a = np.array([[0.0, 1.0], [-k / m, -c / m]])
        b = np.array([[0.0], [1.0 / m]])
        phi, gamma = zoh_discretize(a, b, dt_s)
        return phi, gamma[:, 0]


@dataclass(frozen=True)
class Walls:
    """The workspace walls: where they are and how stiff.

    Attributes
    ----------
    min_m, max_m : tuple of float
        Lower and upper wall per axis [m], ``min_m < max_m``.
    stiffness_n_m : float
        Wall spring [N/m], > 0.
    damping_ns_m : float
        Wall damper [N s/m], >= 0 (added to the air damping while beyond a wall).
    """

    min_m: tuple
    max_m: tuple
    stiffness_n_m: float
    damping_ns_m: float

    def __post_init__(self):
        if len(self.min_m) != len(self.max_m) or not all(
                np.isfinite(lo) and np.isfinite(hi) and lo < hi
                for lo, hi in zip(self.min_m, self.max_m)):
            raise ValueError(f'walls: min_m must be below max_m on every axis, got'
                             f' {self.min_m} and {self.max_m}')
        if not (np.isfinite(self.stiffness_n_m) and self.stiffness_n_m > 0.0):
            raise ValueError(f'walls: stiffness_n_m must be finite and > 0,'
                             f' got {self.stiffness_n_m}')
        if not (np.isfinite(self.damping_ns_m) and self.damping_ns_m >= 0.0):
            raise ValueError(f'walls: damping_ns_m must be finite and >= 0,'
                             f' got {self.damping_ns_m}')


class VirtualModel:
    """Mass-damper-spring virtual model switching between two situations.

    Parameters
    ----------
    contact : ModelParameters
        Situation (a), contacting hard tissue.
    air : ModelParameters
        Situation (b), chisel in air.
    dt_s : float
        Control period [s].
    num_axes : int
        Number of axes (independent models).
    modified : bool
        If true this is the modified model of Eq 19: the spring is removed in
        every situation (``P~_V``, used by the 2 DOF feed-forward); the walls stay.
    walls : Walls, optional
        Workspace walls; without them the model is unbounded.
    """

    def __init__(self, contact, air, dt_s, num_axes=3, modified=False, walls=None):
        if not dt_s > 0.0:
            raise ValueError(f'dt_s must be > 0, got {dt_s}')
        self.modified = bool(modified)
        if self.modified:
            contact, air = contact.without_spring(), air.without_spring()
        self.contact, self.air, self.dt_s = contact, air, float(dt_s)
        # Index 0 = air (b), 1 = contact (a); the coefficients of
        # e' = p00 e + p01 v + g0 F, v' = p10 e + p11 v + g1 F as Python floats.
        self._coef = []
        for params in (air, contact):
            phi, gamma = params.discretize(dt_s)
            self._coef.append((float(phi[0, 0]), float(phi[0, 1]), float(gamma[0]),
                               float(phi[1, 0]), float(phi[1, 1]), float(gamma[1])))
        self._n = int(num_axes)
        self.walls = walls
        if walls is not None:
            if len(walls.min_m) != self._n:
                raise ValueError(f'walls: expected {self._n} axes, got {len(walls.min_m)}')
            wall = ModelParameters(air.mass_kg, air.damping_ns_m + walls.damping_ns_m,
                                   walls.stiffness_n_m)
            phi, gamma = wall.discretize(dt_s)
            self._coef.append((float(phi[0, 0]), float(phi[0, 1]), float(gamma[0]),
                               float(phi[1, 0]), float(phi[1, 1]), float(gamma[1])))
            self._lo, self._hi = list(map(float, walls.min_m)), list(map(float, walls.max_m))
        self.x = [0.0] * self._n
        self.v = [0.0] * self._n

    position = array_view('x', 'numpy.ndarray: Position per axis [m] (a copy).')
    velocity = array_view('v', 'numpy.ndarray: Velocity per axis [m/s] (a copy).')

    def reset(self, position_m=0.0, velocity_m_s=0.0):
        """Set the state: position [m] and velocity [m/s] per axis."""
        self.x = as_floats(position_m, self._n)
        self.v = as_floats(velocity_m_s, self._n)

    def advance(self, force_n, contact, supported_position_m):
        """Advance one period with ``force_n`` held.

        Parameters
        ----------
        force_n : array_like
            Force driving the model per axis [N].
        contact : array_like of bool
            Per axis, true where situation (a) holds for this period.
        supported_position_m : array_like
            Supported object position ``z`` per axis [m] (used where the spring acts).
        """
        n = self._n
        f = force_n if isinstance(force_n, list) else as_floats(force_n, n)
        z = supported_position_m if isinstance(supported_position_m, list) \
            else as_floats(supported_position_m, n)
        coef = self._coef
        walls = self.walls is not None
        x_new, v_new = [], []
        for i in range(n):
            x, anchor, situation = self.x[i], z[i], 1 if contact[i] else 0
            if walls:
                if x > self._hi[i]:
                    anchor, situation = self._hi[i], 2
                elif x < self._lo[i]:
                    anchor, situation = self._lo[i], 2
            p00, p01, g0, p10, p11, g1 = coef[situation]
            e = x - anchor
            v = self.v[i]
            x_new.append(p00 * e + p01 * v + g0 * f[i] + anchor)
            v_new.append(p10 * e + p11 * v + g1 * f[i])
        self.x, self.v = x_new, v_new
