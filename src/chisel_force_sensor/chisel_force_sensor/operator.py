"""The operator: what the sensor reads, given the drive's measured motion (ROS-free).

One interface for the ``force_sensor`` node and the in-process simulator::

    op = load_operator('config/scenarios/hand_default.yaml', dt_s=0.001)
    op.reset()
    for k in range(op.num_samples()):
        wrench = op.sample(k, k * dt_s, drive_position_m, drive_velocity_m_s)

Two kinds, chosen by the scenario file (model: ``docs/operators.md``):

* **scripted** (no ``hand:`` and no ``mallet:`` section): today's scenario,
  :meth:`Scenario.sample` bit for bit; the drive state is ignored, so a node
  may still send samples ahead (:attr:`Operator.closed_loop` is False).
* **hand** (a ``hand:`` and/or a ``mallet:`` section): the hand impedance
  around the intended motion plus the mallet's contact force, plus the
  scenario's scripted profiles (the hand's own additive intent force) and its
  sensor noise. Sample ``k`` is a function of ``k`` and of the drive states
  ``0..k``: the mallet's contact carries state from sample to sample, so
  samples must be taken in order (``k = 0, 1, 2, ...``; asking for the same
  ``k`` again with the same drive state returns the same wrench). In
  lock-step the sensor therefore computes sample ``k`` once drive state ``k``
  is known, exactly as the simulator's cycle order does (drive state at
  ``t_k`` measured, then sample ``F_k`` taken from it; docs/design.md,
  "Discretization and the cycle").

File format: a scenario (``chisel_force_sensor.scenario``) with two optional
sections inside ``scenario:``::

    hand:
      stiffness_n_m: [200.0, 300.0, 200.0]   # K_h per axis x y z (or one number)
      damping_ns_m: [8.0, 10.0, 8.0]         # B_h per axis (or one number)
      intent:                                # intended position; an axis left out
        y:                                   # holds where the hand grabbed it
          - {time_s: 0.3, position_m: -0.02}
          - {time_s: 1.0, position_m: 0.001}             # min_jerk (default)
          - {time_s: 1.5, position_m: 0.0, shape: linear}
    mallet:
      mass_kg: 0.3
      contact_stiffness_n_m: 1.0e5
      channel: fy                            # fx, fy or fz (default fy)
      blows:
        - {time_s: 4.6, speed_m_s: 0.45}

Errors are :class:`~chisel_force_sensor.scenario.ScenarioError` one-liners
naming the file and field, like every scenario error.
"""

import math
import numbers
import os

from .hand import AXES, HandImpedance, IntendedMotion, Mallet, MalletBlow, Waypoint
from .scenario import (CHANNELS, Scenario, ScenarioError, _describe, _Fields, _read_yaml,
                       _TIME_TOL_S)

__all__ = ['Operator', 'ScriptedOperator', 'HandOperator', 'load_operator',
           'OPERATOR_SECTIONS']

#: Scenario sections that make the operator closed-loop (depend on the drive).
OPERATOR_SECTIONS = ('hand', 'mallet')

_SHAPES = ('min_jerk', 'linear')
_BLOW_CHANNELS = ('fx', 'fy', 'fz')


class Operator:
    """Base of the operators: ``sample(k, t_s, drive_position_m, drive_velocity_m_s)``.

    Parameters
    ----------
    scenario : Scenario
        The scripted part (profiles and noise) and the run's name and duration.
    dt_s : float
        Sample period [s].
    """

    #: True if a sample depends on the drive's state (it cannot be sent ahead).
    closed_loop = False

    def __init__(self, scenario, dt_s):
        self.scenario = scenario
        self.dt_s = float(dt_s)

    @property
    def name(self):
        """str: The scenario's name."""
        return self.scenario.name

    @property
    def duration_s(self):
        """float: Length of the run [s]."""
        return self.scenario.duration_s

    def num_samples(self):
        """Return the number of samples of the run (see :meth:`Scenario.num_samples`)."""
        return self.scenario.num_samples(self.dt_s)

    def reset(self):
        """Start a new run: forget every state carried between samples."""

    def sample(self, k, t_s, drive_position_m, drive_velocity_m_s):
        """Return sensor sample ``k`` at ``t_s = k dt_s`` given drive state ``k``.

        Parameters
        ----------
        k : int
            Sample index, >= 0.
        t_s : float
            Time of the sample since the start of the run, ``k * dt_s`` [s].
        drive_position_m, drive_velocity_m_s : sequence of float
            The drive's measured position [m] and velocity [m/s] per axis x y z
            at ``t_s``.

        Returns
        -------
        numpy.ndarray
            Shape ``(6,)``: ``fx fy fz`` [N], ``tx ty tz`` [N*m].
        """
        raise NotImplementedError


