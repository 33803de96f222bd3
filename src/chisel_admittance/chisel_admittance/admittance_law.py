"""Conventional, 2 DOF and model-following admittance control laws (paper Fig 2, 3, 12).

* conventional: ``u = v[P_V(F_v)]``, the proper model on the filtered force;
* 2 DOF: ``u = v[P~_V(F_v)] + C (x[P_V(F)] - x_d)``;
* model following (beyond the paper, docs/design.md, *The model-following
  controller*): ``u_k = (v_ref,k+1 - a v_ref,k) / ((1 - a) K_m)
  + C_mf (x_ref,k - x_d,k)``, the drive's exact inverse
  (:class:`~chisel_admittance.drive_inverse.DriveInverse`) taking the drive
  from the reference velocity at ``t_k`` to the one at ``t_k+1`` (which the
  virtual model computes), plus a phase lead of higher gain with integral
  action (its integral grows with the law's weight and holds on an axis
  whose command is limited or whose reference moves faster than
  ``integral_speed``).

Switching law on a running device must not jump the command (a force display
moves a heavy mass next to a person). Decision: each law has a weight in
[0, 1], the weights sum to 1, and the selected law's weight ramps linearly to
1 over ``switch_ramp_s`` while the others shrink in proportion:
``u = sum_c w_c u_c``. With the paper's two laws this is the blend
``u = beta (v_ff + C e) + (1 - beta) v_ff_proper``. Every law's state (the
phase leads' lag states; the drive inverse has none) advances every cycle, so
a law is warm when it is selected. In air the two feed-forward
velocities of the paper's laws are equal (k = 0), so their ramp only fades
the feedback.
"""

from dataclasses import dataclass
import math

import numpy as np

from chisel_common.vectors import as_floats

__all__ = ['CONTROLLERS', 'PAPER_CONTROLLERS', 'AdmittanceLaw', 'Command']

