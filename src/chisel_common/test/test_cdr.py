import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState

from chisel_common.cdr import canonicalize
from chisel_common.messages import joint_state_msg, wrench_msg

STORE = get_typestore(Stores.ROS2_JAZZY)

CASES = [
    ('sensor_msgs/msg/JointState', JointState,
     joint_state_msg(5, ('x', 'y', 'z'), velocity=(1, 2, 3))),
    ('sensor_msgs/msg/JointState', JointState, JointState()),
    ('sensor_msgs/msg/JointState', JointState,
     joint_state_msg(123456789012, ('supported_object', 'contact', 'split'), (0.004, 1, 0), (),
                     (70.0, 0, 0))),
    ('geometry_msgs/msg/WrenchStamped', WrenchStamped,
     wrench_msg(1_000_000, (1.0, -2.0, 3.5, 0.1, 0.2, -0.3), 'force_sensor')),
]


@pytest.mark.parametrize('type_name, cls, msg', CASES)
def test_canonical_bytes_decode_to_the_same_message(type_name, cls, msg):
    data = canonicalize(serialize_message(msg), type_name)
    assert deserialize_message(data, cls) == msg


@pytest.mark.parametrize('type_name, cls, msg', CASES)
def test_canonical_bytes_equal_an_independent_cdr_encoder(type_name, cls, msg):
    # rosbags' own CDR serializer is the independent reference: exact size, zero padding.
    decoded = STORE.deserialize_cdr(canonicalize(serialize_message(msg), type_name), type_name)
    assert canonicalize(serialize_message(msg), type_name) == bytes(
        STORE.serialize_cdr(decoded, type_name))


def test_canonical_bytes_are_reproducible():
    msg = joint_state_msg(7, ('x', 'y', 'z'), (0.1, 0.2, 0.3), (np.pi, 0.0, -1.0))
    results = {canonicalize(serialize_message(msg), 'sensor_msgs/msg/JointState')
               for _ in range(50)}
    assert len(results) == 1


def test_errors():
    with pytest.raises(ValueError, match='unsupported type'):
        canonicalize(b'\x00\x01\x00\x00', 'std_msgs/msg/String')
    with pytest.raises(ValueError, match='ends inside'):
        canonicalize(b'\x00\x01\x00\x00\x01', 'geometry_msgs/msg/WrenchStamped')
