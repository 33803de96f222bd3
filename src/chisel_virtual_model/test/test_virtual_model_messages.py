"""The virtual model's output bytes, read back by rosbags (an independent CDR reader)."""

from dataclasses import fields

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from chisel_common import topics
from chisel_common.wire import graph_layouts
from chisel_virtual_model.chiseling import ModelOutput
from chisel_virtual_model.messages import output_bytes

STORE = get_typestore(Stores.ROS2_JAZZY)
T_NS = 1_700_000_000_123_456_789


def _output(num_axes):
    """A ModelOutput whose every value is distinct."""
    values, k = {}, 1
    for f in fields(ModelOutput):
        if f.name in ('contact', 'split', 'rejected'):
            values[f.name] = f.name == 'contact'
        elif f.name in ('supported_position_m', 'blow_peak_n', 'blow_advance_m'):
            values[f.name] = 0.001 * k
            k += 1
        else:
            values[f.name] = 0.001 * (k + np.arange(num_axes))
            k += num_axes
    return ModelOutput(**values)


@pytest.mark.parametrize('num_axes', [3, 5])
def test_each_output_sits_in_its_joint_and_field(num_axes):
    out = _output(num_axes)
    names = topics.joint_names(num_axes)
    reference, feedforward, tissue = (
        STORE.deserialize_cdr(data, 'sensor_msgs/msg/JointState')
        for data in output_bytes(T_NS, out, graph_layouts(num_axes), resyncs=7))
    for msg in (reference, feedforward, tissue):
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == T_NS
    # The axes, their next state, then the re-sync counter (a count, not an axis).
    assert tuple(reference.name) == names + tuple(f'{a}_next' for a in names) + ('resyncs',)
    np.testing.assert_array_equal(reference.position, np.concatenate(
        [out.reference_position_m, out.reference_next_position_m, [7.0]]))
    np.testing.assert_array_equal(reference.velocity, np.concatenate(
        [out.reference_velocity_m_s, out.reference_next_velocity_m_s, [0.0]]))
    np.testing.assert_array_equal(reference.effort, np.concatenate([out.force_n] * 2 + [[0.0]]))
    assert tuple(feedforward.name) == topics.feedforward_joints(names)
    np.testing.assert_array_equal(feedforward.position, np.concatenate(
        [out.feedforward_position_m, out.proper_feedforward_position_m]))
    np.testing.assert_array_equal(feedforward.velocity, np.concatenate(
        [out.feedforward_velocity_m_s, out.proper_feedforward_velocity_m_s]))
    np.testing.assert_array_equal(feedforward.effort, np.concatenate([out.filtered_force_n] * 2))
    assert tuple(tissue.name) == ('supported_object', 'contact', 'split')
    np.testing.assert_array_equal(tissue.position, [out.supported_position_m, 1.0, 0.0])
    assert len(tissue.velocity) == 0
    np.testing.assert_array_equal(tissue.effort, [out.blow_peak_n, 0.0, 0.0])
