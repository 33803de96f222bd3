"""Conventional and 2 DOF admittance control laws (paper Fig 2, 3, 12).

* conventional: ``u = v[P_V(F_v)]``, the proper model on the filtered force;
* 2 DOF: ``u = v[P~_V(F_v)] + C (x[P_V(F)] - x_d)``.

Switching law on a running device must not jump the command (a force display
moves a heavy mass next to a person). Decision: a blend ``beta`` in [0, 1]
(1 = 2 DOF) ramps linearly to the selected law over ``switch_ramp_s``:
``u = beta (v_ff + C e) + (1 - beta) v_ff_proper``. The phase lead's state is
advanced in both laws so it is warm when 2 DOF is selected. In air the two
feed-forward velocities are equal (k = 0), so the ramp only fades the feedback.
"""

from dataclasses import dataclass
import math

import numpy as np

from chisel_common.vectors import as_floats

__all__ = ['CONTROLLERS', 'AdmittanceLaw', 'Command']

CONTROLLERS = ('two_dof', 'conventional')


@dataclass(frozen=True)
class Command:
    """One cycle's command.

    Attributes
    ----------
    velocity_m_s : numpy.ndarray
        Limited velocity command per axis [m/s].
    unlimited_m_s : numpy.ndarray
        The command before limiting.
    feedback_m_s : numpy.ndarray
        The phase lead's contribution (weighted by the blend).
    error_m : numpy.ndarray
        Position error ``x_ref - x_d``.
    limited : numpy.ndarray of bool
        Axes where the velocity limit acted.
    rejected : bool
        An input was non-finite: the command is zero and no state advanced.
    """

    velocity_m_s: np.ndarray
    unlimited_m_s: np.ndarray
    feedback_m_s: np.ndarray
    error_m: np.ndarray
    limited: np.ndarray
    rejected: bool


class AdmittanceLaw:
    """Admittance control law with phase lead, blend ramp and command limits.

    Parameters
    ----------
    phase_lead : PhaseLead
    controller : {'two_dof', 'conventional'}
    velocity_limit_m_s : float
        Commands are limited to +-this [m/s] (the device's maximum velocity).
    switch_ramp_s : float
        Time to blend from one law to the other [s]; 0 switches at once.
    """

    def __init__(self, phase_lead, controller='two_dof', velocity_limit_m_s=0.76,
                 switch_ramp_s=0.05):
        if controller not in CONTROLLERS:
            raise ValueError(f"controller must be one of {', '.join(CONTROLLERS)},"
                             f' got {controller!r}')
        if not velocity_limit_m_s > 0.0:
            raise ValueError(f'velocity_limit_m_s must be > 0, got {velocity_limit_m_s}')
        if not switch_ramp_s >= 0.0:
            raise ValueError(f'switch_ramp_s must be >= 0, got {switch_ramp_s}')
        self.phase_lead = phase_lead
        self.velocity_limit_m_s = float(velocity_limit_m_s)
        self.switch_ramp_s = float(switch_ramp_s)
        self.controller = controller
        self.blend = 1.0 if controller == 'two_dof' else 0.0

    def reset(self):
        """Clear the phase lead and jump the blend to the selected law."""
        self.phase_lead.reset()
        self.blend = 1.0 if self.controller == 'two_dof' else 0.0

    def select(self, controller):
        """Select a law; the command blends to it over ``switch_ramp_s``."""
        if controller not in CONTROLLERS:
            raise ValueError(f"controller must be one of {', '.join(CONTROLLERS)},"
                             f' got {controller!r}')
        self.controller = controller

    def step(self, reference_position_m, drive_position_m, feedforward_velocity_m_s,
             proper_feedforward_velocity_m_s):
        """Compute the command of this cycle and advance the phase lead.

        Parameters
        ----------
        reference_position_m : array_like
            ``x[P_V(F)]`` at ``t_k`` per axis [m].
        drive_position_m : array_like
            ``x_d`` at ``t_k`` per axis [m].
        feedforward_velocity_m_s : array_like
            ``v[P~_V(F_v)]`` (modified model) [m/s].
        proper_feedforward_velocity_m_s : array_like
            ``v[P_V(F_v)]`` (proper model, conventional law) [m/s].
        """
        n = len(self.phase_lead.q)
        x_ref = as_floats(reference_position_m, n)
        x_d = as_floats(drive_position_m, n)
        v_ff = as_floats(feedforward_velocity_m_s, n)
        v_ffp = as_floats(proper_feedforward_velocity_m_s, n)
        if not all(map(math.isfinite, x_ref + x_d + v_ff + v_ffp)):
            zero = np.zeros(n)
            return Command(zero, zero, zero, zero, np.zeros(n, bool), True)
        error = [r - d for r, d in zip(x_ref, x_d)]
        beta = self.blend
        feedback = [beta * c for c in self.phase_lead.output_values(error)]
        unlimited = [beta * a + (1.0 - beta) * b + c for a, b, c in zip(v_ff, v_ffp, feedback)]
        limit = self.velocity_limit_m_s
        velocity = [min(max(u, -limit), limit) for u in unlimited]
        self.phase_lead.advance(error)
        self._ramp_blend()
        return Command(np.array(velocity), np.array(unlimited), np.array(feedback),
                       np.array(error), np.array([abs(u) > limit for u in unlimited]), False)

    def _ramp_blend(self):
        target = 1.0 if self.controller == 'two_dof' else 0.0
        if self.switch_ramp_s == 0.0:
            self.blend = target
            return
        rate = self.phase_lead.dt_s / self.switch_ramp_s
        if self.blend < target:
            self.blend = min(target, self.blend + rate)
        elif self.blend > target:
            self.blend = max(target, self.blend - rate)
