"""The operator's force recorded in a bag (operator replay, SPEC section 5).

Sample ``k`` of a replayed operator is the ``k``-th recorded wrench sample; the
force sensor node (``source: bag``) and ``chisel sim --force-bag`` read the bag
with the same function, so a lock-step replay equals the simulator.
"""

from pathlib import Path

import numpy as np
from geometry_msgs.msg import WrenchStamped

__all__ = ['read_bag_wrenches']


def read_bag_wrenches(bag_path, topic):
    """Return the force/torque of every ``WrenchStamped`` on ``topic`` of a bag.

    Reads the MCAP file(s) of a rosbag2 directory (or one ``.mcap`` file)
    with the ``mcap`` library. Samples are put in header-stamp order (the
    sensor's sample order, whatever order they were received in), one per
    stamp.

    Returns
    -------
    numpy.ndarray, shape (N, 6)

    Raises
    ------
    ValueError
        If the bag cannot be read or holds no message on ``topic``.
    """
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message

    from chisel_common.messages import ns_from_stamp, wrench_values

    path = Path(bag_path)
    files = sorted(path.glob('*.mcap')) if path.is_dir() else [path]
    if not files:
        raise ValueError(f'bag_path {bag_path!r}: no .mcap file found')
    rows = {}
    for file in files:
        try:
            with open(file, 'rb') as stream:
                reader = make_reader(stream, validate_crcs=True)
                for _, _, message in reader.iter_messages(topics=[topic], log_time_order=True):
                    msg = deserialize_message(message.data, WrenchStamped)
                    rows.setdefault(ns_from_stamp(msg.header.stamp), wrench_values(msg))
        except Exception as exc:  # mcap raises several types for a damaged file
            raise ValueError(f'bag_path {str(file)!r}: cannot read ({exc})') from None
    if not rows:
        raise ValueError(f'bag_path {bag_path!r}: no message on {topic}')
    return np.array([rows[t] for t in sorted(rows)])
