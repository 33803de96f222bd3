"""The hand operator compiled with the cycle: a closed-loop run wholly in numba.

:class:`~chisel_force_sensor.operator.HandOperator` samples the hand impedance
and the mallet from the drive state of each cycle, so its samples cannot be
taken up front. What depends on time alone — the scripted part
(``Scenario.samples``, bit for bit its ``sample``) and the intended motion
(:meth:`~chisel_force_sensor.hand.IntendedMotion.evaluate_many`, bit for bit
its ``evaluate``) — is computed here as arrays before the loop; what depends on
the drive — ``K_h (x_int - x_d) + B_h (v_int - v_d)`` and the mallet's contact
(docs/operators.md) — is :func:`_hand_sample` inside the compiled loop, the
same operations in the same order as ``HandOperator.sample``, ``Mallet.force``
and ``hand._contact``. Equal to the Python operator to 1e-12
(src/chisel_analysis/test/test_compiled.py); the libm of numba's ``hypot``,
``atan2``, ``sin`` and ``cos`` may differ from CPython's in the last bit.

numba is imported through :mod:`chisel_common.jit` (optional, heavy);
:func:`ensure_compiled` compiles this loop (or loads numba's cache) the first
time a hand operator runs, before its loop starts.
"""

import math

import numpy as np

from chisel_common import jit
from chisel_force_sensor.hand import AXES
from chisel_force_sensor.operator import HandOperator

from . import compiled

__all__ = ['supports', 'PackedHand', 'pack_hand', 'ensure_compiled']


def supports(operator):
    """Return True when ``operator`` is a hand operator this module runs."""
    return type(operator) is HandOperator


class PackedHand:
    """The arrays of one hand operator's run, the compiled loop's inputs.

    Attributes
    ----------
    open : numpy.ndarray, shape (n, 6)
        The scripted part of every sample (intent force, noise).
    x_int, v_int : numpy.ndarray, shape (n, 3)
        Intended position and velocity per axis x y z (zero where an axis has
        no intent: the grab position is used there).
    hp : numpy.ndarray, shape (12,)
        ``has hand, K_h (3), B_h (3), has intent (3), mallet axis, has mallet``.
    mp : numpy.ndarray, shape (3,)
        Mallet ``k_c``, ``w = sqrt(k_c / m_m)``, its period ``dt``.
    blow_t, blow_v : numpy.ndarray
        Blow start times [s] and mallet speeds [m/s].
    state : numpy.ndarray, shape (8,)
        ``next blow, active, mallet x, mallet v, grabbed, grab x y z``.
    """

    def __init__(self, n):
        self.open = np.zeros((n, 6))
        self.x_int = np.zeros((n, len(AXES)))
        self.v_int = np.zeros((n, len(AXES)))
        self.hp = np.zeros(12)
        self.mp = np.zeros(3)
        self.blow_t = np.zeros(0)
        self.blow_v = np.zeros(0)
        self.state = np.zeros(8)


def pack_hand(operator, n, dt_s):
    """Return the :class:`PackedHand` of ``operator`` (just reset) for ``n`` cycles.

    ``dt_s`` is the loop's period: sample ``k`` is taken at ``t = k dt_s`` as
    :meth:`Simulation.run` takes it.
    """
    h = PackedHand(n)
    h.open[:] = operator.scenario.samples(operator.dt_s)[:n]
    t = np.arange(n, dtype=np.float64) * dt_s
    hand, intent, mallet = operator.hand, operator.intent, operator.mallet
    if hand is not None:
        h.hp[0] = 1.0
        h.hp[1:4] = hand.stiffness_n_m
        h.hp[4:7] = hand.damping_ns_m
        for i in range(len(AXES)):
            if intent.has_axis(i):
                h.hp[7 + i] = 1.0
                h.x_int[:, i], h.v_int[:, i] = intent.evaluate_many(i, t)
    h.hp[10] = operator.mallet_axis
    if mallet is not None:
        h.hp[11] = 1.0
        h.mp[:] = mallet.contact_stiffness_n_m, mallet.omega_rad_s, mallet.dt_s
        h.blow_t = np.array([b.time_s for b in mallet.blows], dtype=float)
        h.blow_v = np.array([b.speed_m_s for b in mallet.blows], dtype=float)
    return h


