"""Helpers of the test suites: independent references, and a DDS domain of their own.

A discrete block driven by a held (zero-order-hold) input must equal the
continuous block driven by that piecewise-constant input at every sample
instant. For an LTI block the latter is a superposition of shifted analytic
step responses, which is what :func:`held_input_response` computes; it shares
no code with the discretization under test.

Test sessions that talk DDS must not hear each other: ``colcon test`` runs two
packages' suites at once, and two people (or a fresh clone and a hand-run test)
may run suites side by side on one machine. :func:`claim_dds_domain` gives the
calling process a ``ROS_DOMAIN_ID`` no other claiming process holds.
"""

import fcntl
import os
from pathlib import Path
import random
import tempfile

import numpy as np

__all__ = ['claim_dds_domain', 'held_input_response']

# (domain, open lock file descriptor) of this process, once claimed.
_CLAIMED = []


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


def claim_dds_domain(first=100, last=199, lock_dir=None):
    """Give this process a DDS domain in ``first..last`` that no other claimer holds.

    Each domain is a lock file in ``lock_dir`` (default
    ``<tmp>/chisel-dds-domains``); the process takes the first free one in a
    random order with ``flock`` and keeps it until it exits (the kernel
    releases it then, also on SIGKILL). It sets ``ROS_DOMAIN_ID`` and
    ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` in ``os.environ``, so every
    node and child process the session starts uses it. A second call returns
    the domain already held.

    Raises
    ------
    RuntimeError
        If every domain of the range is held.
    """
    if _CLAIMED:
        return _CLAIMED[0][0]
    directory = Path(lock_dir or Path(tempfile.gettempdir()) / 'chisel-dds-domains')
    directory.mkdir(parents=True, exist_ok=True)
    domains = list(range(first, last + 1))
    random.shuffle(domains)
    for domain in domains:
        fd = os.open(directory / f'{domain}.lock', os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        _CLAIMED.append((domain, fd))
        os.environ['ROS_DOMAIN_ID'] = str(domain)
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        return domain
    raise RuntimeError(f'no free DDS domain in {first}-{last}: every lock in {directory}'
                       ' is held')
