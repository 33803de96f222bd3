"""The admittance node in this process (a real rclpy context, no graph needed)."""

import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter


@pytest.fixture
def node():
    from chisel_admittance.admittance_node import AdmittanceNode
    rclpy.init(args=['--ros-args', '-p', 'timing_mode:=realtime'])
    n = AdmittanceNode()
    n.trigger_configure()  # a managed node built here starts unconfigured
    try:
        yield n
    finally:
        n.destroy_node()
        rclpy.try_shutdown()


def test_watchdog_check_follows_a_live_timeout_change(node):
    # Checked every 1 ms cycle, and at least twice per timeout: 3 ms -> every
    # 1 ms, 1.2 ms -> every 0.6 ms.
    assert node.driver.watchdog_timer.timer_period_ns == 1_000_000
    result = node.set_parameters([Parameter('watchdog.timeout_s', value=0.0012)])[0]
    assert result.successful, result.reason
    assert node.driver.watchdog_timer.timer_period_ns == 600_000


def test_a_rejected_timeout_leaves_the_check_alone(node):
    result = node.set_parameters([Parameter('watchdog.timeout_s', value=-1.0)])[0]
    assert not result.successful
    assert node.driver.watchdog_timer.timer_period_ns == 1_000_000


def test_live_switch_to_model_following_keeps_every_law_state(node):
    law = node.law
    law.step([0.002] * 3, [0.0] * 3, [0.01] * 3, [0.01] * 3, [0.02] * 3, [0.03] * 3)
    q, q_mf = law.phase_lead.lag_state, law.mf_lead.lag_state
    result = node.set_parameters([Parameter('controller', value='model_following')])[0]
    assert result.successful, result.reason
    assert node.law.controller == 'model_following' and node.law.weights == (1.0, 0.0, 0.0)
    assert (node.law.phase_lead.lag_state == q).all()
    assert (node.law.mf_lead.lag_state == q_mf).all()
    result = node.set_parameters([Parameter('model_following.gain_per_s', value=-1.0)])[0]
    assert not result.successful and 'model_following.gain_per_s' in result.reason


def _inputs(node, x_ref, resyncs, x_d=0.0):
    """Feed one realtime cycle: drive state, reference (with its re-sync counter), feed-forward."""
    wire, n = node._wire, node._num_axes
    t_ns = node._now_ns()
    node._on_state(wire.joint_states.encode(t_ns, [x_d] * n, [0.0] * n))
    node._on_reference(wire.reference.encode(
        t_ns, [x_ref] * n + [x_ref] * n + [float(resyncs)], [0.0] * (2 * n + 1),
        [0.0] * (2 * n + 1)))
    node._on_feedforward(wire.feedforward.encode(t_ns, [0.0] * (2 * n), [0.0] * (2 * n),
                                                 [0.0] * (2 * n)))


def test_a_resynced_reference_commands_zero_then_fades_in(node):
    # The model re-syncs (its counter in the reference moves on) while this
    # node thinks the loop intact: the 50 mm error it was following is gone in
    # one cycle. The command of that cycle is zero and the next ones fade in
    # from there, instead of the step the law alone would make.
    from chisel_common import topics
    from chisel_common.testing import RawListener
    from chisel_common.wire import graph_layouts
    from sensor_msgs.msg import JointState
    # The inputs are stamped with the node's clock as they are fed: a test
    # process stalled past the 3 ms watchdog on a loaded machine (the package
    # suites run two at a time) would trip it and miss a cycle (seen in a
    # fresh clone: 149 cycles). The watchdog is not what this test is about.
    result = node.set_parameters([Parameter('watchdog.timeout_s', value=1.0)])[0]
    assert result.successful, result.reason
    node.trigger_activate()
    with RawListener(JointState, topics.COMMAND) as listener:
        assert listener.wait_for(lambda: node.pub_command.get_subscription_count() == 1)
        for _ in range(150):  # fading in on the 50 mm error, then fully engaged
            _inputs(node, 0.05, resyncs=4)
        before = node.cycles
        for _ in range(30):   # the reference on the drive, as the re-sync puts it
            _inputs(node, 0.0, resyncs=5)
        listener.wait_for(lambda: len(listener.messages) >= 180)
    got = listener.messages
    assert before == 150 and node.cycles == 180 and len(got) == 180
    layout = graph_layouts(3).command
    u = np.array([layout.decode(bytes(d), 'velocity', topics.AXES)[1] for d in got])
    # Fully engaged on the error: a command the restart must not step from.
    assert np.abs(u[149]).min() > 0.05, u[149]
    assert not u[150].any(), u[150]  # the re-sync's cycle: zero, a stop
    assert node.resync_restarts == 1  # the first reference's count (4) is no re-sync
    # Fading in from the stop on the new (zero) error: no step between commands.
    assert np.abs(np.diff(u[150:], axis=0)).max() < 1e-3, u[150:155]
