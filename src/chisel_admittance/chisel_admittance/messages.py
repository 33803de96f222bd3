"""The velocity command as a message (shared by the node and the simulator)."""

from chisel_common.messages import joint_state_msg
from chisel_common.topics import AXES
from chisel_common.wire import COMMAND

__all__ = ['command_msg', 'command_bytes']


def command_msg(t_ns, velocity_m_s, names=AXES):
    """Velocity command per axis; position and effort mean nothing here and stay empty."""
    return joint_state_msg(t_ns, names, velocity=velocity_m_s)


def command_bytes(t_ns, velocity_m_s, layout=COMMAND):
    """Return the CDR bytes of :func:`command_msg` (the hot path publishes bytes).

    ``layout`` is the graph's command layout (``GraphLayouts.command``).
    """
    return layout.encode(t_ns, velocity_m_s)
