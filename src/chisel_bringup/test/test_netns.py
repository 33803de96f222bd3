"""Two network namespaces joined by a veth pair: real namespaces, real packets (root)."""

import os
from pathlib import Path
import signal
import subprocess
import sys

import pytest

from chisel_bringup.netns import (NetnsError, NetnsPair, PREFIX, check_available,
                                  list_namespaces, remove_stale)

pytestmark = pytest.mark.skipif(check_available() is not None,
                                reason=f'network namespaces: {check_available()}')

# A UDP echo over the link: the receiver binds in one namespace, the sender in
# the other sends N datagrams of SIZE bytes and waits for each echo.
_ECHO = '''
import socket, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind((sys.argv[1], 47811))
print('ready', flush=True)
while True:
    data, addr = s.recvfrom(65536)
    s.sendto(data, addr)
'''
_SEND = '''
import socket, sys, time
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.settimeout(5.0)
n, size = int(sys.argv[2]), int(sys.argv[3])
rtts = []
for _ in range(n):
    t = time.monotonic()
    s.sendto(b'x' * size, (sys.argv[1], 47811))
    s.recvfrom(65536)
    rtts.append(time.monotonic() - t)
print(min(rtts))
'''


def _echo(pair, n=50, size=1000):
    """Send ``n`` datagrams a -> b and back; return the smallest round trip [s]."""
    server = subprocess.Popen(pair.command('b', [sys.executable, '-c', _ECHO,
                                                 pair.addresses['b']]),
                              stdout=subprocess.PIPE, text=True)
    try:
        assert server.stdout.readline().strip() == 'ready'
        out = subprocess.run(pair.command('a', [sys.executable, '-c', _SEND,
                                                pair.addresses['b'], str(n), str(size)]),
                             capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, out.stderr
        return float(out.stdout)
    finally:
        server.kill()
        server.wait()


def _mine():
    return [n for n in list_namespaces() if n.startswith(f'{PREFIX}{os.getpid()}-')]


def test_pair_carries_packets_over_its_veth_and_counts_them():
    with NetnsPair() as pair:
        names = set(pair.names.values())
        assert names <= set(list_namespaces())
        before = {side: pair.counters(side) for side in pair.SIDES}
        _echo(pair, n=50, size=1000)
        sent = pair.counters('a') - before['a']
        received = pair.counters('b') - before['b']
    # 50 datagrams of 1000 bytes payload each way (plus UDP/IP/Ethernet
    # headers, and maybe an ARP exchange or an IPv6 router solicitation).
    assert 50 * 1000 <= sent.tx_bytes <= 50 * 1100 + 2000
    # Each end's counters mirror the other's (within a stray IPv6/ARP packet sent
    # between the readings).
    assert abs(sent.tx_bytes - received.rx_bytes) < 500
    assert abs(sent.rx_bytes - received.tx_bytes) < 500
    assert sent.tx_packets >= 50 and sent.rx_packets >= 50
    assert not names & set(list_namespaces())


def test_namespaces_are_isolated_from_this_one():
    with NetnsPair() as pair:
        ours = os.readlink('/proc/self/ns/net')
        theirs = {side: Path(f'/run/netns/{pair.names[side]}').stat().st_ino
                  for side in pair.SIDES}
        assert len(set(theirs.values())) == 2
        assert ours != f'net:[{theirs["a"]}]' and ours != f'net:[{theirs["b"]}]'
        # Only lo and the veth end in each; lo is up.
        links = subprocess.run(pair.command('a', ['ip', '-o', 'link']), capture_output=True,
                               text=True, check=True).stdout
        names = sorted(line.split(':')[1].strip().split('@')[0] for line in links.splitlines())
        assert names == sorted(['lo', pair.links['a']])
        lo = subprocess.run(pair.command('a', ['ip', '-o', 'addr', 'show', 'dev', 'lo']),
                            capture_output=True, text=True, check=True).stdout
        assert '127.0.0.1' in lo


def test_pairs_in_parallel_do_not_collide_and_all_are_removed():
    with NetnsPair() as first, NetnsPair() as second:
        assert set(first.names.values()).isdisjoint(second.names.values())
        assert len(_mine()) == 4
        _echo(second, n=5)
    assert _mine() == []


def test_error_inside_the_block_still_removes_everything():
    with pytest.raises(RuntimeError, match='boom'):
        with NetnsPair() as pair:
            names = set(pair.names.values())
            raise RuntimeError('boom')
    assert not names & set(list_namespaces())


def test_failed_creation_leaves_nothing_behind():
    pair = NetnsPair()
    pair.links['b'] = 'x' * 20  # longer than IFNAMSIZ: 'ip link add' fails half-way
    with pytest.raises(NetnsError, match='ip link add'):
        pair.create()
    assert not set(pair.names.values()) & set(list_namespaces())


def _holder(clean_up):
    """Start a process holding a pair (``with``: cleans up, else not); return it and the names."""
    hold = ('with NetnsPair() as p:\n    print(*p.names.values(), flush=True)\n'
            '    time.sleep(60)\n' if clean_up else
            'p = NetnsPair().create()\nprint(*p.names.values(), flush=True)\ntime.sleep(60)\n')
    proc = subprocess.Popen([sys.executable, '-c', 'from chisel_bringup.netns import NetnsPair'
                             '\nimport time\n' + hold], stdout=subprocess.PIPE, text=True)
    names = proc.stdout.readline().split()
    assert len(names) == 2 and set(names) <= set(list_namespaces())
    return proc, names


def test_sigterm_removes_the_namespaces():
    proc, names = _holder(clean_up=True)
    try:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(30) == 128 + signal.SIGTERM
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert not set(names) & set(list_namespaces())


def test_namespaces_of_a_killed_process_are_removed_by_the_next():
    proc, names = _holder(clean_up=False)
    proc.kill()  # SIGKILL: no clean-up ran
    proc.wait()
    assert set(names) <= set(list_namespaces())
    assert set(names) <= set(remove_stale())
    assert not set(names) & set(list_namespaces())


def test_netem_delay_adds_to_the_round_trip():
    with NetnsPair() as pair:
        plain = _echo(pair, n=20, size=100)
    delayed_pair = NetnsPair(delay_ms=5.0)
    try:
        with delayed_pair as pair:
            delayed = _echo(pair, n=20, size=100)
    except NetnsError as exc:
        # Some kernels (this VM's) have no sch_netem: a one-line error, nothing left.
        assert 'netem' in str(exc) and '\n' not in str(exc)
        assert not set(delayed_pair.names.values()) & set(list_namespaces())
        pytest.skip(str(exc))
    # 5 ms on each end's egress: a round trip takes at least 10 ms more.
    assert delayed >= 0.010 > plain + 0.002, (plain, delayed)


def test_bad_arguments_name_themselves():
    with pytest.raises(ValueError, match='subnet'):
        NetnsPair(subnet='10.0.0.0/32')
    with pytest.raises(ValueError, match='delay_ms'):
        NetnsPair(delay_ms=-1.0)


def test_without_the_capabilities_the_reason_is_one_line():
    # Root without CAP_SYS_ADMIN and CAP_NET_ADMIN (dropped from the bounding
    # set, so the exec'd child does not get them).
    code = 'from chisel_bringup.netns import check_available; print(check_available())'
    out = subprocess.run(['setpriv', '--bounding-set', '-sys_admin,-net_admin', sys.executable,
                          '-c', code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == ('network namespaces need root (CAP_SYS_ADMIN and'
                                  ' CAP_NET_ADMIN); run as root, or see docs/graph.md,'
                                  ' "Two hosts"')
    env = dict(os.environ, PATH='/nonexistent')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         env=env, timeout=60)
    assert out.stdout.strip() == "'ip' (iproute2) is not installed"
