"""Default topic, frame and joint names of the chisel graph (docs/design.md, *Topic contract*)."""

__all__ = [
    'AXES', 'ROTATION_AXES', 'NUM_AXES_CHOICES', 'joint_names', 'feedforward_joints',
    'reference_joints', 'next_joints', 'REFERENCE_JOINTS', 'RESYNC_JOINT',
    'WRENCH_COLUMNS', 'WRENCH', 'REFERENCE', 'FEEDFORWARD', 'TISSUE', 'COMMAND', 'JOINT_STATES',
    'CLOCK', 'DIAGNOSTICS', 'DRIVE_STATUS', 'GRAPH_TOPICS', 'TOPIC_TYPES', 'PUBLISHER_NODE',
    'FEEDFORWARD_JOINTS', 'TISSUE_JOINTS', 'SENSOR_FRAME', 'quiet',
]

#: The translations [m] (REP-103).
AXES = ('x', 'y', 'z')
#: The device's rotations about y and z [rad] (paper section 2), on with ``axes: 5``.
ROTATION_AXES = ('phi_y', 'phi_z')
#: The values of the ``axes`` parameter: three translations, or those and two rotations.
NUM_AXES_CHOICES = (3, 5)
#: The wrench column (fx fy fz tx ty tz) that drives each joint.
WRENCH_COLUMNS = {'x': 0, 'y': 1, 'z': 2, 'phi_y': 4, 'phi_z': 5}


def joint_names(num_axes):
    """Return the joint names of a graph of ``num_axes`` axes (3: x y z; 5: and phi_y phi_z)."""
    if num_axes == 3:
        return AXES
    if num_axes == 5:
        return AXES + ROTATION_AXES
    raise ValueError(f'axes must be 3 or 5, got {num_axes!r}')


def feedforward_joints(names):
    """Return the feed-forward message's joints for the axes ``names`` (FEEDFORWARD_JOINTS)."""
    return tuple(names) + tuple(f'{a}_proper' for a in names)


def next_joints(names):
    """Return the joints of the reference's next state for the axes ``names`` (``<axis>_next``)."""
    return tuple(f'{a}_next' for a in names)


#: The reference message's last pseudo-joint: its position counts the model's
#: re-syncs to the drive (see REFERENCE_JOINTS).
RESYNC_JOINT = 'resyncs'


def reference_joints(names):
    """Return the reference message's joints for the axes ``names`` (see REFERENCE_JOINTS)."""
    return tuple(names) + next_joints(names) + (RESYNC_JOINT,)


WRENCH = '/chisel/force_sensor/wrench'
REFERENCE = '/chisel/virtual_model/reference'
FEEDFORWARD = '/chisel/virtual_model/feedforward'
TISSUE = '/chisel/virtual_model/tissue'
COMMAND = '/chisel/drive/command'
JOINT_STATES = '/chisel/drive/joint_states'
CLOCK = '/clock'
DIAGNOSTICS = '/diagnostics'
#: The drive's state, published when it changes: following its commands, or
#: halted and why (docs/design.md, *Faults and restarts*).
DRIVE_STATUS = '/chisel/drive/status'

#: The six signal topics every bag of this workspace holds.
GRAPH_TOPICS = (WRENCH, REFERENCE, FEEDFORWARD, TISSUE, COMMAND, JOINT_STATES)

TOPIC_TYPES = {
    WRENCH: 'geometry_msgs/msg/WrenchStamped',
    REFERENCE: 'sensor_msgs/msg/JointState',
    FEEDFORWARD: 'sensor_msgs/msg/JointState',
    TISSUE: 'sensor_msgs/msg/JointState',
    COMMAND: 'sensor_msgs/msg/JointState',
    JOINT_STATES: 'sensor_msgs/msg/JointState',
    CLOCK: 'rosgraph_msgs/msg/Clock',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
    DRIVE_STATUS: 'diagnostic_msgs/msg/DiagnosticStatus',
}

#: The node expected to publish each signal topic (fully qualified): a
#: watchdog names it when its topic goes quiet, and a publisher from any other
#: node on the wrench or command topic is an intruder.
PUBLISHER_NODE = {
    WRENCH: '/chisel/force_sensor',
    REFERENCE: '/chisel/virtual_model',
    FEEDFORWARD: '/chisel/virtual_model',
    TISSUE: '/chisel/virtual_model',
    COMMAND: '/chisel/admittance',
    JOINT_STATES: '/chisel/drive_sim',
    DRIVE_STATUS: '/chisel/drive_sim',
}


def quiet(topic, age_ns):
    """Return the one-line diagnosis of a quiet topic, naming the node that should publish it."""
    return f'no {topic} from {PUBLISHER_NODE[topic]} for {age_ns * 1e-6:.1f} ms'


# The feed-forward message carries both feed-forward models on F_v so the
# controller can switch laws without waiting for the model node: the modified
# model (Eq 19, 2 DOF) under the axis names, the proper model (Eq 9,
# conventional) under '<axis>_proper'.
FEEDFORWARD_JOINTS = feedforward_joints(AXES)

# The reference message carries the proper model on the raw force at t_k under
# the axis names and, under '<axis>_next', its state at t_k+1: the model has
# already advanced it with F_k held (the cycle's ZOH step), and the
# model-following law needs v_ref,k+1 to lead rather than lag the reference
# (docs/design.md, *The model-following controller*). Its last joint,
# 'resyncs', is a counter, not an axis: its position is how often the model has
# re-synced to the drive since it started (velocity and effort 0). A re-sync
# moves the reference onto the drive in one cycle, and the controller restarts
# on the sample that says so, whichever node learnt of the break first
# (docs/design.md, *Faults and restarts*). Older bags lack the '_next' joints
# or the counter.
REFERENCE_JOINTS = reference_joints(AXES)

# Supported object z, then the chiseling-axis situation (1 = contact, Eq 14)
# and the split flag as 0/1 positions of pseudo-joints.
TISSUE_JOINTS = ('supported_object', 'contact', 'split')

SENSOR_FRAME = 'force_sensor'
