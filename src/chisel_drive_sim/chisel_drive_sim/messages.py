"""The drive's measured state as a message (shared by the node and the simulator)."""

from chisel_common.messages import joint_state_msg
from chisel_common.topics import AXES
from chisel_common.wire import JOINT_STATES

__all__ = ['joint_states_msg', 'joint_states_bytes']


def joint_states_msg(t_ns, position_m, velocity_m_s):
    """Measured position and velocity per axis at the drive's sample time."""
    return joint_state_msg(t_ns, AXES, position_m, velocity_m_s)


def joint_states_bytes(t_ns, position_m, velocity_m_s):
    """Return the CDR bytes of :func:`joint_states_msg` (the hot path publishes bytes)."""
    return JOINT_STATES.encode(t_ns, position_m, velocity_m_s)
