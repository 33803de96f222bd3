"""The whole control cycle compiled with numba, ideal drive (docs/design.md, *Compiled cores*).

One cycle of :class:`~chisel_analysis.simulator.Simulation` (virtual model,
law, drive) as a numba function on flat numpy arrays, with the maths read
from the constructed Python cores: their ZOH coefficients (Phi, Gamma of every
situation of every model, the filters' and leads' ``a, b``, the drive's
coefficients) are copied out once by :func:`pack`, so the Python cores stay
the one source of the discretization and the reference the compiled cycle
must equal to 1e-12 (src/chisel_analysis/test/test_compiled.py).

numba is an optional, heavy dependency, imported through
:mod:`chisel_common.jit`: :func:`available` says whether it can be used
(``CHISEL_NUMBA=0`` in the environment disables it); without it the simulator
runs the Python cores.
"""

import numpy as np

from chisel_admittance import law_kernel
from chisel_admittance.law_kernel import LAW_ROWS, law_cycle, law_parameters
from chisel_common import jit
from chisel_common.jit import available, unavailable_reason
from chisel_virtual_model import model_kernel
from chisel_virtual_model.model_kernel import MODEL_PAX, MODEL_PSC, model_cycle, pack_model

__all__ = ['available', 'unavailable_reason', 'Packed', 'pack', 'supports', 'ensure_compiled',
           'out_columns', 'STATE_ROWS']


#: Rows of the per-axis state matrix ``vec`` (shape (len, A)).
STATE_ROWS = ('low_pass', 'last_force', 'lead_q', 'mf_q', 'drive_x', 'drive_v', 'rest_angle',
              'mf_s')
# Scalar state ``sc``: blow in progress, blow peak, z, split, last drive
# position on the chiseling axis, in cut, rejected samples, last cycle in contact.
_SC = 8
# Rows of the per-axis parameter matrix ``pax``: the model's (rows 0-4,
# chisel_virtual_model.model_kernel.MODEL_PAX), the drive's, then from row 12
# the law's (chisel_admittance.law_kernel.LAW_ROWS); each kernel reads its own.
_PAX = MODEL_PAX + ('drv_a', 'drv_bv', 'drv_cxv', 'drv_bx', 'drv_lo', 'drv_hi',
                    'drv_limit') + LAW_ROWS
_LAW_ROW0 = 12
P = {name: i for i, name in enumerate(_PAX)}
# Scalar parameters ``psc``.
# The model's first (MODEL_PSC), then the law's weights.
_PSC = MODEL_PSC + ('w2', 'wc', 'wm', 'has_mf')
S = {name: i for i, name in enumerate(_PSC)}


def out_columns(num_axes):
    """Return ``{RunData field: slice of the output row}`` for ``num_axes`` axes."""
    a = num_axes
    spec = [('wrench', 6), ('filtered_force_n', a), ('reference_position_m', a),
            ('reference_velocity_m_s', a), ('reference_next_position_m', a),
            ('reference_next_velocity_m_s', a), ('feedforward_position_m', a),
            ('feedforward_velocity_m_s', a), ('proper_feedforward_position_m', a),
            ('proper_feedforward_velocity_m_s', a), ('supported_position_m', 1),
            ('contact', 1), ('split', 1), ('blow_peak_n', 1), ('command_m_s', a),
            ('drive_position_m', a), ('drive_velocity_m_s', a)]
    cols, start = {}, 0
    for name, width in spec:
        cols[name] = slice(start, start + width)
        start += width
    return cols


def supports(sim):
    """Return '' when :func:`pack` can take ``sim``'s cores, else why not (one line)."""
    if not sim.drive.imperfections.is_ideal():
        return 'the drive has imperfections (the compiled cycle is the ideal drive)'
    law = sim.law
    laws = getattr(law, 'laws', (law,))
    if any(sum(x.weights) != 1.0 or max(x.weights) != 1.0 for x in laws):
        return 'a law switch is ramping'
    return ''


