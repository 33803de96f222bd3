"""The virtual model's cycle compiled with numba (docs/design.md, *Compiled cores*).

:func:`model_cycle` is steps 3-6 of :meth:`ChiselingModel.step
<chisel_virtual_model.chiseling.ChiselingModel.step>` (the sample's accept
or reject, the blow detector, Eq 15-16 with the contact tolerance, Eq 14 with
the exit lookahead and the reference's own contact, the entry re-sync, the
three translational and the rotational models with their walls, both low-pass
filters) on flat float64 arrays, the same operations in the same order. The
simulator's compiled cycle (``chisel_analysis.compiled``) and the
virtual_model node (:class:`CompiledModel`: the package's ahead-of-time module
``_model_aot``, else numba's JIT, :func:`kernels`) both run it. Every coefficient is
read from the constructed :class:`ChiselingModel` by :func:`pack_model`:
nothing is discretized here. Equal to the Python model to 1e-12
(src/chisel_virtual_model/test/test_model_kernel.py,
src/chisel_analysis/test/test_compiled.py).

:class:`CompiledModel` keeps the model's state in its arrays while it runs and
writes it back into the Python model (:meth:`CompiledModel.python`) whenever
the node uses the Python model itself: to reset or re-sync it, to read its
tissue for the diagnostics, to rebuild it on a parameter change.
"""

import contextlib

import numpy as np

from chisel_common import jit

__all__ = ['MODEL_PAX', 'MODEL_PSC', 'MODEL_SC', 'PackedModel', 'pack_model', 'load_state',
           'store_state', 'model_cycle', 'output_width', 'CompiledModel', 'PythonModel',
           'model_core', 'kernels', 'jit_kernels', 'KERNELS', 'AOT']

#: Rows of the model's per-axis parameters ``pax`` (a caller's matrix may go on).
MODEL_PAX = ('lp_a', 'lp_b', 'input_limit', 'wall_lo', 'wall_hi')
#: Entries of the model's scalar parameters ``psc`` (a caller's vector may go on).
MODEL_PSC = ('axis', 'dt', 'dead_band', 'hysteresis', 'width', 'slope', 'offset', 'tolerance',
             'lookahead', 'torque_limit', 'num_translations', 'model_contact', 'entry_sync',
             'entry_lag')
#: Entries of the scalar state ``sc``.
MODEL_SC = ('in_blow', 'blow_peak', 'z', 'split', 'last_drive_position', 'in_cut',
            'rejected_samples', 'was_in_contact')


def output_width(num_axes):
    """Length of :func:`model_cycle`'s output row for ``num_axes`` axes.

    In order, ``num_axes`` each: the filtered force, the reference's
    position and velocity at ``t_k``, then at ``t_k+1``, the modified
    feed-forward model's position and velocity, the proper feed-forward
    model's; then z, contact, split and the blow's peak.
    """
    return 9 * num_axes + 4


class PackedModel:
    """The parameter and state arrays of one :class:`ChiselingModel`.

    Attributes
    ----------
    ms : numpy.ndarray, shape (6, A)
        Positions (rows 0-2) and velocities (rows 3-5) of the reference, the
        modified and the proper feed-forward model, translations then rotations.
    low_pass, last_force, rest_angle : numpy.ndarray, shape (A,)
        The filtered force, the last good sample, the rotations' rest angle
        (rotational axes only).
    sc : numpy.ndarray, shape (8,)
        Scalar states, :data:`MODEL_SC`.
    coef : numpy.ndarray, shape (3, A, 3, 6)
        Per model, axis and situation (air, contact, wall): ``p00 p01 g0 p10 p11 g1``.
    pax, psc : numpy.ndarray
        Per-axis and scalar parameters (:data:`MODEL_PAX`, :data:`MODEL_PSC`).
    """

    def __init__(self, num_axes):
        a = num_axes
        self.num_axes = a
        self.ms = np.zeros((6, a))
        self.low_pass = np.zeros(a)
        self.last_force = np.zeros(a)
        self.rest_angle = np.zeros(a)
        self.sc = np.zeros(len(MODEL_SC))
        self.coef = np.zeros((3, a, 3, 6))
        self.pax = np.zeros((len(MODEL_PAX), a))
        self.psc = np.zeros(len(MODEL_PSC))


