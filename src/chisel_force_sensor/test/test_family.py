"""Scenario families: deterministic expansion, plain scenarios out, one-line errors."""

import math
from pathlib import Path

import pytest
import yaml

from chisel_force_sensor.family import PARAMETERS, load_family, member_scenario
from chisel_force_sensor.operator import HandOperator, load_operator
from chisel_common.yaml_io import load_yaml
from chisel_force_sensor.scenario import ScenarioError

WORKSPACE = Path(__file__).resolve().parents[3]
FAMILIES = WORKSPACE / 'config' / 'scenarios' / 'families'


def _family(sampler, **parameters):
    return {'family': {'name': 'fam', 'sampler': sampler, 'parameters': parameters}}


def test_grid_is_every_combination_in_order():
    fam = load_family(_family({'type': 'grid'}, hold_force_n=[0.5, 1.0],
                              mallet_speed_m_s={'min': 0.3, 'max': 0.5, 'count': 3},
                              blow_count=2))
    sets = fam.parameter_sets()
    assert len(sets) == 6
    assert [(s['hold_force_n'], s['mallet_speed_m_s']) for s in sets] == [
        (0.5, 0.3), (0.5, 0.4), (0.5, 0.5), (1.0, 0.3), (1.0, 0.4), (1.0, 0.5)]
    assert all(s['blow_count'] == 2 for s in sets)
    assert all(s['hand_stiffness_n_m'] == PARAMETERS['hand_stiffness_n_m'][0] for s in sets)


def test_random_sampler_is_deterministic_with_its_seed():
    def members(seed):
        return load_family(_family({'type': 'random', 'count': 5, 'seed': seed},
                                   hold_force_n={'min': 0.2, 'max': 2.0},
                                   contact_stiffness_n_m={'min': 3e4, 'max': 3e5, 'log': True},
                                   blow_count=[2, 3, 4])).members()
    a, b, c = members(7), members(7), members(8)
    assert [m[2] for m in a] == [m[2] for m in b]
    assert [m[1] for m in a] != [m[1] for m in c]
    for _, params, _ in a:
        assert 0.2 <= params['hold_force_n'] <= 2.0
        assert 3e4 <= params['contact_stiffness_n_m'] <= 3e5
        assert params['blow_count'] in (2, 3, 4)


@pytest.mark.parametrize('name, count', [('hand_grid', 24), ('hand_random', 32),
                                         ('hand_random_1000', 1000)])
def test_shipped_families_expand_to_plain_scenarios(tmp_path, name, count):
    members = load_family(FAMILIES / f'{name}.yaml').members()
    assert len(members) == count >= 24
    assert len({m[0] for m in members}) == count
    for member, _, doc in members[:4]:
        path = tmp_path / f'{member}.yaml'
        path.write_text(yaml.safe_dump(doc, sort_keys=False))
        assert load_yaml(path.read_text()) == doc   # the file round-trips
        assert isinstance(load_operator(path, 0.001), HandOperator)


def test_member_tells_the_story():
    p = {'hold_force_n': 0.6, 'hand_stiffness_n_m': 300.0, 'approach_speed_m_s': 0.04,
         'blow_count': 2, 'mallet_speed_m_s': 0.5, 'mallet_mass_kg': 0.3,
         'contact_stiffness_n_m': 1.2e5, 'start_position_m': -0.02}
    body = member_scenario('m', p)['scenario']
    way = body['hand']['intent']['y']
    # Approach from the start, at the mean speed, to F_hold/K_h past the surface.
    assert way[0]['position_m'] == -0.02
    assert way[1]['position_m'] == pytest.approx(0.6 / 300.0)
    assert way[1]['time_s'] - way[0]['time_s'] == pytest.approx((0.002 + 0.02) / 0.04)
    # After each blow the hand follows by the Eq 15 advance of the fixed-chisel peak.
    peak = 0.5 * math.sqrt(1.2e5 * 0.3)
    advance = 6.38e-5 * peak - 3.81e-4
    assert way[3]['position_m'] - way[2]['position_m'] == pytest.approx(advance)
    assert [b['speed_m_s'] for b in body['mallet']['blows']] == [0.5, 0.5]
    assert 'channels' not in body                         # no tremor by default


@pytest.mark.parametrize('doc, path, message', [
    (_family({'type': 'grid'}, hold_force_n={'min': 0.1, 'max': 1.0}),
     'family.parameters.hold_force_n.count', 'needs its count'),
    (_family({'type': 'grid'}, hold_fore_n=1.0), 'family.parameters.hold_fore_n',
     'unknown parameter'),
    (_family({'type': 'random'}), 'family.sampler.count', 'missing required field'),
    (_family({'type': 'sobol'}), 'family.sampler.type', 'unknown sampler'),
    (_family({'type': 'grid'}, blow_count=2.5), 'family.parameters.blow_count',
     'must be an integer'),
    (_family({'type': 'grid'}, mallet_speed_m_s=[0.4, 'fast']),
     'family.parameters.mallet_speed_m_s[1]', 'must be a finite number'),
    (_family({'type': 'grid'}, hand_damping_ns_m=-1.0), 'family.parameters.hand_damping_ns_m',
     'must be in [0, 500]'),
    (_family({'type': 'random', 'count': 2},
             contact_stiffness_n_m={'min': 5e4, 'max': 1e4}),
     'family.parameters.contact_stiffness_n_m.max', 'must be >= min'),
])
def test_bad_family_is_a_one_line_error(tmp_path, doc, path, message):
    f = tmp_path / 'bad.yaml'
    f.write_text(yaml.safe_dump(doc))
    with pytest.raises(ScenarioError) as info:
        load_family(f)
    text = str(info.value)
    assert '\n' not in text and text.startswith(f'{f}: {path}: ') and message in text


def test_unreadable_family_file_is_a_one_line_error(tmp_path):
    with pytest.raises(ScenarioError, match='cannot read'):
        load_family(tmp_path / 'missing.yaml')
    bad = tmp_path / 'dup.yaml'
    bad.write_text('family:\n  name: a\n  name: b\n')
    with pytest.raises(ScenarioError, match='duplicate key'):
        load_family(bad)
