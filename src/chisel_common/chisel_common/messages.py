"""Conversions between numpy arrays and the graph's standard messages.

Imports the message packages only (no rclpy node machinery), so the
in-process simulator builds byte-identical messages to the nodes'.
"""

from array import array
import importlib

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

__all__ = [
    'message_class', 'stamp_from_ns', 'ns_from_stamp', 'wrench_msg', 'wrench_values',
    'joint_state_msg', 'joint_field',
]

_NS = 1_000_000_000


def message_class(type_name):
    """Return the Python class of ``'pkg/msg/Type'`` (imports the message package).

    Raises
    ------
    ValueError
        If the name is not ``pkg/msg/Type`` or the type is not installed.
    """
    parts = type_name.split('/')
    if len(parts) != 3:
        raise ValueError(f'message type {type_name!r}: expected pkg/msg/Type')
    try:
        return getattr(importlib.import_module(f'{parts[0]}.{parts[1]}'), parts[2])
    except (ImportError, AttributeError):
        raise ValueError(f'message type {type_name!r} is not installed') from None


def stamp_from_ns(t_ns):
    """``builtin_interfaces/Time`` for integer nanoseconds."""
    t_ns = int(t_ns)
    return Time(sec=t_ns // _NS, nanosec=t_ns % _NS)


def ns_from_stamp(stamp):
    """Integer nanoseconds of a ``builtin_interfaces/Time``."""
    return stamp.sec * _NS + stamp.nanosec


def wrench_msg(t_ns, values, frame_id):
    """``WrenchStamped`` from ``(fx, fy, fz, tx, ty, tz)`` at ``t_ns``."""
    msg = WrenchStamped()
    msg.header.stamp = stamp_from_ns(t_ns)
    msg.header.frame_id = frame_id
    f, t = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z, t.x, t.y, t.z = (float(v) for v in values)
    return msg


def wrench_values(msg):
    """``(fx, fy, fz, tx, ty, tz)`` of a ``WrenchStamped`` as a numpy array."""
    f, t = msg.wrench.force, msg.wrench.torque
    return np.array([f.x, f.y, f.z, t.x, t.y, t.z])


def joint_state_msg(t_ns, names, position=(), velocity=(), effort=()):
    """``JointState`` at ``t_ns``; empty fields mean 'not meaningful here'."""
    msg = JointState()
    msg.header.stamp = stamp_from_ns(t_ns)
    msg.name = list(names)
    # array('d') skips the generated setters' per-element checks (about 3 us
    # of the 1 kHz budget per message); the serialized bytes are the same.
    msg.position = array('d', _floats(position))
    msg.velocity = array('d', _floats(velocity))
    msg.effort = array('d', _floats(effort))
    return msg


def _floats(values):
    return values.tolist() if isinstance(values, np.ndarray) else [float(v) for v in values]


def joint_field(msg, field, names):
    """Values of ``field`` (``'position'``...) for ``names``, in that order.

    Raises
    ------
    ValueError
        If a name is missing or the field is shorter than the name list.
    """
    values = getattr(msg, field)
    index = {n: i for i, n in enumerate(msg.name)}
    try:
        return np.array([values[index[n]] for n in names], dtype=float)
    except (KeyError, IndexError):
        raise ValueError(f'JointState lacks {field} for joints {list(names)}'
                         f' (has {list(msg.name)})') from None