def _groups(model):
    """Return ``[(axis indices, owner of the three models, its low-pass filter)]``."""
    a = model.num_axes
    nt = a - (model.rotation.num_axes if model.rotation is not None else 0)
    groups = [(list(range(nt)), model, model.low_pass)]
    if model.rotation is not None:
        groups.append((list(range(nt, a)), model.rotation, model.rotation.low_pass))
    return groups, nt


def _models(owner):
    return owner.reference, owner.feedforward, owner.proper_feedforward


def pack_model(model):
    """Copy the parameters and the state of ``model`` (a ChiselingModel) into a PackedModel."""
    p = PackedModel(model.num_axes)
    groups, nt = _groups(model)
    pax, col = p.pax, {name: i for i, name in enumerate(MODEL_PAX)}
    pax[col['wall_lo']], pax[col['wall_hi']] = -np.inf, np.inf
    for idx, owner, low_pass in groups:
        for m, vm in enumerate(_models(owner)):
            for i in idx:
                for s, c in enumerate(vm._coef):
                    p.coef[m, i, s] = c
            if vm.walls is not None:
                pax[col['wall_lo'], idx], pax[col['wall_hi'], idx] = vm._lo, vm._hi
        pax[col['lp_a'], idx], pax[col['lp_b'], idx] = low_pass._a, low_pass._b
    pax[col['input_limit']] = model._limits
    blow, obj = model.blow_detector, model.supported_object
    p.psc[:] = (model.chiseling_axis, model.dt_s, blow.dead_band_n, blow.hysteresis_n,
                obj.width_m, obj.advance_slope_m_per_n, obj.advance_offset_m,
                obj.contact_tolerance_m, obj.exit_lookahead_s,
                model.rotation.torque_limit_nm if model.rotation else 0.0, nt,
                float(obj.model_contact), float(model.entry_sync_lag_s is not None),
                model.entry_sync_lag_s or 0.0)
    load_state(p, model)
    return p


def load_state(p, model):
    """Copy the state of ``model`` into ``p`` (a :class:`PackedModel` of its parameters)."""
    groups, nt = _groups(model)
    for idx, owner, low_pass in groups:
        for m, vm in enumerate(_models(owner)):
            p.ms[m, idx], p.ms[3 + m, idx] = vm.x, vm.v
        p.low_pass[idx] = low_pass.values
    p.last_force[:] = model.last_force
    rotation = model.rotation
    if rotation is not None:
        p.rest_angle[nt:] = rotation.rest_angle_rad
    blow, obj = model.blow_detector, model.supported_object
    p.sc[:] = (float(blow.in_blow), blow.peak_n, obj.position_m, float(obj.split),
               model._last_drive_position_m,
               float(rotation.in_cut) if rotation is not None else 0.0,
               float(model.rejected_samples), float(model._was_in_contact))


def store_state(p, model):
    """Write the state in ``p`` back into ``model``: the reverse of :func:`load_state`."""
    groups, nt = _groups(model)
    ms = p.ms.tolist()
    low_pass = p.low_pass.tolist()
    for idx, owner, filt in groups:
        lo, hi = idx[0], idx[-1] + 1
        for m, vm in enumerate(_models(owner)):
            vm.x, vm.v = ms[m][lo:hi], ms[3 + m][lo:hi]
        filt.values = low_pass[lo:hi]
    model.last_force = p.last_force.tolist()
    in_blow, peak, z, split, last_x, in_cut, rejected, was_in_contact = p.sc.tolist()
    blow, obj = model.blow_detector, model.supported_object
    blow.in_blow, blow.peak_n = in_blow != 0.0, peak
    obj.position_m, obj.split = z, split != 0.0
    model._last_drive_position_m = last_x
    model.rejected_samples = int(rejected)
    model._was_in_contact = was_in_contact != 0.0
    if model.rotation is not None:
        model.rotation.rest_angle_rad = p.rest_angle[nt:].tolist()
        model.rotation.in_cut = in_cut != 0.0


