"""The rotational virtual model of the axes phi_y and phi_z (docs/design.md, *Five axes*).

The device also rotates the chisel about y and z (paper section 2); the paper
models only the translations. Each rotation gets the same mass-damper-spring
form as Eq 9, with inertia, rotational damping and stiffness in place of mass,
damping and stiffness, and the same two situations:

* in air, inertia and damping only;
* while the chiseling axis is in contact with the tissue (Eq 14), a rotational
  spring and damper resist tilting the blade in the cut. The spring's rest
  angle is the drive's angle at the cycle the contact began: the cut holds the
  blade at the orientation it entered with.

The reference is the proper model on the raw torque; the 2 DOF feed-forward is
the modified model (Eq 19, no spring) and the conventional feed-forward the
proper model, both on the low-pass filtered torque (Eq 17, same cut-off as the
force). The driving torque is limited to the display's range (7.5 N m): the
device cannot render more (docs/design.md, *Five axes*, says what that means).
Walls at the rotation range's ends keep the wanted angle before the hard stops.
"""

from .low_pass import LowPassFilter
from .virtual_model import VirtualModel

__all__ = ['RotationalModel']


class RotationalModel:
    """Proper and feed-forward rotational models of ``num_axes`` rotations.

    Parameters
    ----------
    contact, air : ModelParameters
        Per situation: inertia [kg m^2] in ``mass_kg``, damping [N m s/rad] in
        ``damping_ns_m``, stiffness [N m/rad] in ``stiffness_n_m``.
    cutoff_rad_s : float
        Low-pass cut-off ``w_f`` of the torque [rad/s].
    dt_s : float
        Control period [s].
    walls : Walls, optional
        Rotation walls [rad] and their stiffness [N m/rad] and damping [N m s/rad].
    torque_limit_nm : float
        The display's largest torque; the driving torque is clipped to +-this [N m].
    num_axes : int
    """

    def __init__(self, contact, air, cutoff_rad_s, dt_s, walls=None, torque_limit_nm=7.5,
                 num_axes=2):
        if not torque_limit_nm > 0.0:
            raise ValueError(f'torque_limit_nm must be > 0, got {torque_limit_nm}')
        self.torque_limit_nm = float(torque_limit_nm)
        self.num_axes = int(num_axes)
        self.low_pass = LowPassFilter(cutoff_rad_s, dt_s, num_axes)
        self.reference = VirtualModel(contact, air, dt_s, num_axes, walls=walls)
        self.feedforward = VirtualModel(contact, air, dt_s, num_axes, modified=True,
                                        walls=walls)
        self.proper_feedforward = VirtualModel(contact, air, dt_s, num_axes, walls=walls)
        self.reset([0.0] * num_axes)

    @property
    def models(self):
        """The reference, modified feed-forward and proper feed-forward models."""
        return self.reference, self.feedforward, self.proper_feedforward

    def reset(self, drive_angle_rad):
        """Every model at rest at the drive's angle; the filter at zero; no cut."""
        self.low_pass.reset(0.0)
        for model in self.models:
            model.reset(drive_angle_rad)
        self.rest_angle_rad = list(map(float, drive_angle_rad))
        self.in_cut = False

    def resync(self, drive_angle_rad, drive_rate_rad_s):
        """Put the models on the drive's state; keep the filter and the cut's rest angle."""
        for model in self.models:
            model.reset(drive_angle_rad, drive_rate_rad_s)

    def copy_state_from(self, other):
        """Take every state of ``other`` (a running model whose parameters changed)."""
        self.low_pass.values = list(other.low_pass.values)
        for src, dst in zip(other.models, self.models):
            dst.x, dst.v = list(src.x), list(src.v)
        self.rest_angle_rad = list(other.rest_angle_rad)
        self.in_cut = other.in_cut

    def clip(self, torque_nm):
        """Return the torque as the display renders it: each value clipped to the limit."""
        limit = self.torque_limit_nm
        return [min(max(t, -limit), limit) for t in torque_nm]

    def outputs(self):
        """Return ``(filtered torque, [x, v] of reference, feed-forward, proper feed-forward)``."""
        return list(self.low_pass.values), [(m.x, m.v) for m in self.models]

    def advance(self, torque_nm, drive_angle_rad, in_cut):
        """Advance one period with ``torque_nm`` (clipped) held.

        Parameters
        ----------
        torque_nm : list of float
            Measured torque per rotation [N m], already accepted as plausible.
        drive_angle_rad : list of float
            Measured drive angle per rotation at ``t_k`` [rad].
        in_cut : bool
            The chiseling axis is in contact with the tissue this period (Eq 14).
        """
        if in_cut and not self.in_cut:
            self.rest_angle_rad = list(drive_angle_rad)
        self.in_cut = bool(in_cut)
        t = self.clip(torque_nm)
        mask = [self.in_cut] * self.num_axes
        rest = self.rest_angle_rad
        self.reference.advance(t, mask, rest)
        t_v = self.low_pass.values  # of clipped torques: within the limit
        self.feedforward.advance(t_v, mask, rest)
        self.proper_feedforward.advance(t_v, mask, rest)
        self.low_pass.advance(t)
