"""Exact zero-order-hold discretization of linear time-invariant blocks.

Every linear block of the force display (drive, low-pass filter, virtual model,
phase lead) is advanced as ``s[k+1] = Phi @ s[k] + Gamma @ u[k]`` where ``(Phi,
Gamma)`` is the exact ZOH equivalent of ``ds/dt = A s + B u`` (docs/design.md,
"Discretization and the cycle"). The matrix exponential is SciPy's
(``scipy.linalg.expm``, Pade approximation with scaling and squaring), computed
once per ``(A, B, dt)`` in a process and reused.
"""

import numpy as np
from scipy.linalg import expm

__all__ = ['zoh_discretize', 'first_order_zoh']

# The exponentials already computed, by (A, B, dt): every core built from the
# same parameters (an evaluation builds thousands) reuses them; callers get copies.
_EXPM_CACHE = {}
_EXPM_CACHE_SIZE = 512


def zoh_discretize(a, b, dt_s):
    """Return the exact zero-order-hold equivalent ``(Phi, Gamma)``.

    Parameters
    ----------
    a : array_like, shape (n, n)
        Continuous state matrix.
    b : array_like, shape (n, m)
        Continuous input matrix.
    dt_s : float
        Sample period in seconds, > 0.

    Returns
    -------
    phi : numpy.ndarray, shape (n, n)
        ``exp(A dt)``.
    gamma : numpy.ndarray, shape (n, m)
        ``integral_0^dt exp(A t) dt B``.
    """
    if not dt_s > 0.0:
        raise ValueError(f'zoh_discretize: dt_s must be > 0, got {dt_s}')
    a = np.atleast_2d(np.asarray(a, dtype=float))
    b = np.asarray(b, dtype=float)
    if b.ndim == 1:
        b = b.reshape(-1, 1)
    n, m = a.shape[0], b.shape[1]
    if a.shape != (n, n):
        raise ValueError(f'zoh_discretize: a must be a square matrix, got shape {a.shape}')
    if b.shape[0] != n:
        raise ValueError(f'zoh_discretize: b must have {n} rows, got {b.shape[0]}')
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError('zoh_discretize: a and b must be finite')
    key = (a.tobytes(), b.tobytes(), n, m, float(dt_s))
    e = _EXPM_CACHE.get(key)
    if e is None:
        # Van Loan: exp([[A, B], [0, 0]] dt) = [[Phi, Gamma], [0, I]].
        block = np.zeros((n + m, n + m))
        block[:n, :n] = a
        block[:n, n:] = b
        e = expm(block * dt_s)
        if len(_EXPM_CACHE) >= _EXPM_CACHE_SIZE:
            _EXPM_CACHE.pop(next(iter(_EXPM_CACHE)))
        _EXPM_CACHE[key] = e
    return e[:n, :n].copy(), e[:n, n:].copy()


def first_order_zoh(time_constant_s, dt_s):
    """Return ``(a, 1 - a)`` for ``T dy/dt = -y + u`` held over ``dt_s``.

    ``y[k+1] = a*y[k] + (1 - a)*u[k]`` with ``a = exp(-dt/T)``; ``1 - a`` is
    computed with ``expm1`` so it keeps full precision when ``dt << T``.
    Works elementwise on arrays.
    """
    ratio = np.asarray(dt_s, dtype=float) / np.asarray(time_constant_s, dtype=float)
    one_minus_a = -np.expm1(-ratio)
    return 1.0 - one_minus_a, one_minus_a
