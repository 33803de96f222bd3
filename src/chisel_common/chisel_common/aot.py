"""Ahead-of-time builds of the nodes' kernels: one extension module per package (numba.pycc).

The model's and the law's packages build their kernel into an extension
module when they are built (``colcon build``, their setup.py: :func:`build_py`).
A node imports that module instead of numba: no numba import and no LLVM
at start (the node is built in 0.1 s instead of 0.7 s), about 100 MB less
resident memory, less to lock (docs/design.md, *Compiled cores*, "Ahead of
time").

The module is compiled from the same copies of the kernel functions as
numba's JIT compiles (:func:`chisel_common.jit.jitted`): one source, two
ways to compile it. A build that cannot make the module (numba or a C
compiler missing) says so in one line and goes on; the node then compiles
its kernel with the JIT at start, or runs its Python core
(:func:`chisel_common.jit.node_kernels`).

numba.pycc is deprecated in numba 0.68 (its pending-deprecation warning is
silenced here); requirements.txt pins that numba.
"""

import importlib
import os
import sys
import warnings

from chisel_common.jit import jitted

__all__ = ['compile_module', 'build_into', 'build_py']


def compile_module(kernel_module, output_dir):
    """Compile ``kernel_module``'s ahead-of-time module into ``output_dir``; return its path.

    ``kernel_module`` (a module) names its kernels in ``KERNELS`` (each after
    the ones it calls) and the module in ``AOT``: ``(name, {kernel:
    signature})``, the numba signature of each exported kernel.
    """
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')  # NumbaPendingDeprecationWarning: numba.pycc
        from numba.pycc import CC
    name, exports = kernel_module.AOT
    copies = jitted(vars(kernel_module), kernel_module.KERNELS, cache=False)
    cc = CC(name)
    cc.output_dir = str(output_dir)
    cc.verbose = False
    for kernel, signature in exports.items():
        cc.export(kernel, signature)(getattr(copies, kernel).py_func)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        cc.compile()
    return os.path.join(str(output_dir), name + _extension_suffix())


def _extension_suffix():
    import sysconfig
    return sysconfig.get_config_var('EXT_SUFFIX')


def build_into(build_lib, kernel_module_name):
    """Build the ahead-of-time module of ``kernel_module_name`` beside it in ``build_lib``.

    The kernel module is imported from ``build_lib`` (the sources being
    built). Returns the module's path, or None after one line on stderr
    saying why it was not built (the node then uses the JIT or Python).
    """
    package = kernel_module_name.rpartition('.')[0]
    out = os.path.join(build_lib, *package.split('.'))
    sys.path.insert(0, build_lib)
    try:
        module = importlib.import_module(kernel_module_name)
        path = compile_module(module, out)
    except Exception as exc:  # no numba, no compiler: the node falls back at start
        print(f'{package}: the ahead-of-time kernel module was not built'
              f' ({type(exc).__name__}: {" ".join(str(exc).split())}); the node will compile'
              f' its kernel at start with numba, or run its Python core', file=sys.stderr)
        return None
    finally:
        sys.path.remove(build_lib)
    return path


def build_py(kernel_module_name):
    """Return a setuptools ``build_py`` command that also builds ``kernel_module_name``'s module.

    For a package's setup.py: ``cmdclass={'build_py': build_py('pkg.kernel')}``.
    """
    from setuptools.command.build_py import build_py as _build_py

    class BuildPy(_build_py):
        """build_py, then the ahead-of-time kernel module into the build tree."""

        def run(self):
            super().run()
            build_into(os.path.abspath(self.build_lib), kernel_module_name)

    return BuildPy
