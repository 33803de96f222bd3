"""chisel_common.yaml_io against rcl's own parameter-file parser.

The reference is rcl_yaml_param_parser itself, reached through a real rclpy
context started with ``--params-file``: a node's parameter overrides are what
rcl parsed. (``rclpy.parameter.parameter_dict_from_yaml_file`` is no reference:
it reads the file with PyYAML's ``safe_load``.)
"""

import math

import pytest
import rclpy
from rclpy.node import Node
import yaml

from chisel_common.params import ParameterError, load_parameter_file
from chisel_common.yaml_io import load_yaml

# Every number form a user may write, and the near misses around them.
FORMS = [
    '1e-3', '1.2e4', '.5', '1.', '-1E-3', '+1e3', '1E+3', '0.1e-3', '-.5e-2', '6.38e-5',
    '42', '-7', '+3', '0', '00', '010', '08', '0x1A', '0X1f', '-0x10', '1_000', '0b101',
    '0o17', '9223372036854775807', '9223372036854775808', '-9223372036854775809',
    '1e999', '1e-400', '4.9e-324', 'inf', '-inf', 'Infinity', 'nan', 'NaN', '.inf',
    '-.Inf', '+.INF', '.nan', '0x1p3', '0x.8p1',
    'true', 'True', 'TRUE', 'yes', 'on', 'y', 'Y', 'false', 'no', 'Off', 'n', 'N',
    'null', '~', 'abc', '1e', 'e3', '.', '+', '1.5.2', "'1e-3'", '"42"', '12:30', '1,5',
    '1e3x',
]
ARRAYS = ['[1.0, 2e-3, .5]', '[1, 010, 0x10]', '[1e-3, -1E-3]', '[a, "b"]', '[true, no]']


def _rcl_values(path, node_name):
    context = rclpy.Context()
    rclpy.init(args=['--ros-args', '--params-file', str(path)], context=context)
    try:
        node = Node(node_name, namespace='/chisel', context=context)
        try:
            return {name: p.value for name, p in node._parameter_overrides.items()}
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def _same(a, b):
    if type(a) is not type(b):
        return False
    if isinstance(a, float) and math.isnan(a):
        return math.isnan(b)
    return a == b


def test_every_scalar_form_is_typed_as_rcl_types_it(tmp_path):
    path = tmp_path / 'forms.yaml'
    lines = ['/**:', '  ros__parameters:']
    lines += [f'    p{i}: {form}' for i, form in enumerate(FORMS)]
    path.write_text('\n'.join(lines) + '\n')
    rcl = _rcl_values(path, 'probe')
    ours = load_parameter_file(path)['/**']
    assert set(ours) == {f'p{i}' for i in range(len(FORMS))} <= set(rcl)
    wrong = [(form, rcl[f'p{i}'], ours[f'p{i}']) for i, form in enumerate(FORMS)
             if not _same(rcl[f'p{i}'], ours[f'p{i}'])]
    assert not wrong, wrong
    # The forms this is about: numbers, not strings (PyYAML's safe_load gives str).
    assert ours['p0'] == 0.001 and isinstance(yaml.safe_load('a: 1e-3')['a'], str)


def test_arrays_and_nested_names_match_rcl(tmp_path):
    path = tmp_path / 'arrays.yaml'
    lines = ['/chisel/probe:', '  ros__parameters:', '    block:']
    lines += [f'      a{i}: {text}' for i, text in enumerate(ARRAYS)]
    path.write_text('\n'.join(lines) + '\n')
    rcl = _rcl_values(path, 'probe')
    ours = load_parameter_file(path)['/chisel/probe']
    assert set(ours) == {f'block.a{i}' for i in range(len(ARRAYS))} <= set(rcl)
    for name, value in ours.items():
        expected = tuple(rcl[name])
        assert len(value) == len(expected)
        assert all(_same(a, b) for a, b in zip(expected, value)), (name, expected, value)


def test_plain_keys_stay_strings_and_merges_work():
    data = load_yaml('on: 1\ny: 2\n010: 3\nbase: &b {x: 1e-3}\nm:\n  <<: *b\n  z: .5\n')
    assert data == {'on': 1, 'y': 2, '010': 3, 'base': {'x': 0.001}, 'm': {'x': 0.001, 'z': 0.5}}


def test_a_repeated_key_is_a_one_line_error(tmp_path):
    path = tmp_path / 'dup.yaml'
    path.write_text('/**:\n  ros__parameters:\n    a: 1\n    a: 2\n')
    with pytest.raises(ParameterError) as info:
        load_parameter_file(path)
    assert str(info.value) == (f"parameter file {path}: not valid YAML at line 4"
                               " (duplicate key 'a')")
