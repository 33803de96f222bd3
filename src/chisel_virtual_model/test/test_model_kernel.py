"""The compiled model equals the Python model (docs/design.md, *Compiled cores*, "In the nodes").

The simulator's compiled cycle runs the same kernel and is checked against the
Python cores on every scenario (src/chisel_analysis/test/test_compiled.py);
here the node's side: :class:`CompiledModel` with its state written back and
taken again around what the node does with the Python model itself, run by
both ways of compiling the kernel: numba's JIT, and the ahead-of-time module
the package builds (compiled here into a temporary directory as setup.py does).
"""

import importlib.util
import math

import numpy as np
import pytest

from chisel_common import jit, testing
from chisel_common.wire import graph_layouts
from chisel_virtual_model import model_kernel
from chisel_virtual_model.messages import output_bytes
from chisel_virtual_model.model_kernel import CompiledModel, PythonModel, model_core
from chisel_virtual_model.parameters import VIRTUAL_MODEL_PARAMETERS, make_chiseling_model

needs_numba = pytest.mark.skipif(not jit.available(),
                                 reason=f'numba unavailable: {jit.unavailable_reason()}')

DEFAULTS = {p.name: p.default for p in VIRTUAL_MODEL_PARAMETERS}


@pytest.fixture(scope='module')
def aot_module(tmp_path_factory):
    """The model's ahead-of-time module, built as setup.py builds it, loaded from its file."""
    return testing.build_aot(model_kernel, tmp_path_factory.mktemp('aot'))


@pytest.fixture(params=['jit', 'aot'])
def compiled(request):
    """``(kernels, engine)`` of either way of compiling the model's kernel."""
    if request.param == 'jit':
        return model_kernel.jit_kernels(), 'jit'
    return request.getfixturevalue('aot_module'), 'aot'


FIELDS = ('force_n', 'filtered_force_n', 'reference_position_m', 'reference_velocity_m_s',
          'reference_next_position_m', 'reference_next_velocity_m_s', 'feedforward_position_m',
          'feedforward_velocity_m_s', 'proper_feedforward_position_m',
          'proper_feedforward_velocity_m_s', 'supported_position_m', 'contact', 'split',
          'blow_peak_n', 'rejected')


def _params(axes):
    values = dict(DEFAULTS)
    values['axes'] = axes
    return values


def _force(k, axes, rng):
    """A push onto the tissue along y with a mallet blow every 600 cycles; noise elsewhere."""
    f = rng.normal(0.0, 0.5, axes)
    f[1] = 3.0 + (900.0 * math.sin(math.pi * (k % 600) / 8.0) if k % 600 < 8 else 0.0)
    if axes == 5:
        f[3:] = rng.normal(0.0, 2.0, 2)
        if 2000 <= k < 2100:
            f[3] = 40.0   # beyond the torque limit: clipped
    if k == 1300:
        f[0] = math.nan   # rejected: the last good sample instead
    if k == 1301:
        f[2] = 5000.0     # beyond the force range: rejected
    if 3000 <= k < 3400:
        f[0] = 900.0      # pushed into the x wall
    return f.tolist()


def _state(model):
    groups = [model] + ([model.rotation] if model.rotation is not None else [])
    values = []
    for g in groups:
        for vm in (g.reference, g.feedforward, g.proper_feedforward):
            values += vm.x + vm.v
        values += g.low_pass.values
    values += model.last_force
    values += [model.blow_detector.in_blow, model.blow_detector.peak_n,
               model.supported_object.position_m, model.supported_object.split,
               model._last_drive_position_m, model.rejected_samples, model._was_in_contact]
    if model.rotation is not None:
        values += model.rotation.rest_angle_rad + [model.rotation.in_cut]
    return np.array(values, dtype=float)


