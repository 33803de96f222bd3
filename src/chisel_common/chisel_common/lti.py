"""Exact zero-order-hold discretization of linear time-invariant blocks.

Every linear block of the force display (drive, low-pass filter, virtual model,
phase lead) is advanced as ``s[k+1] = Phi @ s[k] + Gamma @ u[k]`` where ``(Phi,
Gamma)`` is the exact ZOH equivalent of ``ds/dt = A s + B u`` (SPEC section 2).
This module is numpy-only so the cores stay free of ROS and SciPy.
"""

import numpy as np

__all__ = ['expm', 'zoh_discretize', 'first_order_zoh']


def expm(a):
    """Matrix exponential by scaling and squaring of a Taylor series.

    Parameters
    ----------
    a : array_like, shape (n, n)
        Square matrix.

    Returns
    -------
    numpy.ndarray
        ``exp(a)``.

    Notes
    -----
    The matrix is scaled by ``2**-s`` until its 1-norm is below 0.5; there 20
    Taylor terms leave a truncation error below 1e-25 relative, far under
    double precision, and the squarings are exact to rounding. The blocks here
    have ``norm(A*dt)`` well below 1, so ``s`` is 0 or a few.
    """
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f'expm: a must be a square matrix, got shape {a.shape}')
    if not np.all(np.isfinite(a)):
        raise ValueError('expm: a must be finite')
    norm = np.linalg.norm(a, 1)
    squarings = 0 if norm <= 0.5 else int(np.ceil(np.log2(norm / 0.5)))
    scaled = a / (2.0 ** squarings)
    result = np.eye(a.shape[0])
    term = np.eye(a.shape[0])
    for i in range(1, 21):
        term = term @ scaled / i
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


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
    if b.shape[0] != n:
        raise ValueError(f'zoh_discretize: b must have {n} rows, got {b.shape[0]}')
    # Van Loan: exp([[A, B], [0, 0]] dt) = [[Phi, Gamma], [0, I]].
    block = np.zeros((n + m, n + m))
    block[:n, :n] = a
    block[:n, n:] = b
    e = expm(block * dt_s)
    return e[:n, :n], e[:n, n:]


def first_order_zoh(time_constant_s, dt_s):
    """Return ``(a, 1 - a)`` for ``T dy/dt = -y + u`` held over ``dt_s``.

    ``y[k+1] = a*y[k] + (1 - a)*u[k]`` with ``a = exp(-dt/T)``; ``1 - a`` is
    computed with ``expm1`` so it keeps full precision when ``dt << T``.
    Works elementwise on arrays.
    """
    ratio = np.asarray(dt_s, dtype=float) / np.asarray(time_constant_s, dtype=float)
    one_minus_a = -np.expm1(-ratio)
    return 1.0 - one_minus_a, one_minus_a