class Packed:
    """The state and parameter arrays of one simulation, the compiled cycle's inputs.

    Attributes
    ----------
    ms : numpy.ndarray, shape (6, A)
        Positions (rows 0-2) and velocities (rows 3-5) of the reference, the
        modified feed-forward and the proper feed-forward model, translations
        then rotations.
    vec : numpy.ndarray, shape (len(STATE_ROWS), A)
        Per-axis states, rows as :data:`STATE_ROWS`.
    sc : numpy.ndarray, shape (8,)
        Scalar states: in blow, blow peak, z, split, last drive position on
        the chiseling axis, in cut, rejected samples, last cycle in contact.
    coef : numpy.ndarray, shape (3, A, 3, 6)
        Per model, axis and situation (air, contact, wall): ``p00 p01 g0 p10 p11 g1``.
    pax, psc : numpy.ndarray
        Per-axis and scalar parameters (rows :data:`P`, entries :data:`S`).
    columns : numpy.ndarray of int
        The wrench columns driving the axes.
    """

    def __init__(self, num_axes):
        a = num_axes
        self.num_axes = a
        self.ms = np.zeros((6, a))
        self.vec = np.zeros((len(STATE_ROWS), a))
        self.sc = np.zeros(_SC)
        self.coef = np.zeros((3, a, 3, 6))
        self.pax = np.zeros((len(_PAX), a))
        self.psc = np.zeros(len(_PSC))
        self.columns = np.zeros(a, np.int64)


def pack(sim):
    """Copy the parameters and the reset state of ``sim``'s cores into a :class:`Packed`.

    ``sim`` is a :class:`~chisel_analysis.simulator.Simulation` just reset;
    nothing is discretized here: every coefficient is the Python cores' own.
    """
    model, law, drive = sim.model, sim.law, sim.drive
    a = model.num_axes
    p = Packed(a)
    p.columns[:] = sim.columns
    # The model's parameters and state (chisel_virtual_model.model_kernel).
    pm = pack_model(model)
    nm = len(MODEL_PAX)
    p.ms[:], p.sc[:], p.coef[:] = pm.ms, pm.sc, pm.coef
    p.vec[0], p.vec[1], p.vec[6] = pm.low_pass, pm.last_force, pm.rest_angle
    p.pax[:nm], p.psc[:len(MODEL_PSC)] = pm.pax, pm.psc
    pax, vec = p.pax, p.vec
    laws = getattr(law, 'laws', (law,))
    pax[_LAW_ROW0:], has_mf = law_parameters(law)
    start = 0
    for group in laws:
        idx = list(range(start, start + group.num_axes))
        start += group.num_axes
        vec[2, idx] = group.phase_lead.q
        if group.mf_lead is not None:
            vec[3, idx] = group.mf_lead.q
            vec[7, idx] = group.mf_lead.s
    for i, (da, bv, cxv, bx, lo, hi) in enumerate(drive._coef):
        pax[P['drv_a']:P['drv_limit'], i] = (da, bv, cxv, bx, lo, hi)
    pax[P['drv_limit']] = drive._limits
    vec[4], vec[5] = drive._x, drive._v
    p.psc[S['w2']], p.psc[S['wc']], p.psc[S['wm']] = laws[0].weights
    p.psc[S['has_mf']] = float(has_mf)
    return p