def _advance_models(ms, coef, pax, m, force, contact, anchor_in):
    """One :meth:`VirtualModel.advance` of model ``m`` on every axis (walls: ``pax`` rows 3, 4)."""
    for i in range(ms.shape[1]):
        x = ms[m, i]
        anchor = anchor_in[i]
        situation = 1 if contact[i] else 0
        if x > pax[4, i]:
            anchor, situation = pax[4, i], 2
        elif x < pax[3, i]:
            anchor, situation = pax[3, i], 2
        c = coef[m, i, situation]
        e = x - anchor
        v = ms[3 + m, i]
        ms[m, i] = c[0] * e + c[1] * v + c[2] * force[i] + anchor
        ms[3 + m, i] = c[3] * e + c[4] * v + c[5] * force[i]


def model_cycle(f_in, x_d, ms, low_pass, last_force, rest_angle, sc, coef, pax, psc, out,
                force):
    """One cycle of the model (steps 3-6) on sample ``f_in`` and drive position ``x_d``.

    Writes the outputs at ``t_k`` and the reference at ``t_k+1`` into ``out``
    (:func:`output_width`) and the force the reference is driven by (the
    accepted sample, torques clipped) into ``force``; advances the states.
    Indices are those of :data:`MODEL_PAX`, :data:`MODEL_PSC` and :data:`MODEL_SC`.
    """
    a = ms.shape[1]
    nt = int(psc[10])
    ax = int(psc[0])
    dt = psc[1]
    # ChiselingModel.accept: a bad sample is replaced by the last good one.
    f_all = np.empty(a)
    good = True
    for i in range(a):
        f_all[i] = f_in[i]
        if not (np.isfinite(f_all[i]) and abs(f_all[i]) <= pax[2, i]):
            good = False
    if good:
        last_force[:] = f_all
    else:
        sc[6] += 1.0
        f_all[:] = last_force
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
    contact = (sc[3] == 0.0 and low_pass[ax] > 0.0 and sc[2] <= stop and x_d[ax] <= width
               and 0.0 <= sc[2] <= width)
    # ChiselingModel's entry re-sync of the proper feed-forward model.
    if contact and sc[7] == 0.0 and psc[12] != 0.0:
        ms[2, ax] = x_d[ax] + psc[13] * v_ax
    sc[7] = 1.0 if contact else 0.0
    # The outputs at t_k.
    f_v = low_pass.copy()
    limit = psc[9]
    out[0:a] = f_v
    out[a:2 * a] = ms[0]
    out[2 * a:3 * a] = ms[3]
    out[5 * a:6 * a] = ms[1]
    out[6 * a:7 * a] = ms[4]
    out[7 * a:8 * a] = ms[2]
    out[8 * a:9 * a] = ms[5]
    # Step 6: the models advance.
    mask = np.zeros(a, np.bool_)
    anchor = np.zeros(a)
    mask[ax] = contact
    anchor[ax] = sc[2]
    force[:] = f_all
    if a > nt:
        for i in range(nt, a):
            force[i] = min(max(f_all[i], -limit), limit)
        if contact and sc[5] == 0.0:
            rest_angle[nt:] = x_d[nt:]
        sc[5] = 1.0 if contact else 0.0
        for i in range(nt, a):
            mask[i] = contact
            anchor[i] = rest_angle[i]
    # SupportedObject.model_in_contact: the reference also by its own position.
    ref_mask = mask.copy()
    x_ref_ax = ms[0, ax]
    if (psc[11] != 0.0 and sc[3] == 0.0 and low_pass[ax] > 0.0 and sc[2] <= x_ref_ax
            and x_ref_ax <= width and 0.0 <= sc[2] <= width):
        ref_mask[ax] = True
    _advance_models(ms, coef, pax, 0, force, ref_mask, anchor)
    _advance_models(ms, coef, pax, 1, f_v, mask, anchor)
    _advance_models(ms, coef, pax, 2, f_v, mask, anchor)
    for i in range(a):
        low_pass[i] = pax[0, i] * low_pass[i] + pax[1, i] * force[i]
    out[3 * a:4 * a] = ms[0]
    out[4 * a:5 * a] = ms[3]
    o = 9 * a
    out[o], out[o + 1], out[o + 2], out[o + 3] = sc[2], 1.0 if contact else 0.0, sc[3], peak


