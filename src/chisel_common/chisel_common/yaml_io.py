"""One YAML reader for parameter files and scenarios, typed as rcl types parameters.

A node reads ``--params-file`` with rcl's C parser (``rcl_yaml_param_parser``),
which does not follow YAML 1.1's implicit types: it decides the type of every
plain (unquoted) scalar itself, in this order (``get_value`` in its
``parse.c``):

1. bool: ``true True TRUE yes Yes YES on On ON y Y`` and the ``false``
   spellings ``false False FALSE no No NO off Off OFF n N``;
2. integer: what C ``strtol(text, &end, 0)`` reads whole and in range, so
   ``42``, ``-7``, ``+3``, ``0x1A`` (hex) and ``010`` (octal, 8);
3. double: what C ``strtod`` reads whole without overflow, plus YAML's
   ``.inf``/``.nan`` spellings: ``1e-3``, ``-1E-3``, ``1.2e4``, ``.5``, ``1.``,
   ``inf``, ``nan``, hexadecimal floats;
4. anything else, and every quoted scalar, is a string (``null`` and ``~``
   included).

PyYAML's ``safe_load`` reads ``1e-3`` as a string and ``010`` as 8 but ``y`` as a
string; :class:`RclLoader` reads every plain scalar as rcl does, so ``chisel
sim`` and ``chisel graph`` see the numbers the nodes see, and a scenario reads
the same way. Two things differ on purpose: an empty value is ``None`` (rcl
rejects it; here the validators do, naming the field), and a key given twice
in one mapping is an error (rcl and PyYAML keep the last one silently). Plain
mapping keys stay strings (``on:`` is the key ``'on'``), as rcl reads names.
"""

import math
import re
import sys

import yaml

__all__ = ['RclLoader', 'load_yaml', 'rcl_scalar']

_TRUE = frozenset('true True TRUE yes Yes YES on On ON y Y'.split())
_FALSE = frozenset('false False FALSE no No NO off Off OFF n N'.split())
# strtol with base 0: optional sign, then hex (0x), octal (leading 0) or decimal.
_INT_RE = re.compile(r'([+-]?)(?:0[xX]([0-9a-fA-F]+)|(0[0-7]*)|([1-9][0-9]*))')
_DECIMAL_RE = re.compile(r'[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?')
_HEX_FLOAT_RE = re.compile(
    r'[+-]?0[xX](?:[0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)(?:[pP][+-]?[0-9]+)?')
_INF_NAN_RE = re.compile(r'[+-]?(?:inf(?:inity)?|nan(?:\([0-9a-zA-Z_]*\))?)', re.IGNORECASE)
_YAML_INF_NAN = {'.nan': math.nan, '.NaN': math.nan, '.NAN': math.nan}
for _spelling in ('.inf', '.Inf', '.INF'):
    for _sign, _value in (('', math.inf), ('+', math.inf), ('-', -math.inf)):
        _YAML_INF_NAN[_sign + _spelling] = _value
_INT64 = (-2**63, 2**63 - 1)


def _int(text):
    match = _INT_RE.fullmatch(text)
    if match is None:
        return None
    sign, hex_digits, octal, decimal = match.groups()
    if hex_digits is not None:
        value = int(hex_digits, 16)
    elif octal is not None:
        value = int(octal, 8)
    else:
        value = int(decimal)
    value = -value if sign == '-' else value
    return value if _INT64[0] <= value <= _INT64[1] else None  # strtol: ERANGE


def _float(text):
    if text in _YAML_INF_NAN:
        return _YAML_INF_NAN[text]
    if _INF_NAN_RE.fullmatch(text):
        return float(text.split('(')[0])
    if _DECIMAL_RE.fullmatch(text):
        value = float(text)
    elif _HEX_FLOAT_RE.fullmatch(text):
        value = float.fromhex(text)
    else:
        return None
    mantissa = text.lower().split('p' if 'x' in text.lower() else 'e')[0]
    if math.isinf(value) or (value == 0.0 and mantissa.strip('+-0x.')) or (
            0.0 < abs(value) < sys.float_info.min):
        return None  # strtod: ERANGE on overflow and on underflow (zero or subnormal)
    return value


def rcl_scalar(text):
    """Return the value rcl's parameter parser gives a plain (unquoted) scalar.

    Parameters
    ----------
    text : str
        The scalar as written, e.g. ``'1e-3'``.

    Returns
    -------
    bool, int, float or str
        By rcl's order: bool spellings, then ``strtol``, then ``strtod``, else
        the text itself.
    """
    if text in _TRUE:
        return True
    if text in _FALSE:
        return False
    for convert in (_int, _float):
        value = convert(text)
        if value is not None:
            return value
    return text


_RCL_TAG = 'tag:chisel,2024:rcl-scalar'


class RclLoader(yaml.SafeLoader):
    """PyYAML safe loader typing plain scalars as rcl does; duplicate keys are errors."""

    def resolve(self, kind, value, implicit):
        """Tag every plain scalar for :func:`rcl_scalar`; an empty one means null."""
        if kind is yaml.ScalarNode and implicit[0] and value != '<<':
            return 'tag:yaml.org,2002:null' if value == '' else _RCL_TAG
        return super().resolve(kind, value, implicit)

    def construct_mapping(self, node, deep=False):
        """Build a mapping with string keys (as rcl reads them); refuse a repeated key."""
        seen = set()
        for key_node, _ in node.value:
            if key_node.tag == 'tag:yaml.org,2002:merge':
                continue
            if key_node.tag == _RCL_TAG:
                key_node.tag = 'tag:yaml.org,2002:str'
            key = self.construct_object(key_node, deep=deep)
            try:
                duplicate = key in seen
            except TypeError:
                continue  # unhashable key: the base class reports it properly
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    None, None, f'duplicate key {key!r}', key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


RclLoader.add_constructor(_RCL_TAG, lambda loader, node: rcl_scalar(loader.construct_scalar(node)))


def load_yaml(stream):
    """Parse one YAML document (text or open file) with :class:`RclLoader`.

    Raises
    ------
    yaml.YAMLError
        If it is not valid YAML or a mapping repeats a key.
    """
    return yaml.load(stream, Loader=RclLoader)  # noqa: S506 - RclLoader is a SafeLoader
