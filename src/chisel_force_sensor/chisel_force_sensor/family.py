"""Scenario families: one YAML file of parameter ranges -> many operator scenarios.

A family expands, deterministically, to plain operator scenarios: documents
``{'scenario': {...}}`` in the format of ``config/scenarios/*.yaml`` (with
``hand:`` and ``mallet:`` sections, :mod:`chisel_force_sensor.operator`), which
``chisel sim --scenario`` and the ``force_sensor`` node read like any other.
ROS-free. The story each member tells and the defaults are in
``docs/operators.md`` ("Scenario families").

File format::

    family:
      name: hand_grid                 # required; members are named NAME_000, NAME_001, ...
      description: free text          # optional
      sampler: {type: grid}           # every combination of the listed values, or
      # sampler: {type: random, count: 24, seed: 7}   # count members drawn with the seed
      parameters:                     # any of PARAMETERS; absent ones take the default
        hold_force_n: [0.3, 1.5]                  # a list: grid axis / random choice
        mallet_speed_m_s: {min: 0.35, max: 0.6, count: 3}   # grid: linspace of count
        contact_stiffness_n_m: {min: 3.0e4, max: 3.0e5, log: true}  # random: log-uniform
        tremor_frequency_hz: 9.0                  # a number: fixed

A range ``{min, max}`` is drawn uniformly (``log: true``: log-uniformly) by
the random sampler; the grid sampler needs its ``count`` (``numpy.linspace``,
or ``numpy.geomspace`` with ``log``). ``blow_count`` must be an integer.
The random sampler uses ``numpy.random.default_rng(seed)`` and draws the
parameters of member 0, then member 1, ..., each in the order of
:data:`PARAMETERS`: the same file and seed give the same members. Errors are
:class:`~chisel_force_sensor.scenario.ScenarioError` one-liners naming the
file and field (``family.parameters.hold_force_n.min: must be a number``).
"""

import itertools
import math
import numbers

import numpy as np

from .operator import operator_from_dict
from .scenario import ScenarioError, _describe, _Fields, _read_yaml

__all__ = ['PARAMETERS', 'Family', 'load_family', 'member_scenario']

#: Family parameters, their defaults and allowed ranges (min, max) (docs/operators.md).
PARAMETERS = {
    'hold_force_n': (0.5, (0.0, 20.0)),            # hand force held on the tissue [N]
    'approach_speed_m_s': (0.03, (0.002, 0.3)),    # intended mean approach speed [m/s]
    'blow_count': (3, (0, 10)),                    # mallet blows
    'blow_interval_s': (0.5, (0.25, 5.0)),         # time between blows [s]
    'mallet_speed_m_s': (0.43, (0.01, 5.0)),       # mallet speed at impact [m/s]
    'mallet_mass_kg': (0.3, (0.01, 5.0)),          # mallet mass [kg]
    'contact_stiffness_n_m': (1.0e5, (1.0e3, 1.0e8)),  # linear contact stiffness [N/m]
    'tremor_amplitude_n': (0.0, (0.0, 10.0)),      # intent-force tremor on the chiseling axis
    'tremor_frequency_hz': (9.0, (0.0, 50.0)),     # physiological tremor 8-12 Hz
    'hand_stiffness_n_m': (300.0, (0.0, 5000.0)),  # K_h, every axis
    'hand_damping_ns_m': (10.0, (0.0, 500.0)),     # B_h, every axis
    'noise_force_std_n': (0.05, (0.0, 10.0)),      # sensor noise on fx fy fz [N]
    'start_position_m': (-0.02, (-0.145, 0.0)),    # where the drive starts (config/chisel.yaml)
}

# Eq 15, the advance a blow of peak F gives; the hand expects it and follows.
_ADVANCE_SLOPE_M_PER_N = 6.38e-5
_ADVANCE_OFFSET_M = -3.81e-4
_GRAB_S = 0.3          # the hand holds still, then starts its approach
_HOLD_S = 0.8          # on the tissue before the first blow
_FOLLOW_DELAY_S = 0.05
_FOLLOW_S = 0.15       # the hand moves forward by the expected advance after each blow
_RETREAT_DELAY_S = 0.6
_RETREAT_S = 0.6
_RETREAT_TO_M = -0.01
_TAIL_S = 0.6