# ---------------------------------------------------------------- the kernels
def _contact(delta, rate, tau, w):
    """``hand._contact``: the compression ``(delta, rate)`` advanced by ``tau``."""
    if tau <= 0.0:
        return delta, rate
    if delta < 0.0 or (delta == 0.0 and rate <= 0.0):
        return delta + rate * tau, rate
    amplitude = math.hypot(delta, rate / w)
    phi = math.atan2(delta, rate / w)
    t_end = (math.pi - phi) / w
    if tau < t_end:
        c, s = math.cos(w * tau), math.sin(w * tau)
        return delta * c + rate / w * s, -delta * w * s + rate * c
    release = -amplitude * w
    return release * (tau - t_end), release


def _mallet_force(t, xc, vc, state, mp, blow_t, blow_v):
    """``Mallet.force``: the contact force at ``t`` [N]; advances ``state`` a period."""
    w = mp[1]
    nxt = int(state[0])
    if state[1] == 0.0 and nxt < blow_t.shape[0] and t >= blow_t[nxt]:
        state[0] = nxt + 1
        delta, rate = _contact(0.0, blow_v[nxt] - vc, t - blow_t[nxt], w)
        if delta > 0.0 or (delta == 0.0 and rate > 0.0):
            state[1] = 1.0
            state[2], state[3] = xc + delta, vc + rate
    if state[1] == 0.0:
        return 0.0
    delta = state[2] - xc
    force = mp[0] * delta if delta > 0.0 else 0.0
    delta, rate = _contact(delta, state[3] - vc, mp[2], w)
    if delta <= 0.0 and rate <= 0.0:
        state[1] = 0.0
    state[2] = xc + vc * mp[2] + delta
    state[3] = vc + rate
    return force


def _hand_sample(k, t, x_d, v_d, open_, x_int, v_int, hp, mp, blow_t, blow_v, state,
                 sample):
    """``HandOperator.sample(k, t, x_d, v_d)`` into ``sample`` (shape (6,))."""
    if state[4] == 0.0:
        state[4] = 1.0
        state[5], state[6], state[7] = x_d[0], x_d[1], x_d[2]
    sample[:] = open_[k]
    if hp[0] != 0.0:
        for i in range(3):
            if hp[7 + i] != 0.0:
                p, v = x_int[k, i], v_int[k, i]
            else:
                p, v = state[5 + i], 0.0
            sample[i] += hp[1 + i] * (p - x_d[i]) + hp[4 + i] * (v - v_d[i])
    if hp[11] != 0.0:
        i = int(hp[10])
        sample[i] += _mallet_force(t, x_d[i], v_d[i], state, mp, blow_t, blow_v)


def _loop_hand(open_, x_int, v_int, hp, mp, blow_t, blow_v, state, dt_s, dist,
               ms, vec, sc, coef, pax, psc, columns, out):
    """Every cycle of a hand operator's run: its sample from drive state ``k``, then the cycle."""
    sample = np.empty(6)
    for k in range(open_.shape[0]):
        x_d = vec[4, :3].copy()
        v_d = vec[5, :3].copy()
        _hand_sample(k, k * dt_s, x_d, v_d, open_, x_int, v_int, hp, mp, blow_t, blow_v,
                     state, sample)
        _cycle(sample, dist[k], ms, vec, sc, coef, pax, psc, columns, out[k])


# The cycle's kernel: the plain function here, its dispatcher in the JIT's copies.
_cycle = compiled._cycle


def ensure_compiled():
    """Compile (or load from numba's cache) the hand loop now; return it.

    Raises ImportError without numba (see :func:`chisel_analysis.compiled.available`),
    and a loop that failed to compile fails again (:class:`chisel_common.jit.Kernels`).
    """
    return _JIT()._loop_hand


def _warm_up(k):
    for a in (3, 5):
        p = compiled.Packed(a)
        p.columns[:] = np.arange(a)
        p.pax[compiled.P['input_limit']] = 1.0
        p.psc[compiled.S['dt']], p.psc[compiled.S['num_translations']] = 1.0, 3
        h = PackedHand(1)
        h.hp[11], h.mp[:] = 1.0, (1.0, 1.0, 1.0)
        h.blow_t, h.blow_v = np.zeros(1), np.ones(1)
        out = np.zeros((1, compiled.out_columns(a)['drive_velocity_m_s'].stop))
        k._loop_hand(h.open, h.x_int, h.v_int, h.hp, h.mp, h.blow_t, h.blow_v, h.state, 1.0,
                     np.zeros((1, a)), p.ms, p.vec, p.sc, p.coef, p.pax, p.psc, p.columns,
                     out)


_JIT = jit.Kernels(globals(), ('_contact', '_mallet_force', '_hand_sample', '_loop_hand'),
                   _warm_up, extra=lambda: {'_cycle': compiled.jit_kernels()._cycle})
