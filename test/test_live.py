"""The live view (docs/design.md, "Live view"), through Foxglove's own client library.

``test/live_client/client.mjs`` (``@foxglove/ws-protocol``, pinned in its
package-lock.json; installed here with ``npm ci`` if ``make test`` has not)
subscribes to every channel the bridge advertises and prints what it receives.
The CDR bytes are decoded by rosbags from the advertised schema text, and
compared with what the graph's own recorder wrote in the same run (read with
rosbags as well). A second client sends bytes that are no protocol message:
it is disconnected with a log line, and the run goes on; a client that reads
nothing fills its outbox and loses messages, and the loop loses no cycle.
``chisel bench --live`` runs on the CLI's shortest bench.
"""

import base64
import json
import os
from pathlib import Path
import re
import shutil
import socket
import subprocess
import sys
import threading
import time

import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_types_from_msg, get_typestore, Stores

from chisel_analysis.timing import loop_timing
from chisel_bringup.graph import run_graph
from chisel_bringup.live import LIVE_TOPICS, port_in_use, with_bridge
from chisel_common import topics

WORKSPACE = Path(__file__).resolve().parents[1]
CLIENT_DIR = WORKSPACE / 'test' / 'live_client'
CONFIG = WORKSPACE / 'config' / 'chisel.yaml'
SCENARIO = WORKSPACE / 'config' / 'scenarios' / 'default.yaml'
SIGNALS = topics.GRAPH_TOPICS


