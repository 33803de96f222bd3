"""The drive's measured state as a message (shared by the node and the simulator)."""

from chisel_common.messages import joint_state_msg
from chisel_common.topics import AXES
from chisel_common.wire import JOINT_STATES

__all__ = ['joint_states_msg', 'joint_states_bytes']


def joint_states_msg(t_ns, position_m, velocity_m_s, names=AXES):
    """Measured position and velocity per axis (``names``) at the drive's sample time."""
    return joint_state_msg(t_ns, names, position_m, velocity_m_s)


def joint_states_bytes(t_ns, position_m, velocity_m_s, layout=JOINT_STATES):
    """Return the CDR bytes of :func:`joint_states_msg` (the hot path publishes bytes).

    ``layout`` is the graph's joint-state layout (``GraphLayouts.joint_states``).
    """
    return layout.encode(t_ns, position_m, velocity_m_s)