class ScriptedOperator(Operator):
    """Today's scripted scenario: the drive state is ignored."""

    def sample(self, k, t_s, drive_position_m, drive_velocity_m_s):
        """Return :meth:`Scenario.sample` ``(k, dt_s)``, bit for bit."""
        return self.scenario.sample(k, self.dt_s)


class HandOperator(Operator):
    """Hand impedance around an intended motion, plus mallet blows (docs/operators.md).

    Parameters
    ----------
    scenario : Scenario
        Scripted intent force and sensor noise.
    dt_s : float
        Sample period [s].
    hand : HandImpedance or None
        None: no hand (a mallet-only operator).
    intent : IntendedMotion
        Intended motion per axis.
    mallet : Mallet or None
    mallet_axis : int
        Axis index (0, 1, 2) the mallet strikes along.
    """

    closed_loop = True

    def __init__(self, scenario, dt_s, hand, intent, mallet=None, mallet_axis=1):
        super().__init__(scenario, dt_s)
        self.hand = hand
        self.intent = intent
        self.mallet = mallet
        self.mallet_axis = int(mallet_axis)
        self.reset()

    def reset(self):
        """Forget the grab position, the mallet's state and the sample counter."""
        self._next_k = 0
        self._grab = None
        self._last = None
        if self.mallet is not None:
            self.mallet.reset()

    def sample(self, k, t_s, drive_position_m, drive_velocity_m_s):
        """Return the wrench of sample ``k``; samples must come in order (see module doc)."""
        x_d = [float(v) for v in drive_position_m]
        v_d = [float(v) for v in drive_velocity_m_s]
        if self._last is not None and k == self._next_k - 1:
            if (x_d, v_d) == self._last[0]:
                return self._last[1].copy()
            raise ValueError(f'k: sample {k} was already taken with another drive state')
        if k != self._next_k:
            raise ValueError(f'k: samples are taken in order, expected {self._next_k}, got {k}'
                             ' (reset() starts a new run)')
        if self._grab is None:
            self._grab = list(x_d)
        out = self.scenario.sample(k, self.dt_s)
        if self.hand is not None:
            x_int, v_int = [], []
            for i in range(len(AXES)):
                if self.intent.has_axis(i):
                    p, v = self.intent.evaluate(i, t_s)
                else:
                    p, v = self._grab[i], 0.0
                x_int.append(p)
                v_int.append(v)
            f = self.hand.force(x_int, v_int, x_d, v_d)
            out[0] += f[0]
            out[1] += f[1]
            out[2] += f[2]
        if self.mallet is not None:
            i = self.mallet_axis
            out[i] += self.mallet.force(t_s, x_d[i], v_d[i])
        self._next_k = k + 1
        self._last = ((x_d, v_d), out.copy())
        return out


# --------------------------------------------------------------------------- loading
def _per_axis(fields, key, default=None, minimum=0.0):
    raw = fields.get(key, default) if default is not None else fields.require(key)
    values = raw if isinstance(raw, list) else [raw] * len(AXES)
    path = fields.child(key)
    if len(values) != len(AXES):
        fields.fail(f'must be a number or a list of {len(AXES)} (x y z), got {len(values)}'
                    ' values', path)
    out = []
    for i, v in enumerate(values):
        where = f'{path}[{i}]' if isinstance(raw, list) else path
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
            fields.fail(f'must be a finite number, got {_describe(v)}', where)
        if v < minimum:
            fields.fail(f'must be >= {minimum:g}, got {float(v)}', where)
        out.append(float(v))
    return tuple(out)


def _parse_hand(raw, path, source, duration_s):
    fields = _Fields(raw, path, source, ('stiffness_n_m', 'damping_ns_m', 'intent'))
    hand = HandImpedance(_per_axis(fields, 'stiffness_n_m'), _per_axis(fields, 'damping_ns_m'))
    intent = _Fields(fields.get('intent', {}), fields.child('intent'), source, AXES,
                     what='axis')
    waypoints = {}
    for axis in AXES:
        if axis not in intent.value:
            continue
        entries = intent.value[axis]
        apath = intent.child(axis)
        if not isinstance(entries, list) or not entries:
            raise ScenarioError(f'must be a non-empty list of waypoints, got {_describe(entries)}',
                                source=source, path=apath)
        points = []
        for j, entry in enumerate(entries):
            wp = _Fields(entry, f'{apath}[{j}]', source, ('time_s', 'position_m', 'shape'))
            t = wp.number('time_s')
            if not 0.0 <= t <= duration_s:
                wp.fail(f'must be in [0, duration_s ({duration_s})], got {t}', wp.child('time_s'))
            if points and t <= points[-1].time_s:
                wp.fail(f'must be > the previous waypoint ({points[-1].time_s}), got {t}',
                        wp.child('time_s'))
            shape = wp.string('shape', 'min_jerk')
            if shape not in _SHAPES:
                wp.fail(f"unknown shape {shape!r} (expected one of {', '.join(_SHAPES)})",
                        wp.child('shape'))
            points.append(Waypoint(t, wp.number('position_m'), shape))
        waypoints[axis] = points
    return hand, IntendedMotion(waypoints)


