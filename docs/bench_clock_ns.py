"""Print what reading a sim-time node's clock costs: ``clock_ns(node)`` against ``now()``.

Run from the workspace root with the workspace sourced, a second or two:

    python docs/bench_clock_ns.py

A node with ``use_sim_time`` (as every lock-step node): ``chisel_common.loop.clock_ns``
reads the clock's handle as ``Clock.now`` does, without the ``Time`` that ``now``
builds; ``get_clock().now().nanoseconds`` is what the nodes called before. Best of
five ``timeit`` repeats of 100 000 calls each (docs/results.md, "Observers last, fewer
clocks, 2026-12-25 morning"). A measurement script, not part of a package.
"""

import timeit

import rclpy
from rclpy.parameter import Parameter

from chisel_common.loop import clock_ns


def main():
    """Time both reads and print them in microseconds a call."""
    rclpy.init()
    node = rclpy.create_node('bench_clock_ns',
                             parameter_overrides=[Parameter('use_sim_time', value=True)])
    try:
        now_ns, clock = clock_ns(node), node.get_clock()
        n = 100_000
        fast = min(timeit.repeat(now_ns, number=n, repeat=5)) / n * 1e6
        slow = min(timeit.repeat(lambda: clock.now().nanoseconds, number=n, repeat=5)) / n * 1e6
        print(f'clock_ns(node)() {fast:.2f} us, get_clock().now().nanoseconds {slow:.2f} us'
              f' a call')
    finally:
        node.destroy_node()
        rclpy.shutdown()


if __name__ == '__main__':
    main()