def _model_step(f_in, x_d, ms, low_pass, last_force, rest_angle, sc, coef, pax, psc, out,
                force):
    """:func:`model_cycle`, the node's entry (one dispatch)."""
    model_cycle(f_in, x_d, ms, low_pass, last_force, rest_angle, sc, coef, pax, psc, out,
                force)


#: The kernels, each after those it calls (:func:`chisel_common.jit.jitted`).
KERNELS = ('_advance_models', 'model_cycle', '_model_step')
#: The package's ahead-of-time module (setup.py, :mod:`chisel_common.aot`): its
#: name, and the numba signature of each kernel it exports (the node's one call).
AOT = ('_model_aot', {'_model_step': 'void(f8[:], f8[:], f8[:, :], f8[:], f8[:], f8[:], f8[:],'
                                     ' f8[:, :, :, :], f8[:, :], f8[:], f8[:], f8[:])'})


def _warm_up(k):
    p = PackedModel(3)
    p.pax[2], p.psc[1], p.psc[10] = 1.0, 1.0, 3
    k._model_step(np.zeros(3), np.zeros(3), p.ms, p.low_pass, p.last_force, p.rest_angle, p.sc,
                  p.coef, p.pax, p.psc, np.zeros(output_width(3)), np.zeros(3))


_JIT = jit.Kernels(globals(), KERNELS, _warm_up)


def jit_kernels():
    """Return the kernels compiled by numba's JIT (the simulator's cycle calls ``model_cycle``).

    Raises as :class:`chisel_common.jit.Kernels` does.
    """
    return _JIT()


def kernels():
    """Return ``(kernels, engine)`` for a node: ``'aot'`` (the package's module) or ``'jit'``.

    Called when a :class:`CompiledModel` is built, so no compilation happens
    on the 1 kHz path; raises as :func:`chisel_common.jit.node_kernels` does.
    """
    return jit.node_kernels(__package__, AOT, _JIT, _warm_up)


def _block(i, doc):
    """Return a property: block ``i`` (``a`` floats) of a :class:`ModelValues` row, a list."""
    def get(self):
        a = self.num_axes
        return self.row[i * a:(i + 1) * a]
    return property(get, doc=doc)


