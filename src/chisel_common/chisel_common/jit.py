"""numba, optional: the compiled cores' one import (docs/design.md, *Compiled cores*).

A kernel is a plain Python function in its module (``law_cycle`` in
``chisel_admittance.law_kernel``, ``model_cycle`` in
``chisel_virtual_model.model_kernel``, the simulator's ``_cycle`` in
``chisel_analysis.compiled``). Three things run it compiled:

- the ahead-of-time module a package builds with :mod:`chisel_common.aot`
  (the nodes: importing it loads neither numba nor LLVM);
- :class:`Kernels`, numba's JIT on demand (the simulator, and a node whose
  package was built without its ahead-of-time module);
- neither: each caller falls back to its Python cores when numba is missing,
  ``CHISEL_NUMBA=0`` is set, or a kernel fails to compile.

numba is imported on the first :func:`available` or :class:`Kernels` call,
not with this module: a node that runs an ahead-of-time kernel never imports
it (numba's import and LLVM's start take about 0.6 s and 100 MB when a
process compiles or loads a kernel).
"""

import importlib
import os
import types

__all__ = ['available', 'unavailable_reason', 'disabled', 'jitted', 'Kernels', 'node_kernels']

_NUMBA = []  # [module] once imported, [None, exc] if it cannot be


def disabled():
    """Return True when ``CHISEL_NUMBA=0`` turns every compiled core off (AOT and JIT)."""
    return os.environ.get('CHISEL_NUMBA', '1') == '0'


def _numba():
    """Return the numba module, importing it once; raise ImportError if it cannot be used."""
    if not _NUMBA:
        try:  # heavy and optional: a plain install runs without it
            if disabled():
                raise ImportError('CHISEL_NUMBA=0 in the environment')
            import numba
            _NUMBA.append(numba)
        except ImportError as exc:  # the Python cores are the fallback
            _NUMBA.extend((None, exc))
    if _NUMBA[0] is None:
        raise _NUMBA[1]
    return _NUMBA[0]


def available():
    """Return True when numba can be imported (and is not disabled); imports it."""
    try:
        _numba()
    except ImportError:
        return False
    return True


def unavailable_reason():
    """Return why numba cannot be used (a one-line string), or '' when it can."""
    try:
        _numba()
    except ImportError as exc:
        return f'{type(exc).__name__}: {exc}'
    return ''


def jitted(namespace, names, extra=None, cache=True):
    """Return numba dispatchers of the functions ``names`` of ``namespace``, as attributes.

    Each dispatcher compiles a copy of its function whose globals are
    ``namespace``'s, with every function of ``names`` (in order: a kernel
    after the ones it calls) replaced by its dispatcher and ``extra``
    (name -> dispatcher) added, so a kernel calls the others compiled. The
    module's own functions stay plain Python: the source of every way of
    running them (:mod:`chisel_common.aot` compiles the same copies).
    ``cache``: numba's on-disk cache (``__pycache__`` beside the source).

    Raises
    ------
    ImportError
        Without numba (:func:`available`).
    """
    njit = _numba().njit
    scope = dict(namespace)
    scope.update(extra or {})
    for name in names:
        f = namespace[name]
        copy = types.FunctionType(f.__code__, scope, f.__name__, f.__defaults__, f.__closure__)
        copy.__qualname__, copy.__doc__, copy.__module__ = f.__qualname__, f.__doc__, f.__module__
        scope[name] = njit(cache=cache)(copy)
    return types.SimpleNamespace(**{name: scope[name] for name in names})


class Kernels:
    """A module's kernels compiled by numba's JIT (or loaded from its cache) once per process.

    Calling it the first time makes the dispatchers (:func:`jitted`) and runs
    ``warm_up(kernels)``, which calls each kernel with the types of every
    real call, so no compilation happens on a 1 kHz path later; it returns
    the dispatchers. It raises ImportError without numba, and a kernel that
    failed to compile raises the same exception again on every later call
    instead of compiling again.

    Parameters
    ----------
    namespace : dict
        The module's globals.
    names : sequence of str
        Its kernels, each after the ones it calls.
    warm_up : callable
        ``warm_up(kernels)``.
    extra : callable, optional
        Returns name -> dispatcher of other modules' kernels these call.
    """

    def __init__(self, namespace, names, warm_up, extra=None):
        self._namespace, self._names = namespace, tuple(names)
        self._warm_up, self._extra = warm_up, extra
        self._kernels = None
        self._failed = None

    def __call__(self):
        """Return the dispatchers, compiled and warm; raise as the class says."""
        if self._kernels is not None:
            return self._kernels
        _numba()
        if self._failed is not None:
            raise self._failed
        try:
            kernels = jitted(self._namespace, self._names,
                             self._extra() if self._extra is not None else None)
            self._warm_up(kernels)
        except Exception as exc:
            self._failed = exc
            raise
        self._kernels = kernels
        return kernels


def node_kernels(package, aot, jit_kernels, warm_up):
    """Return ``(kernels, engine)`` of a node: the package's ahead-of-time module, else the JIT.

    Parameters
    ----------
    package : str
        The package of the kernel module (its ``__package__``).
    aot : tuple
        ``(module name, {kernel: signature})`` of the module the package builds
        (:mod:`chisel_common.aot`).
    jit_kernels : Kernels
        The module's JIT, used when the package was built without the module.
    warm_up : callable
        ``warm_up(kernels)``, run on the ahead-of-time module too: a module
        that does not take the node's calls (a stale build) raises here, at
        start, not on the 1 kHz path.

    Returns
    -------
    tuple
        ``(module or dispatchers, 'aot' or 'jit')``.

    Raises
    ------
    ImportError
        With ``CHISEL_NUMBA=0``, without the module and without numba, or if
        the module is there but does not load.
    """
    if disabled():
        raise ImportError('CHISEL_NUMBA=0 in the environment')
    name = f'{package}.{aot[0]}'
    try:
        module = importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name != name:
            raise
        return jit_kernels(), 'jit'
    warm_up(module)
    return module, 'aot'
