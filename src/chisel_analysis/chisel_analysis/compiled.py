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

from chisel_admittance.law_kernel import LAW_ROWS, law_cycle, law_parameters
from chisel_common.jit import available, njit, unavailable_reason

__all__ = ['available', 'unavailable_reason', 'Packed', 'pack', 'supports', 'ensure_compiled',
           'out_columns', 'STATE_ROWS']


#: Rows of the per-axis state matrix ``vec`` (shape (len, A)).
STATE_ROWS = ('low_pass', 'last_force', 'lead_q', 'mf_q', 'drive_x', 'drive_v', 'rest_angle',
              'mf_s')
# Scalar state ``sc``: blow in progress, blow peak, z, split, last drive
# position on the chiseling axis, in cut, rejected samples, last cycle in contact.
_SC = 8
# Rows of the per-axis parameter matrix ``pax``: the model's and the drive's,
# then from row 12 the law's (chisel_admittance.law_kernel.LAW_ROWS), which
# the law's kernel reads as its own matrix.
_PAX = ('lp_a', 'lp_b', 'input_limit', 'drv_a', 'drv_bv', 'drv_cxv', 'drv_bx', 'drv_lo',
        'drv_hi', 'drv_limit', 'wall_lo', 'wall_hi') + LAW_ROWS
_LAW_ROW0 = 12
P = {name: i for i, name in enumerate(_PAX)}
# Scalar parameters ``psc``.
_PSC = ('axis', 'dt', 'dead_band', 'hysteresis', 'width', 'slope', 'offset', 'tolerance',
        'lookahead', 'torque_limit', 'w2', 'wc', 'wm', 'has_mf', 'num_translations',
        'model_contact', 'entry_sync', 'entry_lag')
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


def _model_coef(coef, m, axes, model):
    for i in axes:
        for s, c in enumerate(model._coef):
            coef[m, i, s] = c
    lo, hi = (model._lo, model._hi) if model.walls is not None else (None, None)
    return lo, hi


def pack(sim):
    """Copy the parameters and the reset state of ``sim``'s cores into a :class:`Packed`.

    ``sim`` is a :class:`~chisel_analysis.simulator.Simulation` just reset;
    nothing is discretized here: every coefficient is the Python cores' own.
    """
    model, law, drive = sim.model, sim.law, sim.drive
    a = model.num_axes
    nt = a - (model.rotation.num_axes if model.rotation is not None else 0)
    p = Packed(a)
    p.columns[:] = sim.columns
    trans, rot = range(nt), range(nt, a)
    pax = p.pax
    pax[P['wall_lo']], pax[P['wall_hi']] = -np.inf, np.inf
    groups = [(trans, model, model.low_pass)]
    if model.rotation is not None:
        groups.append((rot, model.rotation, model.rotation.low_pass))
    for axes, owner, low_pass in groups:
        idx = list(axes)
        for m, vm in enumerate((owner.reference, owner.feedforward, owner.proper_feedforward)):
            lo, hi = _model_coef(p.coef, m, idx, vm)
            p.ms[m, idx], p.ms[3 + m, idx] = vm.x, vm.v
            if lo is not None:
                pax[P['wall_lo'], idx], pax[P['wall_hi'], idx] = lo, hi
        pax[P['lp_a'], idx], pax[P['lp_b'], idx] = low_pass._a, low_pass._b
    vec = p.vec
    vec[0, :nt] = model.low_pass.values
    vec[1] = model.last_force
    pax[P['input_limit']] = model._limits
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
    if model.rotation is not None:
        vec[0, nt:] = model.rotation.low_pass.values
        vec[6, nt:] = model.rotation.rest_angle_rad
    blow, obj = model.blow_detector, model.supported_object
    p.sc[:] = (float(blow.in_blow), blow.peak_n, obj.position_m, float(obj.split),
               model._last_drive_position_m,
               float(model.rotation.in_cut) if model.rotation is not None else 0.0,
               float(model.rejected_samples), float(model._was_in_contact))
    psc = p.psc
    psc[S['axis']], psc[S['dt']] = model.chiseling_axis, model.dt_s
    psc[S['dead_band']], psc[S['hysteresis']] = blow.dead_band_n, blow.hysteresis_n
    psc[S['width']], psc[S['slope']] = obj.width_m, obj.advance_slope_m_per_n
    psc[S['offset']], psc[S['tolerance']] = obj.advance_offset_m, obj.contact_tolerance_m
    psc[S['lookahead']] = obj.exit_lookahead_s
    psc[S['model_contact']] = float(obj.model_contact)
    psc[S['entry_sync']] = float(model.entry_sync_lag_s is not None)
    psc[S['entry_lag']] = model.entry_sync_lag_s or 0.0
    psc[S['torque_limit']] = model.rotation.torque_limit_nm if model.rotation else 0.0
    psc[S['w2']], psc[S['wc']], psc[S['wm']] = laws[0].weights
    psc[S['has_mf']] = float(has_mf)
    psc[S['num_translations']] = nt
    return p