class ModelValues:
    """One compiled cycle's outputs: the fields of ModelOutput the node publishes, as lists.

    Holds the kernel's output row (:func:`output_width` floats) and hands out
    each field as a list when it is read; :func:`~chisel_virtual_model.messages.output_bytes`
    encodes the row itself, so the node's cycle slices only what it publishes.
    """

    __slots__ = ('row', 'force_n', 'rejected', 'num_axes')

    def __init__(self, row, force, a, rejected):
        self.row, self.force_n, self.num_axes, self.rejected = row, force, a, rejected

    filtered_force_n = _block(0, 'list: The filtered force F_v per axis [N].')
    reference_position_m = _block(1, 'list: The proper model at t_k [m].')
    reference_velocity_m_s = _block(2, 'list: Its velocity [m/s].')
    reference_next_position_m = _block(3, 'list: The proper model at t_k+1 [m].')
    reference_next_velocity_m_s = _block(4, 'list: Its velocity [m/s].')
    feedforward_position_m = _block(5, 'list: The modified feed-forward model [m].')
    feedforward_velocity_m_s = _block(6, 'list: Its velocity [m/s].')
    proper_feedforward_position_m = _block(7, 'list: The proper feed-forward model [m].')
    proper_feedforward_velocity_m_s = _block(8, 'list: Its velocity [m/s].')

    @property
    def supported_position_m(self):
        """Float: where the supported object is [m]."""
        return self.row[9 * self.num_axes]

    @property
    def contact(self):
        """Bool: the chisel is on the tissue."""
        return self.row[9 * self.num_axes + 1] != 0.0

    @property
    def split(self):
        """Bool: the tissue has split."""
        return self.row[9 * self.num_axes + 2] != 0.0

    @property
    def blow_peak_n(self):
        """Float: the peak of a blow that ends this cycle [N] (0 otherwise)."""
        return self.row[9 * self.num_axes + 3]


class PythonModel:
    """The model's own cycle (``ChiselingModel.step``): the fallback of :class:`CompiledModel`."""

    #: What runs the cycle.
    kind = engine = 'python'

    def __init__(self, model, reason=''):
        self.model = model
        #: Why the compiled model does not run ('' when nothing prevents it).
        self.reason = reason

    def step(self, force_n, drive_position_m):
        """Return the cycle's :class:`ModelOutput` (the model's :meth:`step`)."""
        return self.model.step(force_n, drive_position_m)

    @contextlib.contextmanager
    def python(self):
        """Yield the Python model (it is the state of record)."""
        yield self.model


class CompiledModel:
    """One cycle of ``model`` (a ChiselingModel) as one numba call; its state in arrays.

    ``compiled``: ``(kernels, engine)`` to run (default :func:`kernels`).

    Raises
    ------
    ImportError
        Without a compiled kernel (:func:`kernels`).
    """

    kind = 'compiled'
    reason = ''

    def __init__(self, model, compiled=None):
        k, self.engine = kernels() if compiled is None else compiled
        self._kernel = k._model_step
        self.model = model
        self._p = pack_model(model)
        a = model.num_axes
        self._a = a
        self._f = np.zeros(a)
        self._x = np.zeros(a)
        self._out = np.zeros(output_width(a))
        self._force = np.zeros(a)

    def step(self, force_n, drive_position_m):
        """Return the cycle's outputs (:class:`ModelValues`, lists) and advance the state.

        ``force_n``: the sample per axis; ``drive_position_m``: the drive's position.
        """
        f, x = self._f, self._x
        f[:], x[:] = force_n, drive_position_m
        p = self._p
        rejected = p.sc[6]
        self._kernel(f, x, p.ms, p.low_pass, p.last_force, p.rest_angle, p.sc, p.coef, p.pax,
                     p.psc, self._out, self._force)
        return ModelValues(self._out.tolist(), self._force.tolist(), self._a,
                           p.sc[6] != rejected)

    @contextlib.contextmanager
    def python(self):
        """Yield the Python model with this state in it; take its state back afterwards.

        For what the node does with the model itself: reset or re-sync it, read
        its tissue, copy its state into a rebuilt model.
        """
        store_state(self._p, self.model)
        try:
            yield self.model
        finally:
            load_state(self._p, self.model)


def model_core(model):
    """Return the compiled model for ``model``, or its :class:`PythonModel` with the reason.

    The Python model runs without a compiled kernel (no ahead-of-time module
    and no numba, or ``CHISEL_NUMBA=0``) and when the kernel fails to compile
    or to run (as the simulator falls back).
    """
    try:
        compiled = kernels()
    except Exception as exc:  # ImportError: none; else it failed to compile or to run
        return PythonModel(model, f'{type(exc).__name__}: {exc}')
    return CompiledModel(model, compiled)