def _parse_mallet(raw, path, source, duration_s, dt_s):
    fields = _Fields(raw, path, source, ('mass_kg', 'contact_stiffness_n_m', 'channel', 'blows'))
    values = {}
    for key in ('mass_kg', 'contact_stiffness_n_m'):
        values[key] = fields.number(key)
        if values[key] <= 0.0:
            fields.fail(f'must be > 0, got {values[key]}', fields.child(key))
    channel = fields.string('channel', 'fy')
    if channel not in _BLOW_CHANNELS:
        fields.fail(f"unknown channel {channel!r} (expected one of {', '.join(_BLOW_CHANNELS)})",
                    fields.child('channel'))
    entries = fields.get('blows', [])
    if not isinstance(entries, list):
        fields.fail(f'must be a list of blows, got {_describe(entries)}', fields.child('blows'))
    duration = math.pi * math.sqrt(values['mass_kg'] / values['contact_stiffness_n_m'])
    blows = []
    for j, entry in enumerate(entries):
        b = _Fields(entry, f"{fields.child('blows')}[{j}]", source, ('time_s', 'speed_m_s'))
        t = b.number('time_s')
        if t < 0.0:
            b.fail(f'must be >= 0, got {t}', b.child('time_s'))
        if t + duration > duration_s + _TIME_TOL_S:
            b.fail(f'the contact ({duration:.4g} s against a fixed chisel) ends after'
                   f' duration_s ({duration_s})', b.child('time_s'))
        if blows and t < blows[-1].time_s + duration:
            b.fail(f'must be >= the previous blow + its contact time'
                   f' ({blows[-1].time_s + duration:.6g}), got {t}', b.child('time_s'))
        speed = b.number('speed_m_s')
        if speed <= 0.0:
            b.fail(f'must be > 0, got {speed}', b.child('speed_m_s'))
        blows.append(MalletBlow(t, speed))
    mallet = Mallet(values['mass_kg'], values['contact_stiffness_n_m'], blows, dt_s)
    return mallet, CHANNELS.index(channel)


def operator_from_dict(d, dt_s, source='<dict>'):
    """Build the operator of a parsed scenario document (see the module docstring).

    Parameters
    ----------
    d : dict
        ``{'scenario': {...}}`` as the file parses.
    dt_s : float
        Sample period [s].
    source : str
        Where it came from, for error messages.

    Returns
    -------
    Operator
        A :class:`ScriptedOperator` when the document has neither ``hand`` nor
        ``mallet``, else a :class:`HandOperator`.

    Raises
    ------
    ScenarioError
        The document is invalid; one line naming the field.
    """
    body = d.get('scenario') if isinstance(d, dict) else None
    if not isinstance(body, dict) or not any(k in body for k in OPERATOR_SECTIONS):
        return ScriptedOperator(Scenario.from_dict(d, source=source), dt_s)
    scripted = {k: v for k, v in body.items() if k not in OPERATOR_SECTIONS}
    rest = {k: v for k, v in d.items() if k != 'scenario'}
    scenario = Scenario.from_dict(dict(rest, scenario=scripted), source=source)
    hand, intent, mallet, axis = None, IntendedMotion({}), None, 1
    if 'hand' in body:
        hand, intent = _parse_hand(body['hand'], 'scenario.hand', source, scenario.duration_s)
    if 'mallet' in body:
        mallet, axis = _parse_mallet(body['mallet'], 'scenario.mallet', source,
                                     scenario.duration_s, dt_s)
    return HandOperator(scenario, dt_s, hand, intent, mallet, axis)


def load_operator(path_or_dict, dt_s):
    """Return the :class:`Operator` of a scenario file, a parsed document or a Scenario.

    Parameters
    ----------
    path_or_dict : str, os.PathLike, dict, Scenario or Operator
        A Scenario becomes a :class:`ScriptedOperator`; an Operator is returned as is.
    dt_s : float
        Sample period [s].

    Returns
    -------
    Operator

    Raises
    ------
    ScenarioError
        The scenario is invalid (one line naming the file and the field).
    """
    if isinstance(path_or_dict, Operator):
        return path_or_dict
    if isinstance(path_or_dict, Scenario):
        return ScriptedOperator(path_or_dict, dt_s)
    if isinstance(path_or_dict, dict):
        return operator_from_dict(path_or_dict, dt_s)
    if isinstance(path_or_dict, (str, os.PathLike)):
        document, source = _read_yaml(path_or_dict)
        return operator_from_dict(document, dt_s, source=source)
    raise TypeError(f'path_or_dict: expected a path, a dict, a Scenario or an Operator, '
                    f'got {type(path_or_dict).__name__}')
