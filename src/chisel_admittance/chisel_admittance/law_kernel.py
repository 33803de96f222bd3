"""The admittance laws' cycle compiled with numba, for the node (docs/design.md, *Compiled cores*).

:class:`CompiledLaw` runs one cycle of an
:class:`~chisel_admittance.admittance_law.AdmittanceLaw` or
:class:`~chisel_admittance.stacked_law.StackedLaw` as one numba call: the
operations of :meth:`AdmittanceLaw.step_values` in the same order, on float64
arrays, with every coefficient read from the constructed law by
:func:`law_parameters` (nothing is discretized here). The Python law stays the
law of record: it keeps the parameters, the selected law and the blend
weights (a switch still ramps in :meth:`AdmittanceLaw._ramp_weights`), and
after each compiled cycle its phase leads hold the new states, so a restart, a
live parameter change or a reader of ``lag_state`` sees what the Python law
alone would have. Equal to the Python law to 1e-12
(src/chisel_admittance/test/test_law_kernel.py).

:func:`law_core` chooses: the compiled law when the law has its
model-following parts (what
:func:`~chisel_admittance.parameters.make_admittance_law` builds) and a
compiled kernel runs (:func:`kernels`: the package's ahead-of-time module
``_law_aot``, else numba's JIT), else :class:`PythonLaw`, which calls the law
itself, with the reason.
"""

from operator import is_not

import numpy as np

from chisel_common import jit

__all__ = ['LAW_ROWS', 'law_parameters', 'law_cycle', 'CompiledLaw', 'PythonLaw', 'law_core',
           'kernels', 'jit_kernels', 'KERNELS', 'AOT']

#: Rows of the per-axis parameter matrix of :func:`law_cycle`.
LAW_ROWS = ('limit', 'lead_direct', 'lead_lag', 'lead_a', 'lead_b', 'mf_direct', 'mf_lag',
            'mf_a', 'mf_b', 'mf_int', 'mf_dt', 'inv_c0', 'inv_c1', 'speed')
R = {name: i for i, name in enumerate(LAW_ROWS)}


def _groups(law):
    """Return the :class:`AdmittanceLaw` groups of ``law`` (itself, or a StackedLaw's)."""
    return tuple(getattr(law, 'laws', (law,)))


def law_parameters(law):
    """Return ``(par, has_mf)``: the coefficients of ``law``'s groups, per axis.

    ``par`` has the rows :data:`LAW_ROWS` (shape (len, axes)); ``has_mf``:
    every group has its model-following parts (lead and drive inverse).
    """
    groups = _groups(law)
    n = sum(g.num_axes for g in groups)
    par = np.zeros((len(LAW_ROWS), n))
    has_mf = all(g.mf_lead is not None for g in groups)
    start = 0
    for g in groups:
        idx = slice(start, start + g.num_axes)
        start += g.num_axes
        lead = g.phase_lead
        # The products as PhaseLead.output_values forms them, every cycle.
        par[R['limit'], idx] = g.velocity_limit
        par[R['lead_direct'], idx] = lead.gain_per_s * lead.alpha
        par[R['lead_lag'], idx] = lead.gain_per_s * (1.0 - lead.alpha)
        par[R['lead_a'], idx], par[R['lead_b'], idx] = lead._a, lead._b
        if has_mf:
            mf = g.mf_lead
            par[R['mf_direct'], idx] = mf.gain_per_s * mf.alpha
            par[R['mf_lag'], idx] = mf.gain_per_s * (1.0 - mf.alpha)
            par[R['mf_a'], idx], par[R['mf_b'], idx] = mf._a, mf._b
            par[R['mf_int'], idx] = mf.gain_per_s * mf.integral_per_s
            par[R['mf_dt'], idx] = mf.dt_s
            par[R['inv_c0'], idx] = [c[0] for c in g.drive_inverse._coef]
            par[R['inv_c1'], idx] = [c[1] for c in g.drive_inverse._coef]
            par[R['speed'], idx] = g.integral_speed
    return par, has_mf


