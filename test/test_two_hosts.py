"""Two hosts: the graph split over two network namespaces joined by a veth pair.

Real namespaces (root), real processes, real DDS over UDP on the veth; the veth's
byte counters prove the data crossed it (docs/graph.md, "Two hosts").
"""

import contextlib
import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import CONFIG, SCENARIO, WORKSPACE
from test_graph import _simulate

from chisel_bringup.netns import PREFIX, NetnsPair, check_available, list_namespaces, remove_stale
from chisel_common import topics

pytestmark = pytest.mark.skipif(check_available() is not None,
                                reason=f'network namespaces: {check_available()}')

#: Topics published on the device's side (model, controller, drive) and on the operator's.
DEVICE_TOPICS = (topics.REFERENCE, topics.FEEDFORWARD, topics.TISSUE, topics.COMMAND,
                 topics.JOINT_STATES, topics.CLOCK)
OPERATOR_TOPICS = (topics.WRENCH,)


def _payload_bytes(bag_dir, names):
    from chisel_bag.reader import read_messages
    return sum(len(m.data) for m in read_messages(bag_dir, topics=names))


def _proc_facts(pid):
    """``(network namespace, environment)`` of a process, once it runs its own program."""
    # `ip netns exec` enters the namespace and then execs the command (same pid).
    # While the kernel replaces the image, cmdline and environ read empty until
    # the new program's arguments are set up (a CI run read an empty environ
    # once), so wait for both.
    deadline = time.monotonic() + 30.0
    while True:
        argv = Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')
        environ = Path(f'/proc/{pid}/environ').read_bytes()
        if argv[0] not in (b'', b'ip') and environ:
            break
        assert time.monotonic() < deadline, f'{pid} still in ip netns exec'
        time.sleep(0.01)
    env = dict(item.split('=', 1) for item in environ.decode().split('\0') if '=' in item)
    return os.readlink(f'/proc/{pid}/ns/net'), env


def _mine(pid):
    return [n for n in list_namespaces() if n.startswith(f'{PREFIX}{pid}-')]


def test_lockstep_across_two_hosts_equals_simulator_and_crosses_the_veth(tmp_path):
    from chisel_bringup.graph import run_graph
    from chisel_analysis.run_data import read_run
    facts = {}

    def inspect(procs):
        for name, proc in procs.items():
            facts[name] = _proc_facts(proc.pid)

    with NetnsPair() as pair:
        result = run_graph(CONFIG, SCENARIO, 'two_dof', 'lockstep', tmp_path / 'run',
                           timeout_s=150.0, netns=pair, on_started=inspect)
        ns = {side: f'net:[{Path(f"/run/netns/{pair.names[side]}").stat().st_ino}]'
              for side in pair.SIDES}
        peers = dict(pair.addresses)
    assert all(code == 0 for code in result.exit_codes.values()), result.exit_codes
    # One container per side, in its namespace, DDS over UDP to the other side.
    assert set(facts) == {'operator', 'device'}
    for name, side, peer in (('operator', 'a', 'b'), ('device', 'b', 'a')):
        netns, env = facts[name]
        assert netns == ns[side] != os.readlink('/proc/self/ns/net')
        assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
        assert env['ROS_STATIC_PEERS'] == peers[peer]
        assert env['FASTDDS_BUILTIN_TRANSPORTS'] == 'UDPv4'

    sim, _ = _simulate('two_dof')
    run = read_run(result.bag_dir)
    assert run.num_samples == sim.num_samples
    np.testing.assert_array_equal(run.t_ns, sim.t_ns)
    for name, expected in sim.arrays().items():
        err = np.max(np.abs(run.arrays()[name].astype(float) - expected.astype(float)))
        assert err <= 1e-12, f'{name}: max error {err}'
    assert run.split[-1]

    # Every message the recorder (operator side) holds from the device's side
    # came over the veth, and every wrench went the other way to the model: the
    # veth carried at least their serialized bytes. Over shared memory it would
    # carry discovery only (~0.15 MB for such a run, measured).
    device_payload = _payload_bytes(result.bag_dir, DEVICE_TOPICS)
    operator_payload = _payload_bytes(result.bag_dir, OPERATOR_TOPICS)
    sent_by_device = result.link['b'].tx_bytes
    sent_by_operator = result.link['a'].tx_bytes
    print(f'\nveth: device -> operator {sent_by_device} bytes (recorded payload from the'
          f' device {device_payload}), operator -> device {sent_by_operator} bytes (wrench'
          f' payload {operator_payload}); stepping {result.run_time_s:.2f} s')
    assert device_payload > 5_000_000 and operator_payload > 500_000
    assert sent_by_device >= device_payload
    assert sent_by_operator >= operator_payload
    # What one end sent, the other received (give or take a late IPv6/ARP packet
    # between the two readings).
    assert abs(result.link['a'].rx_bytes - sent_by_device) < 2000