#: Every law, in the order of :attr:`AdmittanceLaw.weights`.
CONTROLLERS = ('two_dof', 'conventional', 'model_following')
#: The paper's two laws (``--controller both``).
PAPER_CONTROLLERS = CONTROLLERS[:2]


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
        The phase leads' contribution (weighted by the blend).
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
    """Admittance control laws with phase leads, blend ramp and command limits.

    Parameters
    ----------
    phase_lead : PhaseLead
        ``C``, the 2 DOF law's feedback.
    controller : {'two_dof', 'conventional', 'model_following'}
    velocity_limit : float
        Commands are limited to +-this (the device's maximum velocity), in the
        unit of the law's axes: [m/s] for translations, [rad/s] for rotations.
    switch_ramp_s : float
        Time to blend from one law to another [s]; 0 switches at once.
    model_following : tuple of (PhaseLead, DriveInverse), optional
        ``(C_mf, D^-1)`` of the model-following law; without it that law
        cannot be selected.
    integral_speed : float
        ``C_mf``'s integral (if it has one) grows only while the reference
        moves slower than this on the axis (``|v_ref| <=``, the unit of
        ``velocity_limit``; default: always): it is for the static offset,
        not the lag of a moving reference.
    """

    def __init__(self, phase_lead, controller='two_dof', velocity_limit=0.76,
                 switch_ramp_s=0.05, model_following=None, integral_speed=math.inf):
        if not velocity_limit > 0.0:
            raise ValueError(f'velocity_limit must be > 0, got {velocity_limit}')
        if not integral_speed >= 0.0:
            raise ValueError(f'integral_speed must be >= 0, got {integral_speed}')
        self.integral_speed = float(integral_speed)
        if not switch_ramp_s >= 0.0:
            raise ValueError(f'switch_ramp_s must be >= 0, got {switch_ramp_s}')
        self.phase_lead = phase_lead
        self.mf_lead, self.drive_inverse = model_following or (None, None)
        self.velocity_limit = float(velocity_limit)
        self.switch_ramp_s = float(switch_ramp_s)
        self.controller = self._checked(controller)
        self.weights = self._one_hot()

    @property
    def num_axes(self):
        """Number of axes the law commands."""
        return len(self.phase_lead.q)

    @property
    def available(self):
        """The laws this instance can run (``model_following`` only with its parts)."""
        return CONTROLLERS if self.mf_lead is not None else PAPER_CONTROLLERS

    @property
    def blend(self):
        """float: The weight of the selected law (1 once a switch has finished)."""
        return self.weights[CONTROLLERS.index(self.controller)]

    def _checked(self, controller):
        if controller not in self.available:
            raise ValueError(f"controller must be one of {', '.join(self.available)},"
                             f' got {controller!r}')
        return controller

    def _one_hot(self):
        return tuple(1.0 if c == self.controller else 0.0 for c in CONTROLLERS)

    def reset(self):
        """Clear every law's state and jump the weights to the selected law."""
        self.phase_lead.reset()
        if self.mf_lead is not None:
            self.mf_lead.reset()
        self.weights = self._one_hot()

    def restart(self, error_m):
        """Restart the laws' states after the loop was broken, keeping the weights.

        The phase leads start in their steady state on ``error_m`` (lag state
        = error: no derivative kick; docs/design.md, *Faults and restarts*).
        """
        self.phase_lead.reset(error_m)
        if self.mf_lead is not None:
            self.mf_lead.reset(error_m)

    def copy_state_from(self, other):
        """Take every law's state, the selection and the weights of ``other``.

        A running law whose parameters changed is rebuilt and takes the old
        one's states: the command does not jump (a switch still ramps).
        """
        self.phase_lead.lag_state = other.phase_lead.lag_state.copy()
        if self.mf_lead is not None and other.mf_lead is not None:
            self.mf_lead.lag_state = other.mf_lead.lag_state.copy()
            self.mf_lead.integral_state = other.mf_lead.integral_state.copy()
        self.controller = other.controller
        self.weights = other.weights

    def select(self, controller):
        """Select a law; the command blends to it over ``switch_ramp_s``."""
        self.controller = self._checked(controller)

    def step(self, reference_position_m, drive_position_m, feedforward_velocity_m_s,
             proper_feedforward_velocity_m_s, reference_velocity_m_s=None,
             reference_next_velocity_m_s=None):
        """Compute the command of this cycle and advance every law's state.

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
        reference_velocity_m_s : array_like, optional
            ``v[P_V(F)]`` at ``t_k`` [m/s]; required when the law has its
            model-following parts.
        reference_next_velocity_m_s : array_like, optional
            ``v[P_V(F)]`` at ``t_k+1``, as the virtual model advanced it with
            ``F_k`` held [m/s]; required with ``reference_velocity_m_s``. The
            paper's laws never read it nor ``reference_velocity_m_s``.
        """
        n = len(self.phase_lead.q)
        x_ref = as_floats(reference_position_m, n)
        x_d = as_floats(drive_position_m, n)
        v_ff = as_floats(feedforward_velocity_m_s, n)
        v_ffp = as_floats(proper_feedforward_velocity_m_s, n)
        mf = self.mf_lead is not None
        if mf and (reference_velocity_m_s is None or reference_next_velocity_m_s is None):
            raise ValueError('reference_velocity_m_s and reference_next_velocity_m_s are'
                             ' required by the model-following law')
        v_ref = as_floats(reference_velocity_m_s, n) if mf else []
        v_next = as_floats(reference_next_velocity_m_s, n) if mf else []
        if not all(map(math.isfinite, x_ref + x_d + v_ff + v_ffp + v_ref + v_next)):
            zero = np.zeros(n)
            return Command(zero, zero, zero, zero, np.zeros(n, bool), True)
        return Command(*map(np.array, self.step_values(x_ref, x_d, v_ff, v_ffp, v_ref, v_next)),
                       False)

    def step_values(self, x_ref, x_d, v_ff, v_ffp, v_ref, v_next):
        """:meth:`step` on lists of finite floats; return its lists, no :class:`Command`.

        ``(velocity, unlimited, feedback, error, limited)``; ``v_ref`` and
        ``v_next`` may be empty without the model-following parts. The
        caller has converted and checked the inputs (:meth:`step`, or
        :class:`~chisel_admittance.stacked_law.StackedLaw` once for all its
        groups): this is the 1 kHz path, without numpy.
        """
        mf = self.mf_lead is not None
        error = [r - d for r, d in zip(x_ref, x_d)]
        w2, wc, wm = self.weights
        feedback = [w2 * c for c in self.phase_lead.output_values(error)]
        unlimited = [w2 * a + wc * b for a, b in zip(v_ff, v_ffp)]
        if mf:
            inverse = self.drive_inverse.command_values(v_next, v_ref)
            unlimited = [u + wm * i for u, i in zip(unlimited, inverse)]
            feedback = [f + wm * c for f, c in zip(feedback, self.mf_lead.output_values(error))]
        unlimited = [u + f for u, f in zip(unlimited, feedback)]
        limit = self.velocity_limit
        velocity = [min(max(u, -limit), limit) for u in unlimited]
        limited = [abs(u) > limit for u in unlimited]
        if mf:
            # The integral (if any) grows with the law's weight; it holds where
            # the command was limited (anti-windup) or the reference moves
            # faster than integral_speed (docs/design.md, "Integral action").
            speed = self.integral_speed
            self.mf_lead.advance(error, [0.0 if x or abs(v) > speed else wm
                                         for x, v in zip(limited, v_ref)])
        self.phase_lead.advance(error)
        self._ramp_weights()
        return velocity, unlimited, feedback, error, limited

    def _ramp_weights(self):
        i = CONTROLLERS.index(self.controller)
        w = self.weights
        if w[i] == 1.0:
            return
        if self.switch_ramp_s == 0.0:
            self.weights = self._one_hot()
            return
        target = min(1.0, w[i] + self.phase_lead.dt_s / self.switch_ramp_s)
        # The others give up the difference in proportion: the sum stays 1.
        scale = (1.0 - target) / (1.0 - w[i])
        self.weights = tuple(target if j == i else x * scale for j, x in enumerate(w))