def member_scenario(name, params, seed=0, description=''):
    """Return the operator scenario document of one family member.

    Parameters
    ----------
    name : str
        The scenario's name.
    params : dict
        Values of :data:`PARAMETERS` (missing ones take the defaults).
    seed : int
        Sensor noise seed.
    description : str
        Free text.

    Returns
    -------
    dict
        ``{'scenario': {...}}`` (the chiseling axis is y).
    """
    p = {key: default for key, (default, _) in PARAMETERS.items()}
    p.update(params)
    k_h = p['hand_stiffness_n_m']
    # The hand aims past the surface (y = 0) by what makes its spring hold the force.
    hold = p['hold_force_n'] / k_h if k_h > 0.0 else 0.0
    start = p['start_position_m']
    arrive = _GRAB_S + (hold - start) / p['approach_speed_m_s']
    waypoints = [(_GRAB_S, start, 'min_jerk'), (arrive, hold, 'min_jerk')]
    peak = p['mallet_speed_m_s'] * math.sqrt(p['contact_stiffness_n_m'] * p['mallet_mass_kg'])
    advance = max(0.0, _ADVANCE_SLOPE_M_PER_N * peak + _ADVANCE_OFFSET_M)
    blows, target = [], hold
    t = arrive + _HOLD_S
    for _ in range(int(p['blow_count'])):
        blows.append({'time_s': _r(t), 'speed_m_s': p['mallet_speed_m_s']})
        waypoints.append((t + _FOLLOW_DELAY_S, target, 'min_jerk'))
        target += advance
        waypoints.append((t + _FOLLOW_DELAY_S + _FOLLOW_S, target, 'min_jerk'))
        t += p['blow_interval_s']
    retreat = (t - p['blow_interval_s'] if blows else t) + _RETREAT_DELAY_S
    waypoints.append((retreat, target, 'min_jerk'))
    waypoints.append((retreat + _RETREAT_S, _RETREAT_TO_M, 'min_jerk'))
    duration = _r(retreat + _RETREAT_S + _TAIL_S)
    body = {'name': name, 'description': description, 'duration_s': duration,
            'noise': {'force_std_n': p['noise_force_std_n'], 'torque_std_nm': 0.002,
                      'seed': int(seed)}}
    if p['tremor_amplitude_n'] > 0.0:
        body['channels'] = {'fy': [{'type': 'sine', 'start_s': 0.0, 'end_s': duration,
                                    'amplitude': p['tremor_amplitude_n'],
                                    'frequency_hz': p['tremor_frequency_hz']}]}
    body['hand'] = {'stiffness_n_m': k_h, 'damping_ns_m': p['hand_damping_ns_m'],
                    'intent': {'y': [{'time_s': _r(ts), 'position_m': _r(pos), 'shape': shape}
                                     for ts, pos, shape in waypoints]}}
    body['mallet'] = {'mass_kg': p['mallet_mass_kg'],
                      'contact_stiffness_n_m': p['contact_stiffness_n_m'], 'channel': 'fy',
                      'blows': blows}
    return {'scenario': body}


def _r(x):
    # Times and positions to the nanosecond / nanometre: readable YAML, exact reload.
    return round(float(x), 9)


class Family:
    """A validated family; :meth:`members` expands it.

    Attributes
    ----------
    name, description, source : str
    sampler : dict
        ``{'type': 'grid'}`` or ``{'type': 'random', 'count': n, 'seed': s}``.
    parameters : dict
        Parameter -> ``('fixed', value)``, ``('choice', [values])`` or
        ``('range', min, max, log, count)``.
    """

    def __init__(self, name, description, sampler, parameters, source):
        self.name = name
        self.description = description
        self.sampler = sampler
        self.parameters = parameters
        self.source = source

    def _grid_values(self, key):
        spec = self.parameters.get(key, ('fixed', PARAMETERS[key][0]))
        if spec[0] == 'fixed':
            return [spec[1]]
        if spec[0] == 'choice':
            return list(spec[1])
        _, lo, hi, log, count = spec
        values = np.geomspace(lo, hi, count) if log else np.linspace(lo, hi, count)
        return [float(v) for v in values]

    def parameter_sets(self):
        """Return the members' parameter dicts, in member order."""
        keys = list(PARAMETERS)
        if self.sampler['type'] == 'grid':
            return [dict(zip(keys, combo))
                    for combo in itertools.product(*(self._grid_values(k) for k in keys))]
        rng = np.random.default_rng(self.sampler['seed'])
        sets = []
        for _ in range(self.sampler['count']):
            values = {}
            for key in keys:
                spec = self.parameters.get(key, ('fixed', PARAMETERS[key][0]))
                if spec[0] == 'fixed':
                    values[key] = spec[1]
                elif spec[0] == 'choice':
                    values[key] = spec[1][int(rng.integers(len(spec[1])))]
                else:
                    _, lo, hi, log, _ = spec
                    u = float(rng.random())
                    values[key] = (math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo)))
                                   if log else lo + u * (hi - lo))
                if key == 'blow_count':
                    values[key] = int(round(values[key]))
            sets.append(values)
        return sets

    def varied(self):
        """Return the parameters that take more than one value, in PARAMETERS order."""
        return [k for k in PARAMETERS if self.parameters.get(k, ('fixed',))[0] != 'fixed']

    def members(self, dt_s=0.001):
        """Expand to ``[(name, params, scenario_document), ...]``, each validated.

        Raises
        ------
        ScenarioError
            A member is not a valid scenario (names the member and the field).
        """
        out = []
        base_seed = self.sampler.get('seed', 0)
        varied = self.varied()
        for i, params in enumerate(self.parameter_sets()):
            name = f'{self.name}_{i:03d}'
            text = ', '.join(f'{k}={_fmt(params[k])}' for k in varied)
            doc = member_scenario(name, params, seed=base_seed * 1000 + i,
                                  description=f'{self.name} member {i}: {text}'.rstrip(': '))
            try:
                operator_from_dict(doc, dt_s, source=f'{self.source} member {name}')
            except ScenarioError as exc:
                raise ScenarioError(exc.message, source=f'{self.source}: member {name}',
                                    path=exc.path) from None
            out.append((name, params, doc))
        return out