def law_cycle(x_ref, x_d, v_ff, v_ffp, v_ref, v_next, lead_q, mf_q, mf_s, par, w2, wc, wm,
              has_mf, cmd):
    """One cycle of the law on every axis; return True if an input was non-finite.

    :meth:`AdmittanceLaw.step_values` per axis, in its order of operations:
    the command into ``cmd``, the phase leads' states (``lead_q``; with
    ``has_mf`` ``mf_q`` and the integral ``mf_s``) advanced in place. On a
    non-finite input (:meth:`StackedLaw.step`'s one check) ``cmd`` is zero
    and no state moves. ``par``: rows :data:`LAW_ROWS`.
    """
    n = cmd.shape[0]
    for i in range(n):
        if not (np.isfinite(x_ref[i]) and np.isfinite(x_d[i]) and np.isfinite(v_ff[i])
                and np.isfinite(v_ffp[i])):
            cmd[:] = 0.0
            return True
        if has_mf and not (np.isfinite(v_ref[i]) and np.isfinite(v_next[i])):
            cmd[:] = 0.0
            return True
    for i in range(n):
        e = x_ref[i] - x_d[i]
        feedback = w2 * (par[1, i] * e + par[2, i] * lead_q[i])
        unlimited = w2 * v_ff[i] + wc * v_ffp[i]
        limit = par[0, i]
        if has_mf:
            unlimited = unlimited + wm * (par[11, i] * v_next[i] - par[12, i] * v_ref[i])
            c_mf = par[5, i] * e + par[6, i] * mf_q[i]
            if par[9, i] != 0.0:
                c_mf = c_mf + par[9, i] * mf_s[i]
            feedback = feedback + wm * c_mf
        unlimited = unlimited + feedback
        cmd[i] = min(max(unlimited, -limit), limit)
        if has_mf:
            mf_q[i] = par[7, i] * mf_q[i] + par[8, i] * e
            if par[9, i] != 0.0:  # PhaseLead.advance: anti-windup, conditional, the weight
                g = 0.0 if abs(unlimited) > limit or abs(v_ref[i]) > par[13, i] else wm
                mf_s[i] = mf_s[i] + g * par[10, i] * e
        lead_q[i] = par[3, i] * lead_q[i] + par[4, i] * e
    return False


def _law_step(inp, state, par, w, has_mf, cmd):
    """:func:`law_cycle` on the rows of ``inp`` (its six inputs) and ``state`` (three states)."""
    return law_cycle(inp[0], inp[1], inp[2], inp[3], inp[4], inp[5], state[0], state[1],
                     state[2], par, w[0], w[1], w[2], has_mf, cmd)


#: The kernels, each after those it calls (:func:`chisel_common.jit.jitted`).
KERNELS = ('law_cycle', '_law_step')
#: The package's ahead-of-time module (setup.py, :mod:`chisel_common.aot`): its
#: name, and the numba signature of each kernel it exports (the node's one call).
AOT = ('_law_aot', {'_law_step': 'b1(f8[:, :], f8[:, :], f8[:, :], f8[:], b1, f8[:])'})


def _warm_up(k):
    z = np.zeros((len(LAW_ROWS), 3))
    k._law_step(np.zeros((6, 3)), np.zeros((3, 3)), z, np.zeros(3), True, np.zeros(3))


_JIT = jit.Kernels(globals(), KERNELS, _warm_up)


def jit_kernels():
    """Return the kernels compiled by numba's JIT (the simulator's cycle calls ``law_cycle``).

    Raises as :class:`chisel_common.jit.Kernels` does.
    """
    return _JIT()


def kernels():
    """Return ``(kernels, engine)`` for a node: ``'aot'`` (the package's module) or ``'jit'``.

    Called when a :class:`CompiledLaw` is built, so no compilation happens
    on the 1 kHz path; raises as :func:`chisel_common.jit.node_kernels` does.
    """
    return jit.node_kernels(__package__, AOT, _JIT, _warm_up)


class PythonLaw:
    """The law's own cycle (:meth:`AdmittanceLaw.step`): the fallback of :class:`CompiledLaw`."""

    #: What runs the cycle.
    kind = engine = 'python'

    def __init__(self, law, reason=''):
        self.law = law
        #: Why the compiled law does not run ('' when nothing prevents it).
        self.reason = reason

    def command(self, x_ref, x_d, v_ff, v_ffp, v_ref, v_next):
        """Return ``(velocity list, rejected)`` of this cycle (the law's :meth:`step`)."""
        cmd = self.law.step(x_ref, x_d, v_ff, v_ffp, v_ref, v_next)
        return cmd.velocity_m_s.tolist(), cmd.rejected