@needs_numba
@pytest.mark.parametrize('axes', [3, 5])
def test_compiled_model_equals_the_python_model(axes, compiled):
    compiled_model, python_model = (make_chiseling_model(_params(axes)) for _ in range(2))
    fast, reference = CompiledModel(compiled_model, compiled), PythonModel(python_model)
    layouts = graph_layouts(axes)
    rng = np.random.default_rng(3)
    x_d = [0.0] * axes
    reached = set()
    for k in range(4000):
        force = _force(k, axes, rng)
        if k == 2500:  # the node re-syncs the models to the drive
            for core in (fast, reference):
                with core.python() as model:
                    model.resync(x_d, [0.01] * axes)
        out, want = fast.step(force, x_d), reference.step(force, x_d)
        for name in FIELDS:
            np.testing.assert_allclose(np.asarray(getattr(out, name), dtype=float),
                                       np.asarray(getattr(want, name), dtype=float),
                                       rtol=0.0, atol=1e-12, err_msg=f'{name}, cycle {k}')
        assert output_bytes(k, out, layouts, 3) == output_bytes(k, want, layouts, 3)
        reached |= {name for name in ('contact', 'split', 'rejected') if getattr(want, name)}
        if want.blow_peak_n > 0.0:
            reached.add('blow')
        # An ideal drive a period behind the reference, its last command held.
        x_d = list(want.reference_position_m)
    with fast.python() as model:
        np.testing.assert_allclose(_state(model), _state(python_model), rtol=0.0, atol=1e-12)
    assert reached == {'contact', 'split', 'rejected', 'blow'}


@needs_numba
def test_a_rebuilt_model_continues_from_the_compiled_state(compiled):
    # A live parameter change: the node copies the running state into the new
    # model (ChiselingModel.copy_state_from) and compiles that one.
    model = make_chiseling_model(_params(5))
    core = CompiledModel(model, compiled)
    twin = make_chiseling_model(_params(5))
    rng = np.random.default_rng(5)
    for k in range(700):
        force = _force(k, 5, rng)
        core.step(force, [0.0] * 5)
        twin.step(force, [0.0] * 5)
    rebuilt = make_chiseling_model(dict(_params(5), **{'low_pass.cutoff_rad_s': 20.0}))
    with core.python() as old:
        rebuilt.copy_state_from(old)
    reference = make_chiseling_model(dict(_params(5), **{'low_pass.cutoff_rad_s': 20.0}))
    reference.copy_state_from(twin)
    new_core = CompiledModel(rebuilt, compiled)
    force = _force(700, 5, rng)
    out, want = new_core.step(force, [0.0] * 5), reference.step(force, [0.0] * 5)
    np.testing.assert_allclose(out.reference_next_position_m, want.reference_next_position_m,
                               rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(out.filtered_force_n, want.filtered_force_n, rtol=0.0, atol=1e-12)


@pytest.mark.parametrize('how', ['import_fails', 'env_disables'])
def test_a_node_without_numba_says_so_once_and_runs_the_python_model(how):
    proc = testing.node_without_numba('chisel_virtual_model.virtual_model_node',
                                      'VirtualModelNode', how)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[0] == 'core python python'
    lines = [line for line in proc.stderr.splitlines() if 'compiled model unavailable' in line]
    assert len(lines) == 1, proc.stderr
    assert 'the Python model runs' in lines[0]
    assert ('CHISEL_NUMBA=0' in lines[0]) == (how == 'env_disables')


def test_without_numba_the_core_is_the_model_itself():
    model = make_chiseling_model(_params(3))
    core = model_core(model)
    if jit.available():
        assert isinstance(core, CompiledModel) and core.model is model
        # The package's sources (its own tests) have no module built; an install has.
        built = importlib.util.find_spec(f'chisel_virtual_model.{model_kernel.AOT[0]}')
        assert core.engine == ('aot' if built is not None else 'jit')
    else:
        assert isinstance(core, PythonModel) and core.reason == jit.unavailable_reason()


@needs_numba
def test_a_kernel_that_fails_to_compile_runs_the_python_model_and_says_why(monkeypatch):
    def fails(kernels):
        raise RuntimeError('no code generated')
    monkeypatch.setattr(model_kernel, 'AOT', ('_no_such_module_aot', {}))  # so: the JIT
    failing = jit.Kernels(vars(model_kernel), model_kernel.KERNELS, fails)
    monkeypatch.setattr(model_kernel, '_JIT', failing)
    core = model_core(make_chiseling_model(_params(3)))
    assert isinstance(core, PythonModel) and core.reason == 'RuntimeError: no code generated'
