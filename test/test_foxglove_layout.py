"""The live view's Foxglove layout (README, "Watching a run live") against a running bridge.

The layout installed in ``share/chisel_bringup/foxglove/`` is loaded; every
topic a panel or its user script reads must be a channel a real
``foxglove_bridge`` process advertises (asked over its WebSocket), and every
field path must exist in the ``ros2msg`` schema that channel advertises
(parsed by rosbags, not by our code). A joint index must name the joint the
topic contract (chisel_common.topics) puts there for the chiseling axis.
"""

import json
from pathlib import Path
import re
import socket
import subprocess

from ament_index_python.packages import get_package_share_directory
import pytest
from rosbags.interfaces import Nodetype
import yaml

from chisel_bringup.graph import executable
from chisel_bringup.live import LIVE_TOPICS
from chisel_bringup.live_client import watch
from chisel_common import topics
from test_live import typestore_of

WORKSPACE = Path(__file__).resolve().parents[1]
SOURCE = WORKSPACE / 'src' / 'chisel_bringup' / 'foxglove' / 'chisel_layout.json'
INSTALLED = Path(get_package_share_directory('chisel_bringup')) / 'foxglove' / \
    'chisel_layout.json'
SCRIPT_PREFIX = '/studio_script/'
_PART = re.compile(r'\.([A-Za-z_]\w*)(?:\[(\d+)\])?')


@pytest.fixture(scope='module')
def layout():
    """The installed layout (the file the README tells the user to import)."""
    assert INSTALLED.read_bytes() == SOURCE.read_bytes()
    return json.loads(INSTALLED.read_text())


@pytest.fixture(scope='module')
def advertised():
    """``{topic: channel}`` a real foxglove_bridge process advertises."""
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        port = sock.getsockname()[1]
    proc = subprocess.Popen([executable('chisel_bringup', 'foxglove_bridge'), '--ros-args',
                             '-p', f'port:={port}'], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        summary = watch(f'ws://127.0.0.1:{port}', 1.0, advertised_only=True, wait_s=30.0)
    finally:
        proc.terminate()
        out, _ = proc.communicate(timeout=30)
    assert summary['error'] is None, out
    return {ch['topic']: ch for ch in summary['channels']}


def scripts(layout):
    """``{output topic: (input topics, source)}`` of the layout's user scripts."""
    out = {}
    for node in layout['userNodes'].values():
        source = node['sourceCode']
        inputs = json.loads(re.search(r'export const inputs = (\[.*?\]);', source, re.S)[1])
        output = json.loads(re.search(r'export const output = ("[^"]*");', source)[1])
        out[output] = (inputs, source)
    return out


def panel_paths(layout):
    """Every ``(panel id, message path)`` of the layout's panels."""
    for panel, config in layout['configById'].items():
        for item in config.get('paths', []):
            yield panel, item['value']
        if 'topicToRender' in config:
            yield panel, config['topicToRender']


def mosaic_ids(node):
    """The panel ids of a layout tree."""
    if isinstance(node, str):
        return [node]
    return mosaic_ids(node['first']) + mosaic_ids(node['second'])


def resolve(store, type_name, fields):
    """Walk ``[(field, index or None)]`` through ``type_name``'s definition; return the leaf."""
    for name, index in fields:
        defs = dict(store.fielddefs[type_name][1])
        assert name in defs, (type_name, name, sorted(defs))
        kind, detail = defs[name]
        if index is not None:
            assert kind in (Nodetype.SEQUENCE, Nodetype.ARRAY), (type_name, name)
            kind, detail = detail[0]
        if kind == Nodetype.NAME:
            type_name = detail
        else:
            assert kind == Nodetype.BASE, (type_name, name)
            type_name = detail[0]
    return type_name


def test_every_panel_is_placed_and_the_paper_panels_are_there(layout):
    assert sorted(mosaic_ids(layout['layout'])) == sorted(layout['configById'])
    titles = [c['title'] for c in layout['configById'].values()]
    for letter in 'abcdef':  # the paper's six panels (docs/analysis.md, "Plots")
        assert any(t.startswith(f'({letter})') for t in titles), titles
    assert any(t.startswith('phase') for t in titles), titles


def test_every_topic_is_advertised_by_the_bridge(layout, advertised):
    assert sorted(advertised) == sorted(LIVE_TOPICS)
    outputs = scripts(layout)
    for output, (inputs, _) in outputs.items():
        assert output.startswith(SCRIPT_PREFIX), output
        assert set(inputs) <= set(advertised), inputs
    used = set()
    for panel, value in panel_paths(layout):
        topic = value.split('.', 1)[0]
        used.add(topic)
        assert topic in advertised or topic in outputs, (panel, value)
    # Every signal the paper plots is on some panel.
    assert set(topics.GRAPH_TOPICS) <= used | {t for i, _ in outputs.values() for t in i}


def test_every_field_path_is_in_the_advertised_schema(layout, advertised):
    store = typestore_of(advertised)
    outputs = scripts(layout)
    config = yaml.safe_load((WORKSPACE / 'config' / 'chisel.yaml').read_text())
    axis = config['/chisel/virtual_model']['ros__parameters']['chiseling_axis']
    # Which joint each array index names (docs/design.md, "Topic contract").
    joints = {topics.REFERENCE: topics.reference_joints(topics.AXES),
              topics.FEEDFORWARD: topics.feedforward_joints(topics.AXES),
              topics.COMMAND: topics.AXES, topics.JOINT_STATES: topics.AXES,
              topics.TISSUE: topics.TISSUE_JOINTS}
    tissue = {'position[0]': 'supported_object', 'position[1]': 'contact',
              'position[2]': 'split', 'effort[0]': 'supported_object'}
    for panel, value in panel_paths(layout):
        topic, _, rest = value.partition('.')
        fields = [(m[1], None if m[2] is None else int(m[2]))
                  for m in _PART.finditer('.' + rest)] if rest else []
        assert ''.join(f'.{f}' + ('' if i is None else f'[{i}]') for f, i in fields) == (
            '.' + rest if rest else ''), value
        if topic in outputs:
            for name, _ in fields:
                assert re.search(rf'\b{name}:', outputs[topic][1]), (value, 'not in script')
            continue
        leaf = resolve(store, advertised[topic]['schemaName'], fields)
        if fields:
            assert leaf in ('float64', 'string', 'byte', 'uint8'), (value, leaf)
        index = next((i for _, i in fields if i is not None), None)
        if index is None:
            if topic == topics.WRENCH:
                assert fields[-1][0] == axis, value
            continue
        expected = tissue[rest] if topic == topics.TISSUE else axis
        assert joints[topic][index] == expected, (value, joints[topic][index])
