"""Operator scenarios: what a simulated operator applies to the 6-axis force sensor.

A scenario is a time script, read from YAML, so that a new experiment needs no
code. It gives, for each sensor channel, a list of *profiles* that add up, plus
optional Gaussian sensor noise. This module is ROS-free (numpy and PyYAML only):
the ``force_sensor`` node and the in-process simulator call the same code and so
see the same numbers, bit for bit.

File format
-----------
One top-level key, ``scenario``::

    scenario:
      name: default                 # required, non-empty string
      description: free text        # optional
      duration_s: 9.0               # required, > 0
      noise:                        # optional; zero-mean Gaussian, independent per axis
        force_std_n: 0.05           # optional, >= 0, on fx fy fz (default 0)
        torque_std_nm: 0.002        # optional, >= 0, on tx ty tz (default 0)
        seed: 7                     # optional integer in [0, 2**128) (default 0)
      channels:                     # optional; any of fx fy fz (N), tx ty tz (N*m)
        fy:
          - {type: constant, start_s: 0.0, end_s: 1.0, value: 2.0}
          - {type: ramp, start_s: 1.0, end_s: 1.5, from: 2.0, to: -1.0}
          - {type: sine, start_s: 0.0, end_s: 2.0, amplitude: 1.0, frequency_hz: 0.5}
          - {type: chirp, start_s: 0.0, end_s: 5.0, amplitude: 1.0,
             f0_hz: 0.1, f1_hz: 5.0}
          - {type: blow, time_s: 5.0, peak: 80.0, width_s: 0.01}

Values (``value``, ``from``, ``to``, ``amplitude``, ``offset``, ``peak``) are in
the channel's unit: N for ``fx fy fz``, N*m for ``tx ty tz``. Each profile is
active on the half-open interval ``[start_s, end_s)`` and contributes 0 outside;
``tau = t - start_s`` is the profile's own time.

========  ==================================================  =====================
type      value on its interval                               fields (optional)
========  ==================================================  =====================
constant  ``value``                                           start_s end_s value
ramp      ``from + (to - from) * tau / (end_s - start_s)``    start_s end_s from to
sine      ``offset + amplitude * sin(2 pi f tau + phase)``    start_s end_s amplitude
                                                              frequency_hz
                                                              (phase_rad offset)
chirp     ``offset + amplitude * sin(phi(tau) + phase)``,     start_s end_s amplitude
          ``phi = 2 pi (f0 tau + (f1 - f0) tau**2 / (2 T))``, f0_hz f1_hz
          ``T = end_s - start_s`` (linear sweep f0 -> f1)     (phase_rad offset)
blow      ``peak * sin(pi (t - time_s) / width_s)`` on        time_s peak width_s
          ``[time_s, time_s + width_s)``: a mallet blow,
          a half-sine pulse whose maximum ``peak`` is at
          ``time_s + width_s / 2``
========  ==================================================  =====================

Rules, checked on load (a violation is a :class:`ScenarioError` whose one-line
message names the file and the field path, e.g.
``default.yaml: scenario.channels.fy[2].width_s: must be > 0, got -0.01``):

- unknown keys are errors at every level, so a typo never passes silently; so are
  duplicate keys in a YAML mapping (PyYAML would otherwise keep the last one);
- a ``hand`` or ``mallet`` section (an operator with the drive in the loop,
  :mod:`chisel_force_sensor.operator`) is refused here with a pointer to
  ``load_operator``, so a caller that only knows scripts never ignores a hand;
- every number must be a finite int or float (not a bool, not a string);
- ``0 <= start_s < end_s <= duration_s``; ``0 <= time_s`` and
  ``time_s + width_s <= duration_s``, ``width_s > 0``; frequencies ``>= 0``.
  Nothing is active at or after ``duration_s``.

The file is read as ROS 2 reads parameter files (:mod:`chisel_common.yaml_io`,
rcl's typing of plain scalars): ``1e-3`` and ``.5`` are numbers, not the strings
PyYAML's YAML 1.1 rules make of ``1e-3``. A relative path missing in the current
directory is looked up in the installed config (:mod:`chisel_common.paths`).

Sampling
--------
Sample ``k`` is taken at ``t_k = k * dt_s`` (float product, the same everywhere).
A run has :meth:`Scenario.num_samples` samples, the ``k`` with
``t_k < duration_s``. :meth:`Scenario.sample` also accepts ``k`` past the end,
because a node may keep running: there every profile is 0 and only the noise
remains (the operator has let go of the chisel, the sensor still reads noise).

Determinism: the value of sample ``k`` depends on ``k``, ``dt_s`` and the file
alone, never on which samples were asked for before. Samples are computed in
aligned blocks of ``BLOCK_SIZE`` samples by one vectorized function, and
:meth:`Scenario.sample` and :meth:`Scenario.samples` both use it, so
``sample(k) == samples()[k]`` holds exactly by construction (even where numpy's
SIMD and scalar code paths differ in the last bit). The noise of block ``b``
comes from ``numpy.random.Generator(Philox(key=seed, counter=b * 2**64))``, a
counter-based generator: any block is drawn directly, without drawing those
before it. The noise of sample ``k`` does not depend on ``dt_s``. Realizations are
reproducible for a given numpy version; numpy does not promise that
``Generator.standard_normal`` streams stay identical across versions (NEP 19).
"""