def _advance_models(ms, coef, pax, m, lo_axis, hi_axis, force, contact, anchor_in):
    """One :meth:`VirtualModel.advance` of model ``m`` on axes ``lo_axis..hi_axis-1``."""
    for i in range(lo_axis, hi_axis):
        x = ms[m, i]
        anchor = anchor_in[i]
        situation = 1 if contact[i] else 0
        if x > pax[11, i]:
            anchor, situation = pax[11, i], 2
        elif x < pax[10, i]:
            anchor, situation = pax[10, i], 2
        c = coef[m, i, situation]
        e = x - anchor
        v = ms[3 + m, i]
        ms[m, i] = c[0] * e + c[1] * v + c[2] * force[i] + anchor
        ms[3 + m, i] = c[3] * e + c[4] * v + c[5] * force[i]


def _cycle(sample, dist, ms, vec, sc, coef, pax, psc, columns, out):
    """One control cycle (model, law, drive) on the packed state; the row into ``out``.

    Indices are those of :data:`P` (rows of ``pax``), :data:`S` (``psc``),
    :data:`STATE_ROWS` (``vec``) and the scalar state of :class:`Packed`.
    """
    a = ms.shape[1]
    nt = int(psc[14])
    ax = int(psc[0])
    dt = psc[1]
    x_d = vec[4].copy()
    v_d = vec[5].copy()
    # ChiselingModel.accept: a bad sample is replaced by the last good one.
    f_all = np.empty(a)
    good = True
    for i in range(a):
        f_all[i] = sample[columns[i]]
        if not (np.isfinite(f_all[i]) and abs(f_all[i]) <= pax[2, i]):
            good = False
    if good:
        vec[1, :] = f_all
    else:
        sc[6] += 1.0
        f_all[:] = vec[1]
    # The blow detector and Eq 15-16.
    fa = f_all[ax]
    peak = 0.0
    if sc[0] != 0.0:
        if fa < psc[2] - psc[3]:
            peak = sc[1]
            sc[0], sc[1] = 0.0, 0.0
        else:
            sc[1] = max(sc[1], fa)
    elif fa >= psc[2]:
        sc[0], sc[1] = 1.0, fa
    width = psc[4]
    if peak > 0.0:
        touching = sc[2] <= x_d[ax] + psc[7]
        if sc[3] == 0.0 and touching and 0.0 <= sc[2] <= width:
            sc[2] += max(0.0, psc[5] * peak + psc[6])
            if sc[2] > width:
                sc[3] = 1.0
    # Eq 14 with the exit lookahead.
    v_ax = (x_d[ax] - sc[4]) / dt
    sc[4] = x_d[ax]
    stop = x_d[ax] + psc[8] * min(v_ax, 0.0)
    contact = (sc[3] == 0.0 and vec[0, ax] > 0.0 and sc[2] <= stop and x_d[ax] <= width
               and 0.0 <= sc[2] <= width)
    # ChiselingModel's entry re-sync of the proper feed-forward model.
    if contact and sc[7] == 0.0 and psc[16] != 0.0:
        ms[2, ax] = x_d[ax] + psc[17] * v_ax
    sc[7] = 1.0 if contact else 0.0
    # The outputs at t_k.
    f_v = vec[0].copy()
    limit = psc[9]
    for i in range(6):
        out[i] = sample[i]
    o = 6
    out[o:o + a] = f_v
    out[o + a:o + 2 * a] = ms[0]
    out[o + 2 * a:o + 3 * a] = ms[3]
    out[o + 5 * a:o + 6 * a] = ms[1]
    out[o + 6 * a:o + 7 * a] = ms[4]
    out[o + 7 * a:o + 8 * a] = ms[2]
    out[o + 8 * a:o + 9 * a] = ms[5]
    # Step 6: the models advance.
    mask = np.zeros(a, np.bool_)
    anchor = np.zeros(a)
    mask[ax] = contact
    anchor[ax] = sc[2]
    force = f_all.copy()
    if a > nt:
        for i in range(nt, a):
            force[i] = min(max(f_all[i], -limit), limit)
        if contact and sc[5] == 0.0:
            vec[6, nt:] = x_d[nt:]
        sc[5] = 1.0 if contact else 0.0
        for i in range(nt, a):
            mask[i] = contact
            anchor[i] = vec[6, i]
    # SupportedObject.model_in_contact: the reference also by its own position.
    ref_mask = mask.copy()
    x_ref_ax = ms[0, ax]
    if (psc[15] != 0.0 and sc[3] == 0.0 and vec[0, ax] > 0.0 and sc[2] <= x_ref_ax
            and x_ref_ax <= width and 0.0 <= sc[2] <= width):
        ref_mask[ax] = True
    _advance_models(ms, coef, pax, 0, 0, a, force, ref_mask, anchor)
    _advance_models(ms, coef, pax, 1, 0, a, f_v, mask, anchor)
    _advance_models(ms, coef, pax, 2, 0, a, f_v, mask, anchor)
    for i in range(a):
        vec[0, i] = pax[0, i] * vec[0, i] + pax[1, i] * force[i]
    out[o + 3 * a:o + 4 * a] = ms[0]
    out[o + 4 * a:o + 5 * a] = ms[3]
    o += 9 * a
    out[o], out[o + 1], out[o + 2], out[o + 3] = sc[2], 1.0 if contact else 0.0, sc[3], peak
    o += 4
    # The law: the admittance node's own kernel (chisel_admittance.law_kernel).
    x_ref = out[6 + a:6 + 2 * a]
    v_ref = out[6 + 2 * a:6 + 3 * a]
    v_next = out[6 + 4 * a:6 + 5 * a]
    v_ff = out[6 + 6 * a:6 + 7 * a]
    v_ffp = out[6 + 8 * a:6 + 9 * a]
    has_mf = psc[13] != 0.0
    cmd = np.zeros(a)
    law_cycle(x_ref, x_d, v_ff, v_ffp, v_ref, v_next, vec[2], vec[3], vec[7], pax[12:],
              psc[10], psc[11], psc[12], has_mf, cmd)
    out[o:o + a] = cmd
    out[o + a:o + 2 * a] = x_d
    out[o + 2 * a:o + 3 * a] = v_d
    # The ideal drive (Drive._advance), the force unused.
    for i in range(a):
        u = cmd[i]
        if not np.isfinite(u):
            u = 0.0
        lim = pax[9, i]
        if abs(u) > lim:
            u = lim if u > 0.0 else -lim
        total = u + dist[i]
        x = vec[4, i] + pax[5, i] * vec[5, i] + pax[6, i] * total
        v = pax[3, i] * vec[5, i] + pax[4, i] * total
        if x < pax[7, i]:
            x, v = pax[7, i], max(v, 0.0)
        elif x > pax[8, i]:
            x, v = pax[8, i], min(v, 0.0)
        vec[4, i], vec[5, i] = x, v


