"""Admittance laws for groups of axes side by side (docs/design.md, *Five axes*).

With five axes the translations x, y, z and the rotations phi_y, phi_z each
have their own :class:`~chisel_admittance.admittance_law.AdmittanceLaw`: the
same laws with the rotational drive's phase lead, inverse and velocity limit.
:class:`StackedLaw` runs them as one: inputs are split by group, the commands
concatenated, and every switch, restart and reset applies to all groups at
once, so the whole device always runs one law.
"""

import math

import numpy as np

from chisel_common.vectors import as_floats

from .admittance_law import Command

__all__ = ['StackedLaw']


class StackedLaw:
    """Several :class:`AdmittanceLaw` objects, one per group of axes, run as one.

    Parameters
    ----------
    laws : sequence of AdmittanceLaw
        One per group, in axis order; all with the same selected law.
    """

    def __init__(self, laws):
        self.laws = tuple(laws)
        if not self.laws:
            raise ValueError('StackedLaw needs at least one law')
        if len({law.controller for law in self.laws}) != 1:
            raise ValueError('every group must run the same law')
        bounds, start = [], 0
        for law in self.laws:
            bounds.append((start, start + law.num_axes))
            start += law.num_axes
        self._bounds = tuple(bounds)

    @property
    def num_axes(self):
        """Number of axes of all groups."""
        return self._bounds[-1][1]

    @property
    def available(self):
        """The laws every group can run."""
        return tuple(c for c in self.laws[0].available
                     if all(c in law.available for law in self.laws))

    @property
    def controller(self):
        """str: The selected law (the same in every group)."""
        return self.laws[0].controller

    @property
    def weights(self):
        """Tuple of float: the blend weights (the same in every group)."""
        return self.laws[0].weights

    @property
    def blend(self):
        """float: The weight of the selected law."""
        return self.laws[0].blend

    def _split(self, values):
        values = list(values)
        return [values[a:b] for a, b in self._bounds]

    def reset(self):
        """Reset every group (:meth:`AdmittanceLaw.reset`)."""
        for law in self.laws:
            law.reset()

    def restart(self, error_m):
        """Restart every group on its part of ``error_m`` (:meth:`AdmittanceLaw.restart`)."""
        for law, error in zip(self.laws, self._split(error_m)):
            law.restart(error)

    def select(self, controller):
        """Select a law in every group (checked in all before any switches)."""
        if controller not in self.available:
            raise ValueError(f"controller must be one of {', '.join(self.available)},"
                             f' got {controller!r}')
        for law in self.laws:
            law.select(controller)

    def copy_state_from(self, other):
        """Take every group's state from ``other`` (a :class:`StackedLaw` of the same shape)."""
        for law, old in zip(self.laws, other.laws):
            law.copy_state_from(old)

    def step(self, reference_position_m, drive_position_m, feedforward_velocity_m_s,
             proper_feedforward_velocity_m_s, reference_velocity_m_s=None,
             reference_next_velocity_m_s=None):
        """One cycle of every group (arguments as :meth:`AdmittanceLaw.step`, all axes)."""
        n = self.num_axes
        given = (reference_position_m, drive_position_m, feedforward_velocity_m_s,
                 proper_feedforward_velocity_m_s)
        inputs = [as_floats(a, n) for a in given]
        optional = [[] if a is None else as_floats(a, n)
                    for a in (reference_velocity_m_s, reference_next_velocity_m_s)]
        if not all(optional) and any(law.mf_lead is not None for law in self.laws):
            raise ValueError('reference_velocity_m_s and reference_next_velocity_m_s are'
                             ' required by the model-following law')
        if not all(math.isfinite(v) for a in inputs + optional for v in a):
            # A non-finite input in any group stops the whole device, and no
            # group's state advances (as in AdmittanceLaw.step).
            zero = np.zeros(n)
            return Command(zero, zero, zero, zero, np.zeros(n, bool), True)
        parts = [self._split(a) if a else [[]] * len(self.laws) for a in inputs + optional]
        out = ([], [], [], [], [])
        for i, law in enumerate(self.laws):
            for joined, values in zip(out, law.step_values(*(p[i] for p in parts))):
                joined.extend(values)
        return Command(*map(np.array, out), False)
