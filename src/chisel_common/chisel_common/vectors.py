"""Per-axis values as plain Python floats.

The cores keep their per-axis states as lists of Python floats and loop over
the (three) axes: on 3-element data, scalar arithmetic is several times faster
than numpy, whose per-call overhead dominates at that size, and the cores run
at 1 kHz inside the nodes. Public attributes still return numpy arrays.
"""

import numpy as np

__all__ = ['as_floats', 'array_view']


def as_floats(value, n):
    """``value`` (a scalar or a length-``n`` sequence) as a list of ``n`` floats.

    Raises
    ------
    ValueError
        If a sequence does not hold 1 or ``n`` values.
    """
    if isinstance(value, (int, float)):
        return [float(value)] * n
    if isinstance(value, np.ndarray):
        values = value.astype(float, copy=False).reshape(-1).tolist()
    else:
        values = [float(v) for v in value]
    if len(values) == 1:
        return values * n
    if len(values) != n:
        raise ValueError(f'expected {n} values (one per axis), got {len(values)}')
    return values


def array_view(attr, doc):
    """Make a property showing the float list ``self.<attr>`` as a numpy array.

    Reading returns a copy as ``numpy.ndarray``; assigning accepts a scalar or
    a sequence and stores ``self._n`` floats. The owner sets ``self._n`` (the
    number of axes or channels) before the first assignment.
    """
    def get(self):
        return np.array(getattr(self, attr))

    def put(self, value):
        setattr(self, attr, as_floats(value, self._n))

    return property(get, put, doc=doc)
