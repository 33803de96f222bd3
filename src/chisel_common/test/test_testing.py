"""claim_dds_domain: concurrent test sessions get different DDS domains."""

import subprocess
import sys

_CLAIM = ('import os, sys, time\n'
          'from chisel_common.testing import claim_dds_domain\n'
          'd = claim_dds_domain(100, 102, sys.argv[1])\n'
          'assert claim_dds_domain(100, 102, sys.argv[1]) == d\n'
          "print(d, os.environ['ROS_DOMAIN_ID'], os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'],"
          ' flush=True)\n'
          'sys.stdin.read()\n')


def _claimer(lock_dir):
    return subprocess.Popen([sys.executable, '-c', _CLAIM, str(lock_dir)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_three_sessions_hold_three_domains_and_a_fourth_is_refused(tmp_path):
    holders = [_claimer(tmp_path) for _ in range(3)]
    try:
        lines = [p.stdout.readline().split() for p in holders]
        assert sorted(int(d) for d, _, _ in lines) == [100, 101, 102]
        assert all(d == env and rng == 'LOCALHOST' for d, env, rng in lines)
        fourth = _claimer(tmp_path)
        _, err = fourth.communicate('', timeout=30)
        assert fourth.returncode != 0
        assert 'no free DDS domain in 100-102' in err
    finally:
        for p in holders:
            p.communicate('', timeout=30)
    # Released when the holders exit: a new session finds one again.
    again = _claimer(tmp_path)
    out, _ = again.communicate('', timeout=30)
    assert again.returncode == 0 and 100 <= int(out.split()[0]) <= 102
