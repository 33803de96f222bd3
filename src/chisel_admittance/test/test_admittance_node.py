"""The admittance node in this process (a real rclpy context, no graph needed)."""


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
