"""The virtual model's outputs as messages (shared by the node and the simulator)."""

import numpy as np

from chisel_common.messages import joint_state_msg
from chisel_common.topics import AXES, TISSUE_JOINTS, feedforward_joints, reference_joints
from chisel_common.wire import graph_layouts

__all__ = ['reference_msg', 'feedforward_msg', 'tissue_msg', 'output_bytes']


def reference_msg(t_ns, out, names=AXES):
    """Proper model on the raw force at t_k, then at t_k+1; effort = the raw force (held)."""
    return joint_state_msg(
        t_ns, reference_joints(names),
        np.concatenate([out.reference_position_m, out.reference_next_position_m]),
        np.concatenate([out.reference_velocity_m_s, out.reference_next_velocity_m_s]),
        np.concatenate([out.force_n, out.force_n]))


def feedforward_msg(t_ns, out, names=AXES):
    """Both feed-forward models on F_v (modified, then proper); effort = F_v."""
    return joint_state_msg(
        t_ns, feedforward_joints(names),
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


def output_bytes(t_ns, out, layouts=graph_layouts(3)):
    """CDR bytes of the reference, feed-forward and tissue messages of one cycle.

    The same messages as :func:`reference_msg`, :func:`feedforward_msg` and
    :func:`tissue_msg`, byte for byte (the hot path publishes bytes), in the
    graph's ``layouts`` (:class:`~chisel_common.wire.GraphLayouts`).
    """
    f_v = out.filtered_force_n.tolist()
    f = out.force_n.tolist()
    return (
        layouts.reference.encode(
            t_ns, out.reference_position_m.tolist() + out.reference_next_position_m.tolist(),
            out.reference_velocity_m_s.tolist() + out.reference_next_velocity_m_s.tolist(),
            f + f),
        layouts.feedforward.encode(
            t_ns, out.feedforward_position_m.tolist() + out.proper_feedforward_position_m.tolist(),
            out.feedforward_velocity_m_s.tolist() + out.proper_feedforward_velocity_m_s.tolist(),
            f_v + f_v),
        layouts.tissue.encode(t_ns,
                              (out.supported_position_m, float(out.contact), float(out.split)),
                              (out.blow_peak_n, 0.0, 0.0)),
    )
