"""``chisel soak`` for 30 s: memory, rate and the bag over a long(ish) realtime run.

The real command (realtime graph in the container with the recorder, watched
from /proc and /diagnostics), its JSON figures checked with margins a loaded,
twice slower two-core machine passes: RSS growth per process after the first
interval below the 10 MB goal, every interval's rate within 10 % of 1 kHz,
and the bag read back by rosbags with the counts the command reported and the
run implies (every sensor sample of the run, no gap). Latency figures are
printed, not asserted (they are the machine's; docs/results.md, "Soak").
"""

import json
import subprocess

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from conftest import WORKSPACE

from chisel_common import topics

STORE = get_typestore(Stores.ROS2_JAZZY)
MINUTES = 0.5
INTERVAL_S = 5.0
#: Diagnostics: five nodes (recorder included) at 5 Hz.
DIAGNOSTICS_HZ = 25.0


def test_soak_30_s(tmp_path):
    from pathlib import Path

    from chisel_bringup.soak import TAIL_S, format_soak
    out = tmp_path / 'soak'
    proc = subprocess.run(['chisel', 'soak', '--minutes', f'{MINUTES:g}', '--interval',
                           f'{INTERVAL_S:g}', '--json', '--out', str(out)], cwd=WORKSPACE,
                          capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    print('\n' + format_soak(doc))
    intervals, summary = doc['intervals'], doc['summary']
    assert len(intervals) == 1 + round(MINUTES * 60 / INTERVAL_S)
    assert list(summary['rss_growth_mb']) == ['container']
    for name, growth in summary['rss_growth_mb'].items():
        assert growth < 10.0, (name, growth)
    for rec in intervals[1:]:
        for key in ('wrench_rate_hz', 'joint_states_rate_hz', 'sensor_rate_hz',
                    'drive_rate_hz'):
            assert 900.0 <= rec[key] <= 1100.0, (key, rec)
        assert rec['p99_ms'] is not None and rec['bag_mb'] > 0
    # The bag grows with the run.
    sizes = [rec['bag_mb'] for rec in intervals]
    assert all(b > a for a, b in zip(sizes, sizes[1:])), sizes
    # Read back by rosbags: the counts the command reported, every sample of the run.
    counts, stamps = {}, []
    with AnyReader([Path(doc['bag']['path'])], default_typestore=STORE) as reader:
        for conn, _, raw in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == topics.WRENCH:
                msg = reader.deserialize(raw, conn.msgtype)
                stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
    assert counts == doc['bag']['message_counts']
    n = doc['bag']['samples']
    assert n == round((MINUTES * 60 + TAIL_S) * 1000)
    # The recorder stops after n samples and a 0.1 s linger.
    assert n <= counts[topics.WRENCH] <= n + 1000, counts
    assert np.all(np.diff(stamps) == 1_000_000), np.unique(np.diff(stamps))
    for topic in topics.GRAPH_TOPICS:
        assert counts[topic] >= 0.95 * counts[topics.WRENCH], counts
    assert counts[topics.DIAGNOSTICS] >= 0.8 * DIAGNOSTICS_HZ * n / 1000, counts
