"""Independent references for testing discrete blocks (numpy only).

A discrete block driven by a held (zero-order-hold) input must equal the
continuous block driven by that piecewise-constant input at every sample
instant. For an LTI block the latter is a superposition of shifted analytic
step responses, which is what :func:`held_input_response` computes; it shares
no code with the discretization under test.
"""

import numpy as np

__all__ = ['held_input_response']


def held_input_response(step_response, inputs, dt_s):
    """Continuous response at ``t_k = k dt`` to an input held over each period.

    Parameters
    ----------
    step_response : callable
        ``s(t)``: the analytic unit-step response from rest, vectorized, with
        ``s(t) = 0`` for ``t <= 0``.
    inputs : array_like, shape (N,)
        Input value held on ``[t_j, t_{j+1})``.
    dt_s : float

    Returns
    -------
    numpy.ndarray, shape (N,)
        ``y(t_k) = sum_j (u_j - u_{j-1}) s(t_k - t_j)``, ``u_{-1} = 0``.
    """
    u = np.asarray(inputs, dtype=float)
    n = u.size
    jumps = np.diff(u, prepend=0.0)
    k = np.arange(n)
    lags = (k[:, None] - k[None, :]) * dt_s
    s = np.where(lags > 0.0, step_response(np.maximum(lags, 0.0)), 0.0)
    return s @ jumps
