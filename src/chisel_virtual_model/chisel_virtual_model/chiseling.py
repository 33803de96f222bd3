"""The virtual-model side of one control cycle (docs/design.md, cycle steps 3-6).

:class:`ChiselingModel` chains the low-pass filter, the blow detector, the
supported object, the situation (Eq 14), the proper model driven by the raw
force (the reference), and the two feed-forward models driven by the filtered
force: the modified model (Eq 19, for 2 DOF control) and the proper model (for
conventional control). The virtual_model node and the in-process simulator
both call :meth:`ChiselingModel.step` once per cycle.
"""

from dataclasses import dataclass
import math

import numpy as np

from chisel_common.vectors import as_floats

from .low_pass import LowPassFilter
from .supported_object import BlowDetector, SupportedObject
from .virtual_model import VirtualModel

__all__ = ['ChiselingModel', 'ModelOutput']


@dataclass(frozen=True)
class ModelOutput:
    """The model's outputs at ``t_k`` (before its states advance), and the reference's next state.

    All arrays have one entry per axis: the translations x, y, z [m, N], then
    with five axes the rotations phi_y, phi_z [rad, N m] (``force_n`` holds the
    torques ty, tz there, as the rotational model renders them).
    ``reference_next_*`` is the reference at ``t_k+1``: its state once it has
    advanced over ``[t_k, t_k+1]`` with ``F_k`` held (step 6 of the cycle), the
    value cycle ``k+1`` publishes unless a re-sync moves it (docs/design.md,
    *The model-following controller*).
    """

    force_n: np.ndarray
    filtered_force_n: np.ndarray
    reference_position_m: np.ndarray
    reference_velocity_m_s: np.ndarray
    reference_next_position_m: np.ndarray
    reference_next_velocity_m_s: np.ndarray
    feedforward_position_m: np.ndarray
    feedforward_velocity_m_s: np.ndarray
    proper_feedforward_position_m: np.ndarray
    proper_feedforward_velocity_m_s: np.ndarray
    supported_position_m: float
    contact: bool
    split: bool
    blow_peak_n: float
    blow_advance_m: float
    rejected: bool