def test_single_host_stays_on_this_host_by_default(tmp_path):
    from chisel_bringup.graph import run_graph
    facts = {}

    def inspect(procs):
        facts.update({name: _proc_facts(p.pid) for name, p in procs.items()})

    result = run_graph(CONFIG, SCENARIO, 'two_dof', 'lockstep', tmp_path / 'run',
                       duration_s=0.5, timeout_s=90.0, on_started=inspect)
    assert all(code == 0 for code in result.exit_codes.values()), result.exit_codes
    assert result.link == {}
    netns, env = facts['container']
    assert netns == os.readlink('/proc/self/ns/net')
    # The test session's settings (conftest), passed through unchanged.
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert 'ROS_STATIC_PEERS' not in env and 'FASTDDS_BUILTIN_TRANSPORTS' not in env


def _chisel(*args, **kwargs):
    return subprocess.Popen([sys.executable, '-m', 'chisel_cli.cli', *args], cwd=WORKSPACE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


def test_graph_netns_in_realtime_reports_the_link_and_cleans_up(tmp_path):
    proc = _chisel('graph', '--netns', '--mode', 'realtime', '--duration', '2.0', '--out',
                   str(tmp_path / 'g'))
    out, err = proc.communicate(timeout=180)
    assert proc.returncode == 0, err
    line = next(line for line in out.splitlines() if line.startswith('two hosts:'))
    to_device, to_operator = (int(n) for n in re.findall(r'(\d+) bytes', line))
    # ~2000 wrench samples one way; ~2000 x 5 recorded messages the other (each > 100 bytes).
    assert to_device > 1500 * 100 and to_operator > 1500 * 5 * 100, line
    assert 'timing (realtime)' in out
    assert _mine(proc.pid) == []


def _processes_of(out_dir, but=()):
    """Pids of the processes with ``out_dir`` in their arguments (the run's nodes), but ``but``."""
    pids = []
    for cmdline in Path('/proc').glob('[0-9]*/cmdline'):
        try:
            args = cmdline.read_bytes().decode(errors='replace')
        except OSError:
            continue
        pid = int(cmdline.parent.name)
        if str(out_dir) in args and pid not in but and pid != os.getpid():
            pids.append(pid)
    return pids


@contextlib.contextmanager
def _left_clean(proc, out_dir):
    """Whatever happens in the block: ``proc`` ends, and its nodes and namespaces go.

    A failed assertion must not leave a realtime graph running in a namespace
    nobody can name: SIGTERM (``chisel`` cleans up), then SIGKILL, then what
    still runs with ``out_dir`` in its arguments is killed and the namespaces
    of the dead process removed.
    """
    try:
        yield
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.communicate(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.communicate()
        for pid in _processes_of(out_dir, but=(proc.pid,)):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        remove_stale()


def _exits(proc, timeout_s, out_dir):
    """Return ``proc``'s ``(stdout, stderr)`` once it ended; fail with its stacks if it does not.

    A ``chisel graph`` that has not ended ``timeout_s`` after its signal is
    asked for every thread's stack (``kill -USR1``, chisel_cli.cli) and then
    killed; the failure shows the stacks and the tail of each of the run's logs.
    """
    try:
        return proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGUSR1)
        time.sleep(1.0)
        proc.kill()
        _, err = proc.communicate()
        logs = {log.name: log.read_text().splitlines()[-5:]
                for log in sorted((Path(out_dir) / 'logs').glob('*.log'))}
        pytest.fail(f'chisel did not exit {timeout_s:g} s after the signal; its stacks:\n{err}'
                    f'\nlogs: {logs}')


def _wait_for_log(path, marker, proc, timeout_s=90.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None and not (
            path.is_file() and marker in path.read_text()):
        time.sleep(0.1)
    assert proc.poll() is None and marker in path.read_text(), proc.poll()


def test_graph_netns_interrupted_removes_namespaces_and_processes(tmp_path):
    # A realtime run far longer than the test, so the Ctrl-C lands mid-run.
    out_dir = tmp_path / 'g'
    proc = _chisel('graph', '--netns', '--mode', 'realtime', '--duration', '120',
                   '--out', str(out_dir))
    with _left_clean(proc, out_dir):
        deadline = time.monotonic() + 90
        while len(_mine(proc.pid)) < 2 and time.monotonic() < deadline:
            time.sleep(0.1)
        assert len(_mine(proc.pid)) == 2
        _wait_for_log(out_dir / 'logs' / 'operator.log', 'sampling started', proc)
        proc.send_signal(signal.SIGINT)  # Ctrl-C mid-run
        _exits(proc, 60, out_dir)
    assert proc.returncode == 130
    assert _mine(proc.pid) == []
    assert _processes_of(out_dir) == []


@pytest.mark.parametrize('signals', [(signal.SIGINT,), (signal.SIGTERM,),
                                     (signal.SIGINT, signal.SIGINT)],
                         ids=['SIGINT', 'SIGTERM', 'SIGINT-twice'])
def test_graph_netns_lockstep_interrupted_leaves_no_process_or_namespace(tmp_path, signals):
    # 120 000 steps: minutes of lock-step, interrupted once the clock runs. An
    # impatient second Ctrl-C lands while the first one's clean-up stops the nodes.
    out_dir = tmp_path / 'g'
    proc = _chisel('graph', '--netns', '--mode', 'lockstep', '--duration', '120',
                   '--out', str(out_dir))
    with _left_clean(proc, out_dir):
        _wait_for_log(out_dir / 'logs' / 'device.log', 'starting the clock', proc)
        nodes = _processes_of(out_dir, but=(proc.pid,))
        assert len(nodes) == 2, nodes  # one container a side
        assert len(_mine(proc.pid)) == 2
        for signum in signals:
            proc.send_signal(signum)
            time.sleep(0.2)
        _, err = _exits(proc, 60, out_dir)
    assert proc.returncode == 128 + signals[0], err
    assert [n for n in list_namespaces() if n.startswith(PREFIX)
            and n.split('-')[1] == str(proc.pid)] == []
    assert _processes_of(out_dir) == []
    assert not [pid for pid in nodes if Path(f'/proc/{pid}').exists()]


def test_netns_without_root_is_a_one_line_error(tmp_path):
    # Root without the capabilities namespaces need (dropped from the bounding set).
    result = subprocess.run(['setpriv', '--bounding-set', '-sys_admin,-net_admin',
                             sys.executable, '-m', 'chisel_cli.cli', 'graph', '--netns',
                             '--out', str(tmp_path / 'g')], cwd=WORKSPACE,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip() == (
        'chisel graph: error: --netns: network namespaces need root (CAP_SYS_ADMIN and'
        ' CAP_NET_ADMIN); run as root, or see docs/graph.md, "Two hosts"')
    result = subprocess.run([sys.executable, '-m', 'chisel_cli.cli', 'bench', '--netns',
                             '--out', str(tmp_path / 'b')], cwd=WORKSPACE,
                            capture_output=True, text=True, timeout=60,
                            env=dict(os.environ, PATH='/nonexistent'))
    assert result.returncode == 2
    assert result.stderr.strip() == \
        "chisel bench: error: --netns: 'ip' (iproute2) is not installed"


def test_bench_netns_measures_realtime_and_floor_over_the_veth(tmp_path):
    proc = _chisel('bench', '--netns', '--config', str(CONFIG), '--scenario', str(SCENARIO),
                   '--duration', '2.0', '--repeat', '1', '--json', '--out', str(tmp_path / 'b'))
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    figures = json.loads(out)
    assert figures['settings']['netns'] is True
    rt, floor, lk = figures['realtime'], figures['floor'], figures['lockstep']
    assert set(floor) == set(rt) - {'outcome', 'control_period_s'}
    assert rt['sensor_samples'] >= 1500 and floor['sensor_samples'] >= 1500
    for run in (rt, floor):
        assert run['latency_p50_ms'] <= run['latency_p99_ms'] <= run['latency_max_ms']
        # The wrench to the model: >= 1500 samples of > 100 bytes.
        assert run['link']['a']['tx_bytes'] > 1500 * 100
    # Back to the recorder (the floor has none): five messages a cycle.
    assert rt['link']['b']['tx_bytes'] > 1500 * 5 * 100
    assert set(rt['cpu_s_per_process']) == {'operator', 'device'}
    assert lk['steps'] == 2000 and lk['link']['b']['tx_bytes'] > 2000 * 5 * 100
    assert _mine(proc.pid) == []