def _fmt(v):
    return f'{v:.4g}' if isinstance(v, float) else str(v)


def _number(fields, key, raw, path, lo, hi, integer=False):
    if isinstance(raw, bool) or not isinstance(raw, numbers.Real) or not math.isfinite(raw):
        fields.fail(f'must be a finite number, got {_describe(raw)}', path)
    if integer and float(raw) != int(raw):
        fields.fail(f'must be an integer, got {raw}', path)
    if not lo <= raw <= hi:
        fields.fail(f'must be in [{lo:g}, {hi:g}], got {raw}', path)
    return int(raw) if integer else float(raw)


def _parse_parameter(fields, key):
    raw = fields.value[key]
    path = fields.child(key)
    lo, hi = PARAMETERS[key][1]
    integer = key == 'blow_count'
    if isinstance(raw, list):
        if not raw:
            fields.fail('must not be an empty list', path)
        return ('choice', [_number(fields, key, v, f'{path}[{i}]', lo, hi, integer)
                           for i, v in enumerate(raw)])
    if isinstance(raw, dict):
        r = _Fields(raw, path, fields.source, ('min', 'max', 'log', 'count'))
        a = _number(r, 'min', r.require('min'), r.child('min'), lo, hi)
        b = _number(r, 'max', r.require('max'), r.child('max'), lo, hi)
        if b < a:
            r.fail(f'must be >= min ({a}), got {b}', r.child('max'))
        log = r.get('log', False)
        if not isinstance(log, bool):
            r.fail(f'must be true or false, got {_describe(log)}', r.child('log'))
        if log and a <= 0.0:
            r.fail(f'must be > 0 for a log range, got {a}', r.child('min'))
        count = r.get('count', None)
        if count is not None and (isinstance(count, bool) or not isinstance(count, int)
                                  or count < 1):
            r.fail(f'must be an integer >= 1, got {_describe(count)}', r.child('count'))
        return ('range', a, b, log, count)
    return ('fixed', _number(fields, key, raw, path, lo, hi, integer))


def family_from_dict(d, source='<dict>'):
    """Validate a family document ``{'family': {...}}``; return a :class:`Family`."""
    if not isinstance(d, dict):
        raise ScenarioError(f"must be a mapping with the key 'family', got {_describe(d)}",
                            source=source, path='document')
    top = _Fields(d, '', source, ('family',))
    top.require('family')
    f = _Fields(top.get('family', None), 'family', source,
                ('name', 'description', 'sampler', 'parameters'))
    name = f.string('name')
    if not name.strip() or not all(c.isalnum() or c in '_-' for c in name):
        f.fail(f'must be a non-empty word of letters, digits, _ and -, got {name!r}',
               f.child('name'))
    description = f.string('description', '')
    s = _Fields(f.require('sampler'), f.child('sampler'), source, ('type', 'count', 'seed'))
    kind = s.string('type')
    if kind not in ('grid', 'random'):
        s.fail(f"unknown sampler {kind!r} (expected one of grid, random)", s.child('type'))
    sampler = {'type': kind}
    seed = s.get('seed', 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2 ** 63:
        s.fail(f'must be an integer in [0, 2**63), got {_describe(seed)}', s.child('seed'))
    sampler['seed'] = seed
    if kind == 'random':
        count = s.require('count')
        if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= 10000:
            s.fail(f'must be an integer in [1, 10000], got {_describe(count)}', s.child('count'))
        sampler['count'] = count
    elif 'count' in s.value:
        s.fail('only the random sampler takes a count', s.child('count'))
    p = _Fields(f.get('parameters', {}), f.child('parameters'), source, tuple(PARAMETERS),
                what='parameter')
    parameters = {key: _parse_parameter(p, key) for key in PARAMETERS if key in p.value}
    for key, spec in parameters.items():
        if spec[0] == 'range' and kind == 'grid' and spec[4] is None:
            p.fail('a range on a grid needs its count', f'{p.child(key)}.count')
    return Family(name, description, sampler, parameters, source)


def load_family(path_or_dict):
    """Load and validate a family file (or a parsed document).

    Returns
    -------
    Family

    Raises
    ------
    ScenarioError
        One line naming the file and the field.
    """
    if isinstance(path_or_dict, dict):
        return family_from_dict(path_or_dict)
    document, source = _read_yaml(path_or_dict)
    return family_from_dict(document, source=source)