class CompiledLaw:
    """One cycle of ``law`` (an AdmittanceLaw or a StackedLaw) as one numba call.

    Takes the state of ``law``'s phase leads at each cycle whose states the
    Python side replaced since the last (a restart, a copied state), and
    leaves the new states in them; the weights are read each cycle and ramped
    by the law's own ``_ramp_weights``.

    ``compiled``: ``(kernels, engine)`` to run (default :func:`kernels`).

    Raises
    ------
    ImportError
        Without a compiled kernel (:func:`kernels`).
    ValueError
        If a group of ``law`` has no model-following parts.
    """

    kind = 'compiled'
    reason = ''

    def __init__(self, law, compiled=None):
        k, self.engine = kernels() if compiled is None else compiled
        self._kernel = k._law_step
        self.law = law
        self._groups = _groups(law)
        self._par, has_mf = law_parameters(law)
        if not has_mf:
            raise ValueError('the compiled law needs every group with its model-following parts')
        n = self._par.shape[1]
        self._bounds, start = [], 0
        for g in self._groups:
            self._bounds.append((start, start + g.num_axes))
            start += g.num_axes
        self._inp = np.zeros((6, n))
        self._inp_flat = self._inp.reshape(-1)  # a view: the rows one after the other
        self._weights = None  # the weights tuple last copied into _w
        self._state = np.zeros((3, n))
        self._w = np.zeros(3)
        self._cmd = np.zeros(n)
        self._zero = [0.0] * n
        self._written = None

    def _lists(self):
        """Return the state lists of the leads, in the order :meth:`_store` writes them."""
        out = []
        for g in self._groups:
            out += [g.phase_lead.q, g.mf_lead.q, g.mf_lead.s]
        return out

    def _load(self):
        state = self._state
        for g, (a, b) in zip(self._groups, self._bounds):
            state[0, a:b] = g.phase_lead.q
            state[1, a:b] = g.mf_lead.q
            state[2, a:b] = g.mf_lead.s

    def _store(self):
        rows = self._state.tolist()
        for g, (a, b) in zip(self._groups, self._bounds):
            g.phase_lead.q, g.mf_lead.q, g.mf_lead.s = rows[0][a:b], rows[1][a:b], rows[2][a:b]
        self._written = self._lists()

    def command(self, x_ref, x_d, v_ff, v_ffp, v_ref, v_next):
        """Return ``(velocity list, rejected)`` of this cycle; advance the law's states.

        Each input is a list of one float per axis.

        As :meth:`StackedLaw.step`: a non-finite input gives zero and moves
        no state and no weight.
        """
        # One assignment of the six inputs (row after row), not one per row.
        self._inp_flat[:] = x_ref + x_d + v_ff + v_ffp + v_ref + v_next
        if self._written is None or any(map(is_not, self._lists(), self._written)):
            self._load()  # the Python side set the states (restart, copy, first cycle)
        weights = self.law.weights
        if weights is not self._weights:  # a new tuple: a switch ramps, a rebuild copied
            self._w[:] = weights
            self._weights = weights
        if self._kernel(self._inp, self._state, self._par, self._w, True, self._cmd):
            return self._zero, True
        self._store()
        for g in self._groups:  # a switch ramps (returns at once when it is done)
            g._ramp_weights()
        return self._cmd.tolist(), False


def law_core(law):
    """Return the compiled law for ``law``, or its :class:`PythonLaw` with the reason.

    The Python law runs without a compiled kernel (no ahead-of-time module
    and no numba, or ``CHISEL_NUMBA=0``), for a law without its
    model-following parts, and when the kernel fails to compile or to run
    (as the simulator falls back).
    """
    try:
        compiled = kernels()
    except Exception as exc:  # ImportError: none; else it failed to compile or to run
        return PythonLaw(law, f'{type(exc).__name__}: {exc}')
    try:
        return CompiledLaw(law, compiled)
    except ValueError as exc:
        return PythonLaw(law, str(exc))
