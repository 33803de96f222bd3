"""The virtual model's outputs as messages (shared by the node and the simulator)."""

import numpy as np

from chisel_common.messages import joint_state_msg
from chisel_common.topics import AXES, FEEDFORWARD_JOINTS, TISSUE_JOINTS

__all__ = ['reference_msg', 'feedforward_msg', 'tissue_msg']


def reference_msg(t_ns, out):
    """Proper model on the raw force: position, velocity; effort = the raw force."""
    return joint_state_msg(t_ns, AXES, out.reference_position_m, out.reference_velocity_m_s,
                           out.force_n)


def feedforward_msg(t_ns, out):
    """Both feed-forward models on F_v (modified, then proper); effort = F_v."""
    return joint_state_msg(
        t_ns, FEEDFORWARD_JOINTS,
        np.concatenate([out.feedforward_position_m, out.proper_feedforward_position_m]),
        np.concatenate([out.feedforward_velocity_m_s, out.proper_feedforward_velocity_m_s]),
        np.concatenate([out.filtered_force_n, out.filtered_force_n]))


def tissue_msg(t_ns, out):
    """Supported object z, situation and split; effort[0] = peak of a blow ending now."""
    return joint_state_msg(
        t_ns, TISSUE_JOINTS,
        (out.supported_position_m, float(out.contact), float(out.split)),
        (),
        (out.blow_peak_n, 0.0, 0.0))