def _cycle(sample, dist, ms, vec, sc, coef, pax, psc, columns, out):
    """One control cycle (model, law, drive) on the packed state; the row into ``out``.

    Indices are those of :data:`P` (rows of ``pax``), :data:`S` (``psc``),
    :data:`STATE_ROWS` (``vec``) and the scalar state of :class:`Packed`.
    """
    a = ms.shape[1]
    x_d = vec[4].copy()
    v_d = vec[5].copy()
    for i in range(6):
        out[i] = sample[i]
    # The model: the virtual_model node's own kernel (chisel_virtual_model.model_kernel).
    f_in = np.empty(a)
    for i in range(a):
        f_in[i] = sample[columns[i]]
    model_cycle(f_in, x_d, ms, vec[0], vec[1], vec[6], sc, coef, pax, psc,
                out[6:6 + 9 * a + 4], np.empty(a))
    o = 6 + 9 * a + 4
    # The law: the admittance node's own kernel (chisel_admittance.law_kernel).
    x_ref = out[6 + a:6 + 2 * a]
    v_ref = out[6 + 2 * a:6 + 3 * a]
    v_next = out[6 + 4 * a:6 + 5 * a]
    v_ff = out[6 + 6 * a:6 + 7 * a]
    v_ffp = out[6 + 8 * a:6 + 9 * a]
    has_mf = psc[17] != 0.0
    cmd = np.zeros(a)
    law_cycle(x_ref, x_d, v_ff, v_ffp, v_ref, v_next, vec[2], vec[3], vec[7], pax[12:],
              psc[14], psc[15], psc[16], has_mf, cmd)
    out[o:o + a] = cmd
    out[o + a:o + 2 * a] = x_d
    out[o + 2 * a:o + 3 * a] = v_d
    # The ideal drive (Drive._advance), the force unused.
    for i in range(a):
        u = cmd[i]
        if not np.isfinite(u):
            u = 0.0
        lim = pax[11, i]
        if abs(u) > lim:
            u = lim if u > 0.0 else -lim
        total = u + dist[i]
        x = vec[4, i] + pax[7, i] * vec[5, i] + pax[8, i] * total
        v = pax[5, i] * vec[5, i] + pax[6, i] * total
        if x < pax[9, i]:
            x, v = pax[9, i], max(v, 0.0)
        elif x > pax[10, i]:
            x, v = pax[10, i], min(v, 0.0)
        vec[4, i], vec[5, i] = x, v


def _loop(samples, dist, ms, vec, sc, coef, pax, psc, columns, out):
    """Every cycle of a run whose sensor samples are known up front."""
    for k in range(samples.shape[0]):
        _cycle(samples[k], dist[k], ms, vec, sc, coef, pax, psc, columns, out[k])


def ensure_compiled():
    """Compile (or load from numba's cache) the kernels now; return ``(cycle, loop)``.

    Called at construction, so no compilation happens on the 1 kHz path;
    raises ImportError without numba, and a kernel that failed to compile
    fails again, not retried per run (:class:`chisel_common.jit.Kernels`).
    """
    k = jit_kernels()
    return k._cycle, k._loop


def jit_kernels():
    """Return the kernels (``_cycle``, ``_loop``) compiled; raise as ``ensure_compiled``."""
    return _JIT()


def _warm_up(k):
    """Call both kernels once on 3 and 5 axes: the types of every real call."""
    for a in (3, 5):
        p = Packed(a)
        p.columns[:] = np.arange(a)
        p.pax[P['input_limit']] = 1.0
        p.psc[S['dt']], p.psc[S['num_translations']] = 1.0, 3
        out = np.zeros((1, out_columns(a)['drive_velocity_m_s'].stop))
        k._loop(np.zeros((1, 6)), np.zeros((1, a)), p.ms, p.vec, p.sc, p.coef, p.pax,
                p.psc, p.columns, out)
        k._cycle(np.zeros(6), np.zeros(a), p.ms, p.vec, p.sc, p.coef, p.pax, p.psc,
                 p.columns, out[0])


# The model's and the law's kernels are the nodes' own, compiled by the JIT.
_JIT = jit.Kernels(globals(), ('_cycle', '_loop'), _warm_up,
                   extra=lambda: {'model_cycle': model_kernel.jit_kernels().model_cycle,
                                  'law_cycle': law_kernel.jit_kernels().law_cycle})
