"""NodeLog: the same log records as rclpy's logger, throttled per call site, without inspect."""

import os
import subprocess
import sys
import textwrap

from chisel_common.node_log import NodeLog, fast_path_available


def test_the_pinned_rclpy_has_the_fast_path():
    # If this fails, every hot-path log line costs ~0.5 ms again (the fallback
    # is correct but slow): the module's docstring says what to look at.
    assert fast_path_available()


def test_throttle_is_per_call_site_and_by_the_given_clock():
    import rclpy.logging
    logger = rclpy.logging.get_logger('node_log_throttle_test')
    # Above every level used here: nothing is printed, the throttle still counts.
    logger.set_level(rclpy.logging.LoggingSeverity.FATAL)
    now = [100.0]
    log = NodeLog(logger, clock_s=lambda: now[0])

    def site_a():
        return log.warning('a', throttle_s=1.0)

    def site_b():
        return log.warning('b', throttle_s=1.0)
    site_a()
    site_b()
    assert log.suppressed == 0
    site_a()
    site_a()
    assert log.suppressed == 2
    now[0] += 0.999
    site_b()
    assert log.suppressed == 3
    now[0] += 0.002
    site_a()
    site_b()
    assert log.suppressed == 3
    # Unthrottled calls are never suppressed.
    for _ in range(5):
        log.info('c')
    assert log.suppressed == 3


SCRIPT = textwrap.dedent('''
    import rclpy
    from chisel_common.node_log import NodeLog
    rclpy.init()
    node = rclpy.create_node('node_log_probe')
    log = NodeLog(node.get_logger())

    def fast():
        log.warning('from NodeLog')

    def slow():
        node.get_logger().warning('from rclpy')
    fast()
    slow()
    for _ in range(3):
        log.info('throttled', throttle_s=60.0)
    log.debug('below the level')
    node.destroy_node()
    rclpy.shutdown()
''')


def test_records_match_rclpys_own_logger(tmp_path):
    # An independent reader: rcutils' console output, with the caller's
    # function, file and line in the format. NodeLog's record must name its
    # call site exactly as rclpy's logger names its own.
    script = tmp_path / 'probe.py'
    script.write_text(SCRIPT)
    env = dict(os.environ, RCUTILS_CONSOLE_OUTPUT_FORMAT=(
        '{severity}|{name}|{function_name}|{file_name}|{line_number}|{message}'),
        RCUTILS_COLORIZED_OUTPUT='0')
    out = subprocess.run([sys.executable, str(script)], env=env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    lines = [ln.split('|') for ln in out.stderr.splitlines() if ln.count('|') == 5]
    by_message = {ln[5]: ln for ln in lines}
    fast, slow = by_message['from NodeLog'], by_message['from rclpy']
    assert fast[:2] == ['WARN', 'node_log_probe'] and slow[:2] == ['WARN', 'node_log_probe']
    assert fast[2] == 'fast' and slow[2] == 'slow'
    assert fast[3] == slow[3] == str(script)
    source = SCRIPT.splitlines()
    assert "log.warning('from NodeLog')" in source[int(fast[4]) - 1]
    assert "get_logger().warning('from rclpy')" in source[int(slow[4]) - 1]
    # Throttled: one of three; DEBUG is below the default level.
    assert [ln[5] for ln in lines].count('throttled') == 1
    assert 'below the level' not in out.stderr
