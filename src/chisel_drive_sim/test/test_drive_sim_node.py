"""The drive_sim node in this process (a real rclpy context, no graph needed)."""

import rclpy


def test_late_ticks_are_still_counted_once_the_driver_is_released():
    # The process logs the run's figures (close()) after the lifecycle shutdown
    # has released the driver: its late ticks must still be there.
    from chisel_drive_sim.drive_sim_node import DriveSimNode
    rclpy.init(args=['--ros-args', '-p', 'timing_mode:=realtime'])
    try:
        node = DriveSimNode()
        node.trigger_configure()
        schedule = node.driver.schedule
        schedule.start(0)
        assert list(schedule.due(10 * node.dt_ns)) == list(range(11))  # woke 10 periods late
        assert node.missed_ticks == 10
        node.trigger_cleanup()
        assert node.driver is None and node.missed_ticks == 10
        node.trigger_configure()  # a new run continues the count
        node.driver.schedule.start(0)
        list(node.driver.schedule.due(3 * node.dt_ns))
        assert node.missed_ticks == 13
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