def _loop(samples, dist, ms, vec, sc, coef, pax, psc, columns, out):
    """Every cycle of a run whose sensor samples are known up front."""
    for k in range(samples.shape[0]):
        _cycle(samples[k], dist[k], ms, vec, sc, coef, pax, psc, columns, out[k])


if njit is not None:
    # Decorating compiles nothing: ensure_compiled() does, before any loop.
    _advance_models = njit(cache=True)(_advance_models)
    _cycle = njit(cache=True)(_cycle)
    _loop = njit(cache=True)(_loop)

_WARM, _FAILED = [], []


def ensure_compiled():
    """Compile (or load from numba's cache) the kernels now; return ``(cycle, loop)``.

    Called at construction, so no compilation happens on the 1 kHz path;
    raises ImportError without numba.
    """
    if not available():
        raise ImportError(unavailable_reason())
    if _FAILED:  # a kernel that failed to compile fails again: not retried per run
        raise _FAILED[0]
    if not _WARM:
        try:
            _warm_up()
        except Exception as exc:
            _FAILED.append(exc)
            raise
        _WARM.append(True)
    return _cycle, _loop


def _warm_up():
    """Call both kernels once on 3 and 5 axes: the types of every real call."""
    for a in (3, 5):
        p = Packed(a)
        p.columns[:] = np.arange(a)
        p.pax[P['input_limit']] = 1.0
        p.psc[S['dt']], p.psc[S['num_translations']] = 1.0, 3
        out = np.zeros((1, out_columns(a)['drive_velocity_m_s'].stop))
        _loop(np.zeros((1, 6)), np.zeros((1, a)), p.ms, p.vec, p.sc, p.coef, p.pax,
              p.psc, p.columns, out)
        _cycle(np.zeros(6), np.zeros(a), p.ms, p.vec, p.sc, p.coef, p.pax, p.psc,
               p.columns, out[0])