@pytest.fixture(scope='module')
def node_client():
    """``[node, client.mjs]``, with the pinned packages installed (``npm ci``) if missing.

    Skipped only where there is no node (``make test`` says so too); with node,
    a missing npm or a failed install is a failure, not a skip.
    """
    node = shutil.which('node')
    if node is None:
        pytest.skip('no node on PATH: the Foxglove client library needs it')
    lock = json.loads((CLIENT_DIR / 'package-lock.json').read_text())['packages']
    installed = CLIENT_DIR / 'node_modules' / '@foxglove' / 'ws-protocol' / 'package.json'

    def pinned():
        return installed.is_file() and json.loads(installed.read_text())['version'] == lock[
            'node_modules/@foxglove/ws-protocol']['version']
    if not pinned():
        npm = shutil.which('npm')
        assert npm is not None, 'node without npm: cannot install test/live_client'
        proc = subprocess.run([npm, 'ci', '--prefix', str(CLIENT_DIR), '--no-audit',
                               '--no-fund'], capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
    assert pinned(), 'test/live_client: @foxglove/ws-protocol is not the pinned version'
    return [node, str(CLIENT_DIR / 'client.mjs')]


def free_port():
    """Return a TCP port nothing listens on now."""
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


def split_definition(text):
    """``{type: .msg text}`` of a ros2msg schema (the root first, then its ``MSG:`` sections)."""
    sections = text.split('\n' + '=' * 80 + '\n')
    out = {None: sections[0]}
    for section in sections[1:]:
        header, _, body = section.partition('\n')
        assert header.startswith('MSG: ')
        out[header[len('MSG: '):]] = body
    return out


def typestore_of(channels):
    """A rosbags typestore of the advertised schemas only (nothing built in)."""
    store = get_typestore(Stores.EMPTY)
    for ch in channels.values():
        types = {}
        for name, text in split_definition(ch['schema']).items():
            name = name or ch['schemaName']
            if '/msg/' not in name:
                name = name.replace('/', '/msg/', 1)
            types.update(get_types_from_msg(text, name))
        store.register(types)
    return store


def bag_messages(bag_dir):
    """``{topic: [raw bytes]}`` of a bag, read with rosbags."""
    out = {}
    with Reader(bag_dir) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(bytes(raw))
    return out


def read_lines(proc, sink):
    for line in proc.stdout:
        sink.append(json.loads(line))


def test_live_view_of_a_realtime_run(node_client, tmp_path):
    port = free_port()
    url = f'ws://127.0.0.1:{port}'
    # The viewer stays 4 s from its first wrench sample (the run samples for 6 s).
    viewer = subprocess.Popen(node_client + [url, '4', topics.WRENCH], stdout=subprocess.PIPE,
                              text=True)
    events = []
    reader = threading.Thread(target=read_lines, args=(viewer, events), daemon=True)
    reader.start()
    garbage = []

    def on_started(procs):
        # The bad client connects once the viewer streams: it must not stop it.
        def run():
            deadline = time.monotonic() + 30.0
            while time.monotonic() < deadline and sum(
                    e['event'] == 'message' for e in list(events)) < 500:
                time.sleep(0.05)
            proc = subprocess.run(node_client + [url, '3', 'garbage'], capture_output=True,
                                  text=True, timeout=60)
            garbage.extend(json.loads(line) for line in proc.stdout.splitlines())
        thread = threading.Thread(target=run, daemon=True)
        thread.start()
        garbage.append(thread)

    try:
        result = run_graph(CONFIG, SCENARIO, 'two_dof', 'realtime', tmp_path / 'run',
                           duration_s=6.0, live_port=port, on_started=on_started)
        viewer.wait(30)
        reader.join(5)
        garbage[0].join(30)
    finally:
        viewer.kill()
    assert all(code == 0 for code in result.exit_codes.values()), result.exit_codes
    log = Path(result.logs['container']).read_text()

    # Every topic advertised once, with its ros2msg schema and the cdr encoding.
    channels = {e['topic']: e for e in events if e['event'] == 'advertise'}
    assert sorted(channels) == sorted(LIVE_TOPICS)
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    store = typestore_of(channels)
    for topic, ch in channels.items():
        assert (ch['encoding'], ch['schemaEncoding']) == ('cdr', 'ros2msg')
        assert ch['schemaName'] == topics.TOPIC_TYPES[topic]
        # The schema text describes the type as ROS 2 Jazzy defines it.
        assert store.fielddefs[ch['schemaName']] == jazzy.fielddefs[ch['schemaName']]

    # Messages at the rate published, each decodable, each the recorder's bytes.
    messages = {}
    for e in events:
        if e['event'] == 'message':
            messages.setdefault(e['topic'], []).append(e)
    recorded = bag_messages(result.bag_dir)
    for topic in SIGNALS:
        got = messages.get(topic, [])
        assert len(got) > 500, (topic, len(got))
        times = [int(e['receive_ns']) for e in got]
        rate_hz = (len(got) - 1) / ((times[-1] - times[0]) * 1e-9)
        assert 500.0 < rate_hz < 1500.0, (topic, rate_hz)
        data = [base64.b64decode(e['data']) for e in got]
        bag = set(recorded[topic])
        missing = [d for d in data if d not in bag]
        assert len(missing) <= 2, (topic, len(missing))  # the run's last ones may not be
        for raw in data[:: max(1, len(data) // 50)]:
            store.deserialize_cdr(raw, topics.TOPIC_TYPES[topic])
    wrenches = [store.deserialize_cdr(base64.b64decode(e['data']), topics.TOPIC_TYPES[
        topics.WRENCH]) for e in messages[topics.WRENCH]]
    assert all(w.header.frame_id == topics.SENSOR_FRAME for w in wrenches)
    assert max(abs(w.wrench.force.y) for w in wrenches) > 1.0  # the operator pushes
    stamps = [w.header.stamp.sec * 10**9 + w.header.stamp.nanosec for w in wrenches]
    assert stamps == sorted(stamps)
    diagnostics = [store.deserialize_cdr(base64.b64decode(e['data']),
                                         topics.TOPIC_TYPES[topics.DIAGNOSTICS])
                   for e in messages[topics.DIAGNOSTICS]]
    names = {s.name for d in diagnostics for s in d.status}
    assert any('foxglove_bridge' in n for n in names), names

    # The bad client is disconnected (before its own 3 s are up), with a log line...
    assert [e['event'] for e in garbage[1:]][:2] == ['open', 'close'], garbage
    assert 'disconnected client 127.0.0.1:' in log and 'no Foxglove WebSocket message' in log
    # ... and the loop went on: the viewer kept receiving, the bag holds every cycle.
    assert len(recorded[topics.WRENCH]) >= result.num_samples
    last = max(int(e['receive_ns']) for e in messages[topics.WRENCH])
    first = min(int(e['receive_ns']) for e in messages[topics.WRENCH])
    assert last - first > 3.0e9


def test_port_in_use_is_one_line_and_code_2(node_client, tmp_path):
    from chisel_bringup.graph import executable
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert 'in use' in port_in_use(port)
        cli = subprocess.run(['chisel', 'graph', '--live', '--live-port', str(port),
                              '--out', str(tmp_path / 'cli')], capture_output=True,
                             text=True, timeout=60)
        assert cli.returncode == 2
        assert cli.stderr.strip().count('\n') == 0 and 'in use' in cli.stderr, cli.stderr
        bridge = subprocess.run([executable('chisel_bringup', 'foxglove_bridge'),
                                 '--ros-args', '-p', f'port:={port}'], capture_output=True,
                                text=True, timeout=60)
        assert bridge.returncode == 2
        assert bridge.stderr.strip().splitlines() == [
            f'foxglove_bridge: live view: ws://127.0.0.1:{port}: Failed to bind port:'
            ' Address already in use (os error 98)'], bridge.stderr
    assert port_in_use(port) is None


def test_with_bridge_beside_the_recorder():
    assert with_bridge([('container', ('recorder', 'drive_sim'))], 'container') == [
        ('container', ('recorder', 'drive_sim', 'foxglove_bridge'))]
    assert with_bridge([('operator', ('recorder',)), ('device', ('drive_sim',))],
                       'container') == [('operator', ('recorder', 'foxglove_bridge')),
                                        ('device', ('drive_sim',))]
    assert with_bridge([('recorder', ('recorder',))], 'processes')[0] == (
        'foxglove_bridge', ('foxglove_bridge',))


def _bench(*args, timeout=600):
    return subprocess.run([sys.executable, '-m', 'chisel_cli.cli', 'bench', *args],
                          cwd=WORKSPACE, capture_output=True, text=True, timeout=timeout)


def test_bench_live_reports_the_cpu_the_bridge_adds(tmp_path):
    # The shortest bench the CLI test uses (2 s); the figures are the user's to measure.
    result = _bench('--live', '--config', str(CONFIG), '--scenario', str(SCENARIO),
                    '--duration', '2.0', '--repeat', '1', '--json', '--out', str(tmp_path / 'b'))
    assert result.returncode == 0, result.stderr
    figures = json.loads(result.stdout)
    rt, live = figures['realtime'], figures['live']
    assert figures['settings']['live'] is True
    client = live['client']
    # The one client was subscribed to every topic the bridge advertises ...
    assert client['channels'] == sorted(LIVE_TOPICS) and client['subscribed_all']
    assert client['cpu_s'] > 0
    # ... and got the signals at the rate published: one a control period (1 ms).
    for topic in SIGNALS:
        got = client['topics'][topic]
        assert got['messages'] > 1000, (topic, got)
        assert 500.0 < got['rate_hz'] < 1500.0, (topic, got)
    assert 50.0 < client['received_percent'] <= 100.0
    # The bridge's cost: the graph's CPU with it minus without (both runs' own figures).
    assert live['bridge_cpu_cores_added'] == pytest.approx(live['cpu_cores'] - rt['cpu_cores'])
    assert live['cpu_cores'] == pytest.approx(
        sum(live['cpu_s_per_process'].values()) / live['wall_s'])
    # The loop went on with the client: every sample's cycle is in the bag.
    assert live['lost_samples'] == 0 and live['sensor_samples'] >= 1500
    bag = tmp_path / 'b' / 'run1' / 'live'
    assert len(bag_messages(next(bag.rglob('metadata.yaml')).parent)[topics.WRENCH]) >= \
        live['sensor_samples']


def test_bench_live_refuses_two_hosts(tmp_path):
    result = _bench('--live', '--netns', '--out', str(tmp_path / 'b'))
    assert result.returncode == 2
    assert result.stderr.strip() == ('chisel bench: error: --live: not with --netns (the bench'
                                     ' client runs on this host)'), result.stderr


def _frame(sock):
    """Read one WebSocket frame from the server (unmasked); return ``(opcode, payload)``."""
    def exactly(n):
        data = b''
        while len(data) < n:
            chunk = sock.recv(n - len(data))
            assert chunk, 'server closed'
            data += chunk
        return data
    first, second = exactly(2)
    length = second & 0x7f
    if length == 126:
        length = int.from_bytes(exactly(2), 'big')
    elif length == 127:
        length = int.from_bytes(exactly(8), 'big')
    return first & 0x0f, exactly(length)


def _send_text(sock, text):
    """Send one masked text frame (RFC 6455: a client masks what it sends)."""
    payload, mask = text.encode(), os.urandom(4)
    header = bytes([0x81]) + (bytes([0x80 | len(payload)]) if len(payload) < 126 else
                              bytes([0x80 | 126]) + len(payload).to_bytes(2, 'big'))
    sock.sendall(header + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))


#: The bridge's line when it gives up on a client's outbox.
FULL = re.compile(r'outbox for client 127\.0\.0\.1:\d+ full')


def slow_client(port, leave, out):
    """Subscribe to every channel, then never read until ``leave()``: a client that cannot keep up.

    A plain socket with a small receive buffer (RFC 6455 by hand, so nothing
    reads on its behalf); ``out`` gets the subscribed topics. It leaves when
    told, not after a fixed time: a fixed 5 s closed it before its outbox
    filled when a loaded machine started the graph slowly.
    """
    deadline = time.monotonic() + 60.0
    while True:
        try:
            sock = socket.socket()
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            sock.connect(('127.0.0.1', port))
            break
        except OSError:
            sock.close()
            assert time.monotonic() < deadline, 'no server'
            time.sleep(0.1)
    with sock:
        key = base64.b64encode(os.urandom(16)).decode()
        sock.sendall((f'GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n'
                      f'Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n'
                      'Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: foxglove.sdk.v1'
                      '\r\n\r\n').encode())
        response = b''
        while b'\r\n\r\n' not in response:
            response += sock.recv(1)
        assert response.startswith(b'HTTP/1.1 101'), response
        channels = []
        while len(channels) < len(LIVE_TOPICS):
            opcode, payload = _frame(sock)
            if opcode == 1 and json.loads(payload).get('op') == 'advertise':
                new = json.loads(payload)['channels']
                _send_text(sock, json.dumps({'op': 'subscribe', 'subscriptions': [
                    {'id': len(channels) + i, 'channelId': ch['id']}
                    for i, ch in enumerate(new, 1)]}))
                channels += new
        out['topics'] = sorted(ch['topic'] for ch in channels)
        deadline = time.monotonic() + 60.0
        while not leave() and time.monotonic() < deadline:
            time.sleep(0.05)  # reads nothing: the server's sends pile up


def test_a_client_that_does_not_read_does_not_hold_the_loop(tmp_path):
    port = free_port()
    seen, done = {}, threading.Event()
    log = tmp_path / 'run' / 'logs' / 'container.log'

    def leave():
        # Once the server has given up on it, or the run is over: what the
        # server then sends to the closed socket fails (one line, below).
        return done.is_set() or log.is_file() and FULL.search(log.read_text()) is not None

    thread = threading.Thread(target=slow_client, args=(port, leave, seen), daemon=True)
    thread.start()
    try:
        result = run_graph(CONFIG, SCENARIO, 'two_dof', 'realtime', tmp_path / 'run',
                           duration_s=4.0, live_port=port)
    finally:
        done.set()
    thread.join(30)
    assert all(code == 0 for code in result.exit_codes.values()), result.exit_codes
    assert seen['topics'] == sorted(LIVE_TOPICS)
    assert Path(result.logs['container']) == log
    log = log.read_text()
    # The server gave up on the client's outbox (its oldest messages are dropped) ...
    assert FULL.search(log), log[-2000:]
    # Its backlog failing once it has gone is one line, not one a message.
    assert log.count('Error sending message to client') <= 1, log[-2000:]
    # ... and the loop went on: every cycle in the bag, none lost.
    timing = loop_timing(result.bag_dir)
    assert timing.lost_samples == 0
    assert len(bag_messages(result.bag_dir)[topics.WRENCH]) >= result.num_samples
