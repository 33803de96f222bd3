"""The compiled law equals the Python law (docs/design.md, *Compiled cores*, "In the nodes").

Both ways of compiling the kernel are checked: numba's JIT, and the
ahead-of-time module the package builds (compiled here into a temporary
directory by the same :func:`chisel_common.aot.compile_module` as setup.py).
"""

import importlib.util

import numpy as np
import pytest

from chisel_admittance import law_kernel
from chisel_admittance.admittance_law import AdmittanceLaw
from chisel_admittance.law_kernel import CompiledLaw, PythonLaw, law_core
from chisel_admittance.parameters import ADMITTANCE_PARAMETERS, make_admittance_law
from chisel_admittance.phase_lead import PhaseLead
from chisel_common import jit, testing

needs_numba = pytest.mark.skipif(not jit.available(),
                                 reason=f'numba unavailable: {jit.unavailable_reason()}')


@pytest.fixture(scope='module')
def aot_module(tmp_path_factory):
    """The law's ahead-of-time module, built as setup.py builds it, loaded from its file."""
    return testing.build_aot(law_kernel, tmp_path_factory.mktemp('aot'))


@pytest.fixture(params=['jit', 'aot'])
def compiled(request):
    """``(kernels, engine)`` of either way of compiling the law's kernel."""
    if request.param == 'jit':
        return law_kernel.jit_kernels(), 'jit'
    return request.getfixturevalue('aot_module'), 'aot'


DEFAULTS = {p.name: p.default for p in ADMITTANCE_PARAMETERS}


def _states(law):
    groups = getattr(law, 'laws', (law,))
    return [g.phase_lead.q + g.mf_lead.q + g.mf_lead.s for g in groups], law.weights


def _inputs(rng, axes, k):
    """One cycle's six inputs: errors of mm to m, limits and the integral's hold reached."""
    x_ref, x_d, v_ff, v_ffp, v_ref = (rng.normal(0.0, 0.01, axes) for _ in range(5))
    if k % 7 == 0:
        x_ref = x_ref * 100.0  # large errors: the command limit acts
    if k % 5 == 0:
        v_ref = v_ref * 1e-3   # slow reference: the integral grows
    v_next = v_ref + rng.normal(0.0, 1e-4, axes)
    return [a.tolist() for a in (x_ref, x_d, v_ff, v_ffp, v_ref, v_next)]


@needs_numba
@pytest.mark.parametrize('axes', [3, 5])
@pytest.mark.parametrize('controller', ['two_dof', 'conventional', 'model_following'])
def test_compiled_law_equals_the_python_law(axes, controller, compiled):
    values = dict(DEFAULTS, axes=axes, controller=controller)
    compiled_law, python_law = make_admittance_law(values), make_admittance_law(values)
    reference = PythonLaw(python_law)
    compiled = CompiledLaw(compiled_law, compiled)
    other = 'two_dof' if controller == 'model_following' else 'model_following'
    rng = np.random.default_rng(7)
    rejected = 0
    for k in range(2000):
        inputs = _inputs(rng, axes, k)
        if k == 500:  # a live switch: the weights ramp over switch_ramp_s
            compiled_law.select(other)
            python_law.select(other)
        if k == 1200:  # the node's restart after a trip, on the Python side
            compiled_law.restart(inputs[0])
            python_law.restart(inputs[0])
        if k in (1500, 1501):
            inputs[k - 1500 + 2][axes - 1] = float('nan')
        u, r = compiled.command(*inputs)
        u_ref, r_ref = reference.command(*inputs)
        assert r == r_ref, k
        rejected += r
        np.testing.assert_allclose(u, u_ref, rtol=0.0, atol=1e-12, err_msg=f'cycle {k}')
        (states, weights), (states_ref, weights_ref) = _states(compiled_law), _states(python_law)
        np.testing.assert_allclose(np.concatenate(states), np.concatenate(states_ref),
                                   rtol=0.0, atol=1e-12, err_msg=f'cycle {k}')
        assert weights == weights_ref, k
    assert rejected == 2
    # The run reached what it was meant to: the limit, the end of the ramp.
    assert python_law.weights == tuple(1.0 if c == other else 0.0
                                       for c in ('two_dof', 'conventional', 'model_following'))


@needs_numba
def test_a_state_set_on_the_python_side_is_taken_at_the_next_cycle(compiled):
    law = make_admittance_law(dict(DEFAULTS, axes=5))
    compiled = CompiledLaw(law, compiled)
    inputs = [[0.001] * 5] * 6
    compiled.command(*inputs)
    law.laws[1].phase_lead.q = [0.5, -0.5]   # as copy_state_from assigns it
    twin = make_admittance_law(dict(DEFAULTS, axes=5))
    twin.copy_state_from(law)
    u, _ = compiled.command(*inputs)
    np.testing.assert_allclose(u, PythonLaw(twin).command(*inputs)[0], rtol=0.0, atol=1e-12)


def test_a_law_without_model_following_runs_python_and_says_why():
    law = AdmittanceLaw(PhaseLead())
    core = law_core(law)
    assert isinstance(core, PythonLaw) and core.kind == 'python'
    reason = 'the compiled law needs every group with its model-following parts'
    assert core.reason == (reason if jit.available() else jit.unavailable_reason())


@pytest.mark.parametrize('how', ['import_fails', 'env_disables'])
def test_a_node_without_numba_says_so_once_and_runs_the_python_law(how):
    proc = testing.node_without_numba('chisel_admittance.admittance_node', 'AdmittanceNode', how)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[0] == 'core python python'
    lines = [line for line in proc.stderr.splitlines() if 'compiled law unavailable' in line]
    assert len(lines) == 1, proc.stderr
    assert 'the Python law runs' in lines[0]
    assert ('CHISEL_NUMBA=0' in lines[0]) == (how == 'env_disables')


@needs_numba
def test_a_node_runs_the_compiled_law():
    import rclpy
    from chisel_admittance.admittance_node import AdmittanceNode
    rclpy.init(args=['--ros-args', '-p', 'timing_mode:=realtime', '-p', 'axes:=5'])
    try:
        node = AdmittanceNode()
        assert node.core.kind == 'compiled' and node.core.law is node.law
        # The package's sources (its own tests) have no module built; an install has.
        built = importlib.util.find_spec(f'chisel_admittance.{law_kernel.AOT[0]}') is not None
        assert node.core.engine == ('aot' if built else 'jit')
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


@needs_numba
def test_a_kernel_that_fails_to_compile_runs_the_python_law_and_says_why(monkeypatch):
    def fails(kernels):
        raise RuntimeError('no code generated')
    monkeypatch.setattr(law_kernel, 'AOT', ('_no_such_module_aot', {}))  # so: the JIT
    failing = jit.Kernels(vars(law_kernel), law_kernel.KERNELS, fails)
    monkeypatch.setattr(law_kernel, '_JIT', failing)
    core = law_core(make_admittance_law(DEFAULTS))
    assert isinstance(core, PythonLaw) and core.reason == 'RuntimeError: no code generated'
