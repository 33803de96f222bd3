import pytest

from chisel_common.params import (TIMING_MODES, ParamSpec, ParameterError, graph_parameters,
                                  load_parameter_file,
                                  node_parameters, resolve_parameters)

SPECS = (
    ParamSpec('period_s', 0.001, 'Period [s].', min=0.0, min_exclusive=True, max=1.0),
    ParamSpec('mode', 'a', 'Mode.', choices=('a', 'b')),
    ParamSpec('gains', (1.0, 2.0, 3.0), 'Gains.', min=0.0),
    ParamSpec('count', 2, 'Count.', min=0, max=5),
    ParamSpec('enabled', True, 'Flag.'),
)


@pytest.mark.parametrize('name, value, message', [
    ('period_s', 0.0, "parameter 'period_s': must be > 0 and <= 1, got 0.0"),
    ('period_s', 2.0, "parameter 'period_s': must be > 0 and <= 1, got 2.0"),
    ('period_s', float('nan'), "parameter 'period_s': must be finite"),
    ('period_s', 'fast', "parameter 'period_s': expected a number"),
    ('mode', 'c', "parameter 'mode': must be one of a, b, got 'c'"),
    ('gains', (1.0, 2.0), "parameter 'gains': expected 3 values (one per axis), got 2"),
    ('gains', (1.0, -2.0, 3.0), "parameter 'gains': must be >= 0, got -2.0"),
    ('count', 2.5, "parameter 'count': expected an integer"),
    ('enabled', 1, "parameter 'enabled': expected true or false"),
])
def test_bad_values_name_the_parameter_in_one_line(name, value, message):
    spec = {s.name: s for s in SPECS}[name]
    with pytest.raises(ParameterError) as info:
        spec.validate(value)
    assert str(info.value).startswith(message)
    assert '\n' not in str(info.value)


def test_resolve_fills_defaults_and_converts():
    got = resolve_parameters(SPECS, {'period_s': 1, 'gains': [0, 1, 2]})
    assert got == {'period_s': 1.0, 'mode': 'a', 'gains': (0.0, 1.0, 2.0), 'count': 2,
                   'enabled': True}
    assert isinstance(got['period_s'], float)


def test_unknown_parameter_is_an_error():
    with pytest.raises(ParameterError, match="parameter 'perod_s': unknown parameter"):
        resolve_parameters(SPECS, {'perod_s': 0.1})


def test_parameter_file_sections_merge_like_rcl(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    period_s: 0.002\n    other_node_only: 1\n'
                    '/chisel/n:\n  ros__parameters:\n    mode: b\n    nested:\n      x: 1\n')
    sections = load_parameter_file(path)
    assert sections['/chisel/n'] == {'mode': 'b', 'nested.x': 1}
    specs = SPECS + (ParamSpec('nested.x', 0, 'x'),)
    merged = node_parameters(sections, 'n', specs)
    assert merged == {'period_s': 0.002, 'mode': 'b', 'nested.x': 1}


def test_unknown_name_in_node_section_is_named(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('/chisel/n:\n  ros__parameters:\n    mdoe: b\n')
    with pytest.raises(ParameterError, match="section /chisel/n: parameter 'mdoe'"):
        node_parameters(load_parameter_file(path), 'n', SPECS)


@pytest.mark.parametrize('text, message', [
    ('a: [1, 2', 'not valid YAML'),
    ('- 1\n- 2\n', 'expected a mapping'),
    ('/n:\n  params:\n    a: 1\n', 'must hold exactly one key, ros__parameters'),
])
def test_bad_parameter_files(tmp_path, text, message):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ParameterError, match=message):
        load_parameter_file(path)


def test_missing_parameter_file(tmp_path):
    with pytest.raises(ParameterError, match='cannot read'):
        load_parameter_file(tmp_path / 'missing.yaml')


def test_graph_parameters_fix_everything_but_the_description():
    period, mode, axes = graph_parameters('Period of this node [s].',
                                          'What the modes mean here.')
    assert (period.name, period.default, period.min, period.max, period.read_only) == (
        'control_period_s', 0.001, 1e-5, 0.1, True)
    assert (mode.name, mode.default, mode.choices, mode.read_only) == (
        'timing_mode', 'realtime', TIMING_MODES, True)
    assert period.description == 'Period of this node [s].'
    with pytest.raises(ParameterError, match="must be one of realtime, lockstep"):
        mode.validate('fast')
    assert (axes.name, axes.default, axes.read_only) == ('axes', 3, True)
    assert axes.validate(5) == 5
    with pytest.raises(ParameterError, match="'axes': must be one of 3, 5, got 4"):
        axes.validate(4)
