"""numba, optional: the one import of the compiled cores (docs/design.md, *Compiled cores*).

numba is a heavy dependency: the simulator's compiled cycle
(``chisel_analysis.compiled``) and the nodes' compiled steps
(``chisel_admittance.law_kernel``) import it through here, and each falls back
to its Python cores when :func:`available` is False: numba is not installed,
or ``CHISEL_NUMBA=0`` is set in the environment.
"""

import os

__all__ = ['available', 'unavailable_reason', 'njit', 'Warmup']

try:  # numba: heavy and optional (a plain install runs without it)
    if os.environ.get('CHISEL_NUMBA', '1') == '0':
        raise ImportError('CHISEL_NUMBA=0 in the environment')
    from numba import njit
    _IMPORT_ERROR = None
except ImportError as exc:  # the Python cores are the fallback
    njit, _IMPORT_ERROR = None, exc


def available():
    """Return True when numba can be imported (and is not disabled)."""
    return _IMPORT_ERROR is None


def unavailable_reason():
    """Return why numba cannot be used (a one-line string), or '' when it can."""
    return '' if _IMPORT_ERROR is None else f'{type(_IMPORT_ERROR).__name__}: {_IMPORT_ERROR}'


class Warmup:
    """Compile (or load from numba's cache) a module's kernels once per process.

    Calling it runs ``warm_up()`` (which calls each kernel with the types of
    every real call) the first time, so no compilation happens on a 1 kHz path
    later. It raises ImportError without numba, and a kernel that failed to
    compile raises the same exception again on every later call instead of
    compiling again.
    """

    def __init__(self, warm_up):
        self._warm_up = warm_up
        self._done = False
        self._failed = None

    def __call__(self):
        """Warm the kernels up unless done; raise as the class says."""
        if not available():
            raise ImportError(unavailable_reason())
        if self._failed is not None:
            raise self._failed
        if not self._done:
            try:
                self._warm_up()
            except Exception as exc:
                self._failed = exc
                raise
            self._done = True
