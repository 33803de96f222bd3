"""The virtual model P_V (paper Eq 9) and the modified model (Eq 19), per axis.

``m a + c (v - dz/dt) + k (x - z) = F`` with the parameters of Table 1 chosen per
axis and per cycle by the situation (Eq 14). ``z`` is piecewise constant
(SPEC section 2, Decision), so over one period the model is an LTI system in
``(x - z, v)`` driven by the held force: advanced with its exact ZOH
equivalent. The discretization of both situations is computed once, at
construction; switching only selects which one applies, and the states ``x``
and ``v`` carry over unchanged.
"""

from dataclasses import dataclass

import numpy as np

from chisel_common.lti import zoh_discretize

__all__ = ['ModelParameters', 'VirtualModel']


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
        """The same mass and damper with ``k = 0`` (the modified model, Eq 19/20)."""
        return ModelParameters(self.mass_kg, self.damping_ns_m, 0.0)

    def discretize(self, dt_s):
        """Exact ZOH ``(Phi, Gamma)`` of the state ``(x - z, v)`` with input ``F``."""
        m, c, k = self.mass_kg, self.damping_ns_m, self.stiffness_n_m
        a = np.array([[0.0, 1.0], [-k / m, -c / m]])
        b = np.array([[0.0], [1.0 / m]])
        phi, gamma = zoh_discretize(a, b, dt_s)
        return phi, gamma[:, 0]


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
        every situation (``P~_V``, used by the 2 DOF feed-forward).
    """

    def __init__(self, contact, air, dt_s, num_axes=3, modified=False):
        if not dt_s > 0.0:
            raise ValueError(f'dt_s must be > 0, got {dt_s}')
        self.modified = bool(modified)
        if self.modified:
            contact, air = contact.without_spring(), air.without_spring()
        self.contact, self.air, self.dt_s = contact, air, float(dt_s)
        phi_a, gamma_a = contact.discretize(dt_s)
        phi_b, gamma_b = air.discretize(dt_s)
        # Index 0 = air (b), 1 = contact (a); selected per axis each step.
        self._phi = np.stack([phi_b, phi_a])
        self._gamma = np.stack([gamma_b, gamma_a])
        self.position = np.zeros(num_axes)
        self.velocity = np.zeros(num_axes)

    def reset(self, position_m=0.0, velocity_m_s=0.0):
        """Set the state: position [m] and velocity [m/s] per axis."""
        n = self.position.shape
        self.position = np.broadcast_to(np.asarray(position_m, float), n).copy()
        self.velocity = np.broadcast_to(np.asarray(velocity_m_s, float), n).copy()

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
        sel = np.asarray(contact, dtype=np.intp)
        phi = self._phi[sel]
        gamma = self._gamma[sel]
        z = np.asarray(supported_position_m, float)
        e = self.position - z
        f = np.asarray(force_n, float)
        e_next = phi[:, 0, 0] * e + phi[:, 0, 1] * self.velocity + gamma[:, 0] * f
        v_next = phi[:, 1, 0] * e + phi[:, 1, 1] * self.velocity + gamma[:, 1] * f
        self.position = e_next + z
        self.velocity = v_next
