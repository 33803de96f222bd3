"""Default topic, frame and joint names of the chisel graph (docs/design.md, *Topic contract*)."""

__all__ = [
    'AXES', 'WRENCH', 'REFERENCE', 'FEEDFORWARD', 'TISSUE', 'COMMAND', 'JOINT_STATES',
    'CLOCK', 'DIAGNOSTICS', 'DRIVE_STATUS', 'GRAPH_TOPICS', 'TOPIC_TYPES', 'PUBLISHER_NODE',
    'FEEDFORWARD_JOINTS', 'TISSUE_JOINTS', 'SENSOR_FRAME',
]

AXES = ('x', 'y', 'z')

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

# The feed-forward message carries both feed-forward models on F_v so the
# controller can switch laws without waiting for the model node: the modified
# model (Eq 19, 2 DOF) under the axis names, the proper model (Eq 9,
# conventional) under '<axis>_proper'.
FEEDFORWARD_JOINTS = AXES + tuple(f'{a}_proper' for a in AXES)

# Supported object z, then the chiseling-axis situation (1 = contact, Eq 14)
# and the split flag as 0/1 positions of pseudo-joints.
TISSUE_JOINTS = ('supported_object', 'contact', 'split')

SENSOR_FRAME = 'force_sensor'
