"""Mallet blows, the supported object and the switching condition (paper Eq 14-16).

Decisions of docs/design.md, *Blows, the supported object, the situation*:

* a blow starts when the raw force on the chiseling axis rises to the dead band
  ``F_d`` or above and ends when it falls below ``F_d - h``; its strength is its
  peak;
* at a blow's end, if ``z <= x_d`` and ``0 <= z <= delta``, ``z`` advances once by
  ``max(0, slope*F_peak + offset)`` (Eq 15);
* ``z > delta`` means the tissue has split, for good.

And of docs/design.md, *Contact without chatter*: Eq 14 judges a drive that
moves out of the tissue by its stopping point ``x_d + tau v_d`` (``v_d < 0``),
not by ``x_d`` alone; a drive at rest or moving in is judged as printed.
"""

import math

__all__ = ['BlowDetector', 'SupportedObject']


class BlowDetector:
    """Finds mallet blows in the raw force with a dead band and hysteresis.

    Parameters
    ----------
    dead_band_n : float
        ``F_d`` [N], > 0: a blow starts at or above it.
    hysteresis_n : float
        ``h`` [N], ``0 <= h < F_d``: a blow ends below ``F_d - h``.
    """

    def __init__(self, dead_band_n=30.0, hysteresis_n=2.0):
        if not dead_band_n > 0.0 or not math.isfinite(dead_band_n):
            raise ValueError(f'dead_band_n must be finite and > 0, got {dead_band_n}')
        if not 0.0 <= hysteresis_n < dead_band_n:
            raise ValueError(f'hysteresis_n must be in [0, dead_band_n), got {hysteresis_n}')
        self.dead_band_n = float(dead_band_n)
        self.hysteresis_n = float(hysteresis_n)
        self.reset()

    def reset(self):
        """Forget any blow in progress."""
        self.in_blow = False
        self.peak_n = 0.0

    def step(self, force_n):
        """Feed one raw force sample; return the blow's peak if a blow ends here, else 0."""
        if self.in_blow:
            if force_n < self.dead_band_n - self.hysteresis_n:
                peak, self.in_blow, self.peak_n = self.peak_n, False, 0.0
                return peak
            self.peak_n = max(self.peak_n, force_n)
        elif force_n >= self.dead_band_n:
            self.in_blow, self.peak_n = True, float(force_n)
        return 0.0


class SupportedObject:
    """Position ``z`` of the supported object in the tissue, and the split.

    Parameters
    ----------
    width_m : float
        Tissue width ``delta`` [m], > 0.
    advance_slope_m_per_n : float
        Slope of Eq 15 [m/N].
    advance_offset_m : float
        Offset of Eq 15 [m].
    initial_position_m : float
        ``z`` at reset [m] (the paper: 0, the tissue's entry surface).
    contact_tolerance_m : float
        A blow's Eq 16 condition ``z <= x_d`` holds with the drive up to this
        far before ``z`` [m] (default 0: the paper's condition exactly). A
        chisel held lightly against the tissue bounces by about 10 um about
        its surface, and where in that bounce a blow ends must not decide
        whether the blow counts (docs/design.md).
    exit_lookahead_s : float
        ``tau`` [s], >= 0, of Eq 14's exit: a drive moving out of the tissue
        (``v_d < 0``) is in contact only while ``z <= x_d + tau v_d`` (default
        0: the paper's Eq 14 exactly). Judged on ``x_d`` alone, the switch
        acts a drive's lag too late and the 2 DOF loop chatters about the
        surface (docs/design.md, *Contact without chatter*).
    model_contact : bool
        If true, the reference model is also in situation (a) while its own
        position is in the tissue (:meth:`model_in_contact`), so its spring
        engages and releases at zero compression (default false: Eq 14 alone;
        docs/design.md, *Contact without chatter*).
    """

    def __init__(self, width_m=0.01, advance_slope_m_per_n=6.38e-5,
                 advance_offset_m=-3.81e-4, initial_position_m=0.0, contact_tolerance_m=0.0,
                 exit_lookahead_s=0.0, model_contact=False):
        if not width_m > 0.0 or not math.isfinite(width_m):
            raise ValueError(f'width_m must be finite and > 0, got {width_m}')
        for name, value in (('advance_slope_m_per_n', advance_slope_m_per_n),
                            ('advance_offset_m', advance_offset_m),
                            ('initial_position_m', initial_position_m)):
            if not math.isfinite(value):
                raise ValueError(f'{name} must be finite, got {value}')
        self.width_m = float(width_m)
        self.advance_slope_m_per_n = float(advance_slope_m_per_n)
        self.advance_offset_m = float(advance_offset_m)
        self.initial_position_m = float(initial_position_m)
        if not 0.0 <= contact_tolerance_m < width_m:
            raise ValueError(f'contact_tolerance_m must be >= 0 and below width_m, got'
                             f' {contact_tolerance_m}')
        self.contact_tolerance_m = float(contact_tolerance_m)
        if not (math.isfinite(exit_lookahead_s) and exit_lookahead_s >= 0.0):
            raise ValueError(f'exit_lookahead_s must be finite and >= 0, got {exit_lookahead_s}')
        self.exit_lookahead_s = float(exit_lookahead_s)
        self.model_contact = bool(model_contact)
        self.reset()

    def reset(self):
        """Put ``z`` back to its initial position; the tissue is whole again."""
        self.position_m = self.initial_position_m
        self.split = False

    def advance_for(self, peak_n):
        """Eq 15: the advance a blow of ``peak_n`` causes [m], never negative."""
        return max(0.0, self.advance_slope_m_per_n * peak_n + self.advance_offset_m)

    def _inside(self):
        return 0.0 <= self.position_m <= self.width_m

    def on_blow(self, peak_n, drive_position_m):
        """Apply a blow of ``peak_n`` that ended with the drive at ``drive_position_m``.

        Returns
        -------
        float
            How far ``z`` moved [m] (0 if Eq 16's condition did not hold).
        """
        touching = self.position_m <= drive_position_m + self.contact_tolerance_m
        if self.split or not (touching and self._inside()):
            return 0.0
        step = self.advance_for(peak_n)
        self.position_m += step
        if self.position_m > self.width_m:
            self.split = True
        return step

    def in_contact(self, filtered_force_n, drive_position_m, drive_velocity_m_s=0.0):
        """Eq 14: situation (a) holds on the chiseling axis.

        ``F_v > 0``, ``z <= x_d + tau min(v_d, 0)``, ``x_d <= delta`` and
        ``0 <= z <= delta``, with ``tau`` = ``exit_lookahead_s``: a drive moving
        out is judged by where it would stop (docs/design.md, *Contact without
        chatter*); with ``v_d >= 0`` or ``tau = 0`` this is the printed Eq 14.
        """
        stop_m = drive_position_m + self.exit_lookahead_s * min(drive_velocity_m_s, 0.0)
        return (not self.split and filtered_force_n > 0.0
                and self.position_m <= stop_m and drive_position_m <= self.width_m
                and self._inside())

    def model_in_contact(self, drive_contact, filtered_force_n, model_position_m):
        """Return the situation of the reference model (the proper model on the raw force).

        Eq 14's ``drive_contact`` or, with ``model_contact``, Eq 14 judged on
        the model's own position: ``F_v > 0``, ``z <= x <= delta``,
        ``0 <= z <= delta`` (docs/design.md, *Contact without chatter*).
        """
        return drive_contact or (
            self.model_contact and not self.split and filtered_force_n > 0.0
            and self.position_m <= model_position_m <= self.width_m and self._inside())