from collections import OrderedDict
import math
import numbers
import os
from typing import NamedTuple

import numpy as np
import yaml

from chisel_common.paths import ConfigPathError, resolve_config_path
from chisel_common.yaml_io import load_yaml

from .profiles import BlowProfile, PROFILE_TYPES

__all__ = [
    'BLOCK_SIZE', 'CHANNELS', 'Blow', 'Noise', 'Scenario', 'ScenarioError',
    'load_scenario',
]

CHANNELS = ('fx', 'fy', 'fz', 'tx', 'ty', 'tz')

#: Samples per evaluation block. Part of the noise definition: changing it changes
#: which Philox stream each sample's noise comes from.
BLOCK_SIZE = 1024

# A node steps through k in order and may look ahead a little; a few blocks are
# enough to never recompute, and bound memory for arbitrarily long runs.
_CACHED_BLOCKS = 4

# Sums like time_s + width_s carry rounding (8.99 + 0.01 != 9.0 in general); an
# end that overshoots the duration by less than this is not the user's mistake.
_TIME_TOL_S = 1e-9

# A duration/dt ratio this close to an integer n is taken as exactly n, so that
# duration 9.0 at dt 0.001 gives 9000 samples, not 9001.
_RATIO_TOL = 1e-9

_FORCE_CHANNELS = frozenset(('fx', 'fy', 'fz'))


class ScenarioError(ValueError):
    """A scenario file or mapping is invalid; ``str()`` is one line.

    Parameters
    ----------
    message : str
        What is wrong, e.g. ``'must be > 0, got -0.01'``.
    source : str, optional
        The file (or ``'<dict>'``) the scenario came from.
    path : str, optional
        The field path, e.g. ``'scenario.channels.fy[2].width_s'``.

    Attributes
    ----------
    source, path, message : str or None
        The parts, for programmatic use.
    """

    def __init__(self, message, source=None, path=None):
        self.message = message
        self.source = source
        self.path = path
        super().__init__(': '.join(p for p in (source, path, message) if p))


class Noise(NamedTuple):
    """Gaussian sensor noise of a scenario (zero mean, independent per axis and sample)."""

    force_std_n: float
    torque_std_nm: float
    seed: int


class Blow(NamedTuple):
    """One scripted mallet blow, as listed by :meth:`Scenario.blows`."""

    channel: str
    time_s: float
    peak: float
    width_s: float


# --------------------------------------------------------------------------- profiles
# Each profile evaluates on a float64 time array and returns an array of the same
# shape, 0 outside its half-open interval.


_NON_NEGATIVE_FIELDS = frozenset(('start_s', 'time_s', 'frequency_hz', 'f0_hz', 'f1_hz'))