class ChiselingModel:
    """Virtual model with tissue, blows and split along one chiseling axis.

    Parameters
    ----------
    contact, air : ModelParameters
        Table 1 situations (a) and (b).
    cutoff_rad_s : float
        Low-pass cut-off ``w_f`` [rad/s].
    dt_s : float
        Control period [s].
    chiseling_axis : int
        Index of the axis the tissue lies along (1 = y).
    blow_detector : BlowDetector
    supported_object : SupportedObject
    force_range_n : float
        Largest plausible force magnitude; a sample beyond it, or non-finite,
        is rejected and the last good sample is used instead (docs/design.md, *Safety*).
    num_translations : int
        Translational axes (x, y, z: 3); :attr:`num_axes` counts the rotations too.
    walls : Walls, optional
        Workspace walls of all three models (docs/design.md, *Workspace walls*).
    rotation : RotationalModel, optional
        The rotations phi_y, phi_z (docs/design.md, *Five axes*): inputs and
        outputs then have ``num_translations + 2`` entries, the torques ty, tz last.
    torque_range_n_m : float
        With ``rotation``: largest plausible torque magnitude; beyond it, or
        non-finite, the sample is rejected like a bad force.
    entry_sync_lag_s : float or None
        When Eq 14 switches to contact, the proper feed-forward model (the one
        conventional control commands) is put on the chiseling axis at
        ``x_d + lag v_d``, where the drive will come to rest, so its spring
        renders the drive's penetration and not the lead the model gained on
        a friction-slowed drive (docs/design.md, *Contact without chatter*).
        ``None`` keeps the printed model (no re-sync).
    """

    def __init__(self, contact, air, cutoff_rad_s, dt_s, chiseling_axis=1,
                 blow_detector=None, supported_object=None, force_range_n=2000.0,
                 num_translations=3, walls=None, rotation=None, torque_range_n_m=100.0,
                 entry_sync_lag_s=None):
        if not 0 <= chiseling_axis < num_translations:
            raise ValueError(f'chiseling_axis must be in [0, {num_translations}),'
                             f' got {chiseling_axis}')
        if not force_range_n > 0.0:
            raise ValueError(f'force_range_n must be > 0, got {force_range_n}')
        if not torque_range_n_m > 0.0:
            raise ValueError(f'torque_range_n_m must be > 0, got {torque_range_n_m}')
        if entry_sync_lag_s is not None and not 0.0 <= entry_sync_lag_s < math.inf:
            raise ValueError(f'entry_sync_lag_s must be >= 0, got {entry_sync_lag_s}')
        self.entry_sync_lag_s = entry_sync_lag_s
        self.chiseling_axis = int(chiseling_axis)
        self.force_range_n = float(force_range_n)
        self.rotation = rotation
        self._num_inputs = num_translations + (rotation.num_axes if rotation is not None else 0)
        self._limits = [float(force_range_n)] * num_translations + \
            [float(torque_range_n_m)] * (self._num_inputs - num_translations)
        self.dt_s = float(dt_s)
        self.low_pass = LowPassFilter(cutoff_rad_s, dt_s, num_translations)
        self.blow_detector = blow_detector or BlowDetector()
        self.supported_object = supported_object or SupportedObject()
        self.reference = VirtualModel(contact, air, dt_s, num_translations, walls=walls)
        self.feedforward = VirtualModel(contact, air, dt_s, num_translations, modified=True,
                                        walls=walls)
        self.proper_feedforward = VirtualModel(contact, air, dt_s, num_translations, walls=walls)
        self._num_translations = num_translations
        self.reset(np.zeros(self._num_inputs))

    @property
    def num_axes(self):
        """All axes: the translations, and the rotations if there are any."""
        return self._num_inputs

    def reset(self, drive_position_m):
        """Start over with every model at rest at the drive's position (all axes)."""
        x = as_floats(drive_position_m, self._num_inputs)
        n = self._num_translations
        self.low_pass.reset(0.0)
        self.blow_detector.reset()
        self.supported_object.reset()
        for model in (self.reference, self.feedforward, self.proper_feedforward):
            model.reset(x[:n])
        if self.rotation is not None:
            self.rotation.reset(x[n:])
        self.last_force = [0.0] * self._num_inputs
        self.rejected_samples = 0
        self._last_drive_position_m = float(x[self.chiseling_axis])
        self._was_in_contact = False

    def resync(self, drive_position_m, drive_velocity_m_s):
        """Put the three models on the drive's measured state; keep the tissue and filter.

        After the loop was broken (a node restarted, the drive halted) the
        models must start from where the device is, or the controller would
        see the whole drift as position error (docs/design.md, *Faults and
        restarts*). The supported object, the split, the blow detector and the
        low-pass filter keep their states: the tissue did not change, and the
        filtered force stays continuous.
        """
        x = as_floats(drive_position_m, self._num_inputs)
        v = as_floats(drive_velocity_m_s, self._num_inputs)
        n = self._num_translations
        for model in (self.reference, self.feedforward, self.proper_feedforward):
            model.reset(x[:n], v[:n])
        self._last_drive_position_m = float(x[self.chiseling_axis])
        if self.rotation is not None:
            self.rotation.resync(x[n:], v[n:])

    def copy_state_from(self, other):
        """Take every state of ``other`` (a running model whose parameters changed)."""
        self.low_pass.values = list(other.low_pass.values)
        for name in ('reference', 'feedforward', 'proper_feedforward'):
            src, dst = getattr(other, name), getattr(self, name)
            dst.x, dst.v = list(src.x), list(src.v)
        self.blow_detector.in_blow = other.blow_detector.in_blow
        self.blow_detector.peak_n = other.blow_detector.peak_n
        self.supported_object.position_m = other.supported_object.position_m
        self.supported_object.split = other.supported_object.split
        self.last_force = list(other.last_force)
        self.rejected_samples = other.rejected_samples
        self._last_drive_position_m = other._last_drive_position_m
        self._was_in_contact = other._was_in_contact
        if self.rotation is not None:
            self.rotation.copy_state_from(other.rotation)

    def accept(self, force_n):
        """Return ``(force, rejected)``: the sample as floats, or the last good one if bad."""
        try:
            f = as_floats(force_n, self._num_inputs)
        except (ValueError, TypeError):
            f = None
        if f is None or not all(math.isfinite(v) and abs(v) <= limit
                                for v, limit in zip(f, self._limits)):
            self.rejected_samples += 1
            return list(self.last_force), True
        self.last_force = f
        return list(f), False

    def _model_mask(self, contact, filtered_force_n, model_position_m):
        """Return the reference model's contact mask (``SupportedObject.model_in_contact``)."""
        mask = [False] * self._num_translations
        mask[self.chiseling_axis] = self.supported_object.model_in_contact(
            contact, filtered_force_n, model_position_m)
        return mask

    def step(self, force_n, drive_position_m):
        """Run steps 3-6 of cycle k for the model; return its :class:`ModelOutput`.

        Parameters
        ----------
        force_n : array_like
            Raw force sample ``F_k`` per axis [N] (then the torques ty, tz [N m]).
        drive_position_m : array_like
            Measured drive position ``x_d,k`` per axis [m] (then the angles [rad]).
        """
        f_all, rejected = self.accept(force_n)
        x_all = as_floats(drive_position_m, self._num_inputs)
        n = self._num_translations
        f, x_d = f_all[:n], x_all[:n]
        ax = self.chiseling_axis
        obj = self.supported_object
        peak = self.blow_detector.step(f[ax])
        advance = obj.on_blow(peak, x_d[ax]) if peak > 0.0 else 0.0
        f_v = self.low_pass.values
        # Eq 14 with the drive's velocity over the last period: a drive moving
        # out is judged by its stopping point (docs/design.md, *Contact without chatter*).
        v_d = (x_d[ax] - self._last_drive_position_m) / self.dt_s
        self._last_drive_position_m = x_d[ax]
        contact = obj.in_contact(f_v[ax], x_d[ax], v_d)
        if contact and not self._was_in_contact and self.entry_sync_lag_s is not None:
            # The switch into contact: the proper feed-forward model starts
            # where the drive will rest (docs/design.md, *Contact without chatter*).
            self.proper_feedforward.x[ax] = x_d[ax] + self.entry_sync_lag_s * v_d
        self._was_in_contact = contact
        contact_mask = [False] * self._num_translations
        contact_mask[ax] = contact
        z = [0.0] * self._num_translations
        z[ax] = obj.position_m
        ref, ff, ffp = self.reference, self.feedforward, self.proper_feedforward
        if self.rotation is None:
            f_out, f_v_out = f, f_v
            (rx, rv), (fx, fv), (px, pv) = (ref.x, ref.v), (ff.x, ff.v), (ffp.x, ffp.v)
        else:
            rot = self.rotation
            t_v, ((rrx, rrv), (rfx, rfv), (rpx, rpv)) = rot.outputs()
            f_out, f_v_out = f + rot.clip(f_all[n:]), f_v + t_v
            rx, rv, fx, fv = ref.x + rrx, ref.v + rrv, ff.x + rfx, ff.v + rfv
            px, pv = ffp.x + rpx, ffp.v + rpv
        # The outputs at t_k, copied before the states advance.
        now = dict(
            force_n=np.array(f_out), filtered_force_n=np.array(f_v_out),
            reference_position_m=np.array(rx), reference_velocity_m_s=np.array(rv),
            feedforward_position_m=np.array(fx), feedforward_velocity_m_s=np.array(fv),
            proper_feedforward_position_m=np.array(px),
            proper_feedforward_velocity_m_s=np.array(pv))
        ref.advance(f, self._model_mask(contact, f_v[ax], ref.x[ax]), z)
        ff.advance(f_v, contact_mask, z)
        ffp.advance(f_v, contact_mask, z)
        self.low_pass.advance(f)
        if self.rotation is None:
            nx, nv = ref.x, ref.v
        else:
            self.rotation.advance(f_all[n:], x_all[n:], contact)
            nx, nv = ref.x + self.rotation.reference.x, ref.v + self.rotation.reference.v
        # The reference at t_k+1: step 6's advance, which the controller's
        # model-following feed-forward needs at t_k.
        out = ModelOutput(
            reference_next_position_m=np.array(nx), reference_next_velocity_m_s=np.array(nv),
            supported_position_m=obj.position_m, contact=contact, split=obj.split,
            blow_peak_n=peak, blow_advance_m=advance, rejected=rejected, **now)
        return out
