"""The installed nodes run the kernels their packages built ahead of time, without numba.

docs/design.md, *Compiled cores*, "Ahead of time": ``colcon build`` compiles the
model's and the law's kernel into an extension module of each package
(chisel_common.aot); the node imports it, and neither numba nor LLVM. The
package tests check the module's results against the Python cores (built
there into a temporary directory); here, that the install has it and the node
uses it. Each node is built in a fresh interpreter in which numba cannot be
imported at all.
"""

import pytest

from chisel_common import testing

NODES = [('chisel_admittance.admittance_node', 'AdmittanceNode'),
         ('chisel_virtual_model.virtual_model_node', 'VirtualModelNode')]


@pytest.mark.parametrize('module, node_class', NODES, ids=[n[1] for n in NODES])
def test_an_installed_node_runs_its_ahead_of_time_kernel_without_numba(module, node_class):
    proc = testing.node_without_numba(module, node_class, 'aot_only')
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == ['core compiled aot', 'numba loaded False'], proc.stderr
    assert 'unavailable' not in proc.stderr


@pytest.mark.parametrize('module, node_class', NODES, ids=[n[1] for n in NODES])
def test_without_the_module_and_numba_the_installed_node_runs_python(module, node_class):
    proc = testing.node_without_numba(module, node_class, 'import_fails')
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[0] == 'core python python'
    assert sum('unavailable' in line for line in proc.stderr.splitlines()) == 1, proc.stderr