# --------------------------------------------------------------------------- YAML
def _read_yaml(path):
    # A relative path missing here is looked up in the installed config
    # (chisel_common.paths); the source named in errors is the file read.
    try:
        source = os.fspath(resolve_config_path(path))
    except ConfigPathError as e:
        raise ScenarioError('cannot read scenario file: no such file; looked in: '
                            + ', '.join(e.looked), source=os.fspath(path)) from None
    try:
        with open(source, encoding='utf-8') as f:
            return load_yaml(f), source
    except OSError as e:
        raise ScenarioError(f'cannot read scenario file: {e.strerror or e}',
                            source=source) from None
    except UnicodeDecodeError as e:
        raise ScenarioError(f'not a UTF-8 text file ({e.reason})', source=source) from None
    except yaml.YAMLError as e:
        mark = getattr(e, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        problem = getattr(e, 'problem', None) or str(e).splitlines()[0]
        raise ScenarioError(f'not valid YAML: {problem}{where}', source=source) from None


# --------------------------------------------------------------------------- validation
class _Fields:
    """Read the fields of one mapping, naming ``path.key`` in every error."""

    def __init__(self, value, path, source, allowed, what='key'):
        self.path = path
        self.source = source
        if not isinstance(value, dict):
            self.fail(f'must be a mapping, got {_describe(value)}')
        unknown = [k for k in value if k not in allowed]
        if unknown:
            key = unknown[0]
            expected = ', '.join(allowed)
            self.fail(f'unknown {what} (expected one of {expected})', _join(path, key))
        self.value = value

    def fail(self, message, path=None):
        raise ScenarioError(message, source=self.source,
                            path=self.path if path is None else path)

    def child(self, key):
        return _join(self.path, key)

    def get(self, key, default):
        return self.value.get(key, default)

    def require(self, key):
        if key not in self.value:
            self.fail('missing required field', self.child(key))
        return self.value[key]

    def number(self, key, default=None):
        """Return a finite float; ``default=None`` means the field is required."""
        if default is None:
            raw = self.require(key)
        else:
            raw = self.value.get(key, default)
        if isinstance(raw, bool) or not isinstance(raw, numbers.Real):
            self.fail(f'must be a number, got {_describe(raw)}', self.child(key))
        x = float(raw)
        if not math.isfinite(x):
            self.fail(f'must be finite, got {x}', self.child(key))
        return x

    def string(self, key, default=None):
        raw = self.require(key) if default is None else self.value.get(key, default)
        if not isinstance(raw, str):
            self.fail(f'must be a string, got {_describe(raw)}', self.child(key))
        return raw


def _join(path, key):
    return f'{path}.{key}' if path else str(key)


def _describe(value):
    if value is None:
        return 'nothing (null)'
    if isinstance(value, (dict, list)):
        return f'a {type(value).__name__}'
    return repr(value)


def _parse_profile(raw, path, source, duration_s):
    if not isinstance(raw, dict):
        raise ScenarioError(f'must be a profile mapping, got {_describe(raw)}',
                            source=source, path=path)
    if 'type' not in raw:
        raise ScenarioError('missing required field', source=source, path=f'{path}.type')
    kind = raw['type']
    if not isinstance(kind, str) or kind not in PROFILE_TYPES:
        expected = ', '.join(sorted(PROFILE_TYPES))
        raise ScenarioError(f'unknown profile type {kind!r} (expected one of {expected})',
                            source=source, path=f'{path}.type')
    cls, required, optional = PROFILE_TYPES[kind]
    fields = _Fields(raw, path, source, ('type',) + required + tuple(optional))
    values = {key: fields.number(key) for key in required}
    values.update({key: fields.number(key, default) for key, default in optional.items()})

    for key in values:  # file-format order, so the first offending field is reported
        if key in _NON_NEGATIVE_FIELDS and values[key] < 0.0:
            fields.fail(f'must be >= 0, got {values[key]}', fields.child(key))
    if 'end_s' in values:
        if values['end_s'] <= values['start_s']:
            fields.fail(f"must be > start_s ({values['start_s']}), got {values['end_s']}",
                        fields.child('end_s'))
        if values['end_s'] > duration_s:
            fields.fail(f"must be <= duration_s ({duration_s}), got {values['end_s']}",
                        fields.child('end_s'))
    else:  # blow
        width_s = values['width_s']
        if width_s <= 0.0:
            fields.fail(f'must be > 0, got {width_s}', fields.child('width_s'))
        end_s = values['time_s'] + width_s
        if end_s > duration_s + _TIME_TOL_S:
            fields.fail(f'blow ends at time_s + width_s = {end_s}, after duration_s '
                        f'({duration_s})', fields.child('width_s'))
    if 'from' in values:
        values['from_'] = values.pop('from')
    return cls(**values)


# --------------------------------------------------------------------------- scenario
class Scenario:
    """A validated operator scenario; evaluates the 6-axis sensor signal per sample.

    Build one with :meth:`from_yaml`, :meth:`from_dict` or :func:`load_scenario`
    (the constructor is internal). Instances are immutable apart from a small cache
    of evaluated blocks used by :meth:`sample`; that cache is not locked, so share
    one instance between threads only if they do not sample concurrently.
    """

    def __init__(self, *, name, description, duration_s, noise, profiles, source):
        self._name = name
        self._description = description
        self._duration_s = duration_s
        self._noise = noise
        self._profiles = profiles  # tuple of (column index, profile), file order
        self._source = source
        std = [noise.force_std_n if c in _FORCE_CHANNELS else noise.torque_std_nm
               for c in CHANNELS]
        self._noise_std = np.array(std) if any(std) else None
        self._cache = OrderedDict()
        self._kept = {}  # (dt_s, block) -> values, from prefetch(): never evicted

    # ---------------------------------------------------------------- construction
    @classmethod
    def from_yaml(cls, path):
        """Load and validate a scenario file.

        Parameters
        ----------
        path : str or os.PathLike
            The YAML file (format in the module docstring).

        Returns
        -------
        Scenario

        Raises
        ------
        ScenarioError
            The file cannot be read, is not YAML, or is not a valid scenario; the
            message names the file and the offending field.
        """
        document, source = _read_yaml(path)
        return cls.from_dict(document, source=source)

    @classmethod
    def from_dict(cls, d, source='<dict>'):
        """Validate a scenario given as the parsed document.

        Parameters
        ----------
        d : dict
            The whole document, ``{'scenario': {...}}``, as the file would parse.
        source : str
            Where it came from, used in error messages.

        Returns
        -------
        Scenario

        Raises
        ------
        ScenarioError
            ``d`` is not a valid scenario; the message names the field path.
        """
        if not isinstance(d, dict):
            raise ScenarioError(f"must be a mapping with the key 'scenario', got {_describe(d)}",
                                source=source, path='document')
        top = _Fields(d, '', source, ('scenario',))
        top.require('scenario')
        for key in ('hand', 'mallet'):
            if isinstance(top.get('scenario', None), dict) and key in d['scenario']:
                raise ScenarioError(
                    'a hand or mallet operator depends on the drive state; load it with'
                    ' chisel_force_sensor.operator.load_operator', source=source,
                    path=f'scenario.{key}')
        sc = _Fields(top.get('scenario', None), 'scenario', source,
                     ('name', 'description', 'duration_s', 'noise', 'channels'))
        name = sc.string('name')
        if not name.strip():
            sc.fail('must not be empty', sc.child('name'))
        description = sc.string('description', '')
        duration_s = sc.number('duration_s')
        if duration_s <= 0.0:
            sc.fail(f'must be > 0, got {duration_s}', sc.child('duration_s'))
        noise = cls._parse_noise(sc.get('noise', {}), sc.child('noise'), source)

        channels = sc.get('channels', {})
        ch = _Fields(channels, sc.child('channels'), source, CHANNELS, what='channel')
        profiles = []
        for column, channel in enumerate(CHANNELS):
            if channel not in ch.value:
                continue
            entries = ch.value[channel]
            path = ch.child(channel)
            if not isinstance(entries, list):
                raise ScenarioError(f'must be a list of profiles, got {_describe(entries)}',
                                    source=source, path=path)
            for i, raw in enumerate(entries):
                profiles.append(
                    (column, _parse_profile(raw, f'{path}[{i}]', source, duration_s)))
        return cls(name=name, description=description, duration_s=duration_s,
                   noise=noise, profiles=tuple(profiles), source=source)

    @staticmethod
    def _parse_noise(raw, path, source):
        fields = _Fields(raw, path, source, ('force_std_n', 'torque_std_nm', 'seed'))
        stds = {}
        for key in ('force_std_n', 'torque_std_nm'):
            stds[key] = fields.number(key, 0.0)
            if stds[key] < 0.0:
                fields.fail(f'must be >= 0, got {stds[key]}', fields.child(key))
        seed = fields.get('seed', 0)
        if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
            fields.fail(f'must be an integer, got {_describe(seed)}', fields.child('seed'))
        if not 0 <= seed < 2 ** 128:  # the Philox key is 128 bits
            fields.fail(f'must be in [0, 2**128), got {seed}', fields.child('seed'))
        return Noise(stds['force_std_n'], stds['torque_std_nm'], int(seed))

    # ---------------------------------------------------------------- properties
    @property
    def name(self):
        """str: The scenario's name."""
        return self._name

    @property
    def description(self):
        """str: Free-text description (may be empty)."""
        return self._description

    @property
    def duration_s(self):
        """float: Length of the run [s]."""
        return self._duration_s

    @property
    def noise(self):
        """Noise: Sensor noise standard deviations and seed (zeros if none)."""
        return self._noise

    @property
    def source(self):
        """str: The file it was read from, or the ``source`` given to :meth:`from_dict`."""
        return self._source

    def __repr__(self):
        return (f'Scenario(name={self._name!r}, duration_s={self._duration_s!r}, '
                f'source={self._source!r})')

    # ---------------------------------------------------------------- sampling
    def num_samples(self, dt_s):
        """Return the number of samples ``k`` with ``k * dt_s < duration_s``.

        Parameters
        ----------
        dt_s : float
            Sample period [s], > 0.

        Returns
        -------
        int
            ``round(duration_s / dt_s)`` when the ratio is an integer up to rounding
            (9.0 s at 1 ms gives 9000), otherwise ``ceil(duration_s / dt_s)``.
        """
        ratio = self._duration_s / _check_dt(dt_s)
        n = round(ratio)
        if abs(ratio - n) > _RATIO_TOL * max(1.0, ratio):
            n = math.ceil(ratio)
        return max(1, int(n))  # t_0 = 0 < duration_s: sample 0 always exists

    def sample(self, k, dt_s):
        """Return sensor sample ``k``: the wrench at ``t_k = k * dt_s`` plus noise ``k``.

        Parameters
        ----------
        k : int
            Sample index, >= 0. Past the end of the run the profiles are 0 and only
            noise remains.
        dt_s : float
            Sample period [s], > 0.

        Returns
        -------
        numpy.ndarray
            Shape ``(6,)``, ordered as :data:`CHANNELS` (N, N*m). Equal, bit for
            bit, to ``samples(dt_s)[k]``, whatever was sampled before.
        """
        values, row = self._block_row(k, dt_s)
        return values[row].copy()

    def sample_list(self, k, dt_s):
        """Return :meth:`sample` as a list of six floats (the realtime node's step).

        The same values; one conversion from the kept block instead of a copy
        that the node would convert again.
        """
        values, row = self._block_row(k, dt_s)
        return values[row].tolist()

    def _block_row(self, k, dt_s):
        """Return ``(the block's values, the row)`` of sample ``k``, evaluating the block."""
        if isinstance(k, (bool, np.bool_)) or not isinstance(k, numbers.Integral):
            raise TypeError(f'k: must be an integer sample index, got {k!r}')
        k = int(k)
        if k < 0:
            raise ValueError(f'k: must be >= 0, got {k}')
        dt_s = _check_dt(dt_s)
        block, row = divmod(k, BLOCK_SIZE)
        key = (dt_s, block)
        values = self._kept.get(key)
        if values is not None:
            return values, row
        values = self._cache.get(key)
        if values is None:
            values = self._evaluate_block(block, dt_s)
            self._cache[key] = values
            if len(self._cache) > _CACHED_BLOCKS:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(key)
        return values, row

    def prefetch(self, dt_s, n):
        """Evaluate the blocks of samples ``0 .. n - 1`` now and keep them.

        For a node that samples in realtime: :meth:`sample` evaluates a block
        at its first sample, one call of about 0.5 ms every ``BLOCK_SIZE``
        samples inside a control period (at 2 kHz, 1-3 late ticks each time:
        docs/results.md, "When the late ticks come"). Kept blocks take
        ``BLOCK_SIZE * 48`` bytes each (49 KB); the values are the same
        (:meth:`sample` reads them from the same ``_evaluate_block``).

        Parameters
        ----------
        dt_s : float
            Sample period [s], > 0.
        n : int
            Samples to cover, >= 0.
        """
        dt_s = _check_dt(dt_s)
        for block in range(-(-int(n) // BLOCK_SIZE)):
            key = (dt_s, block)
            if key not in self._kept:
                self._kept[key] = self._evaluate_block(block, dt_s)

    def samples(self, dt_s):
        """Return the whole run, samples ``0 .. num_samples(dt_s) - 1``.

        Parameters
        ----------
        dt_s : float
            Sample period [s], > 0.

        Returns
        -------
        numpy.ndarray
            Shape ``(num_samples(dt_s), 6)``; row ``k`` is ``sample(k, dt_s)``.
        """
        dt_s = _check_dt(dt_s)
        n = self.num_samples(dt_s)
        blocks = [self._evaluate_block(b, dt_s) for b in range(-(-n // BLOCK_SIZE))]
        return np.concatenate(blocks)[:n]

    def _evaluate_block(self, block, dt_s):
        # The single place where values are computed: sample() and samples() must
        # agree bit for bit, so neither has its own arithmetic.
        k0 = block * BLOCK_SIZE
        t = np.arange(k0, k0 + BLOCK_SIZE, dtype=np.float64) * dt_s
        out = np.zeros((BLOCK_SIZE, len(CHANNELS)))
        for column, profile in self._profiles:
            out[:, column] += profile.evaluate(t)
        if self._noise_std is not None:
            # Counter-based: block b's stream starts at counter b * 2**64, so any
            # block is drawn directly and streams of different blocks never overlap.
            bits = np.random.Philox(key=self._noise.seed, counter=block << 64)
            z = np.random.Generator(bits).standard_normal((BLOCK_SIZE, len(CHANNELS)))
            out += z * self._noise_std
        return out

    # ---------------------------------------------------------------- analysis
    def blows(self):
        """Return the scripted mallet blows, in time order.

        Returns
        -------
        list of Blow
            ``(channel, time_s, peak, width_s)`` per ``blow`` profile.
        """
        found = [Blow(CHANNELS[column], p.time_s, p.peak, p.width_s)
                 for column, p in self._profiles if isinstance(p, BlowProfile)]
        return sorted(found, key=lambda b: (b.time_s, CHANNELS.index(b.channel)))


def _check_dt(dt_s):
    if isinstance(dt_s, bool) or not isinstance(dt_s, numbers.Real):
        raise TypeError(f'dt_s: must be a number, got {dt_s!r}')
    dt_s = float(dt_s)
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f'dt_s: must be finite and > 0, got {dt_s}')
    return dt_s


def load_scenario(path_or_dict):
    """Return a :class:`Scenario` from a file path, a parsed document, or a Scenario.

    Parameters
    ----------
    path_or_dict : str, os.PathLike, dict or Scenario
        A YAML file, a document ``{'scenario': {...}}``, or an existing scenario
        (returned as is).

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        The scenario is invalid (see :meth:`Scenario.from_yaml`).
    TypeError
        ``path_or_dict`` is none of the accepted types.
    """
    if isinstance(path_or_dict, Scenario):
        return path_or_dict
    if isinstance(path_or_dict, dict):
        return Scenario.from_dict(path_or_dict)
    if isinstance(path_or_dict, (str, os.PathLike)):
        return Scenario.from_yaml(path_or_dict)
    raise TypeError(f'path_or_dict: expected a path, a dict or a Scenario, '
                    f'got {type(path_or_dict).__name__}')
