"""Fading the command in after the loop was broken (docs/design.md, *Faults and restarts*).

When the controller starts, or resumes after its watchdog commanded zero, the
device is at rest (or stopping) while the law's output may not be: the
operator still pushes. Publishing that output at once would step the command
by up to the velocity limit. :class:`EngageRamp` weights the command with
``w`` rising linearly from ``dt / ramp_s`` to 1 over ``ramp_s``, so two
consecutive commands differ by at most ``|u| dt / ramp_s`` plus the law's own
change (at the 0.76 m/s limit and the default 0.1 s: 7.6 mm/s a cycle).
"""

__all__ = ['EngageRamp']


class EngageRamp:
    """Weight of the command while the controller (re-)engages.

    Parameters
    ----------
    ramp_s : float
        Time from disengaged to full command [s]; 0 engages at once.
    dt_s : float
        Control period [s]: one :meth:`step` per command.
    engaged : bool
        Start engaged (weight 1) rather than at the start of a ramp.
    """

    def __init__(self, ramp_s, dt_s, engaged=False):
        if not ramp_s >= 0.0:
            raise ValueError(f'ramp_s must be >= 0, got {ramp_s}')
        if not dt_s > 0.0:
            raise ValueError(f'dt_s must be > 0, got {dt_s}')
        self._increment = 1.0 if ramp_s == 0.0 else min(1.0, dt_s / ramp_s)
        self.weight = 1.0 if engaged else 0.0

    @property
    def engaged(self):
        """True once the ramp has reached the full command."""
        return self.weight >= 1.0

    def disengage(self):
        """Start over: the next command is the first of a new ramp."""
        self.weight = 0.0

    def step(self):
        """Advance one command and return its weight in (0, 1]."""
        self.weight = min(1.0, self.weight + self._increment)
        return self.weight
