"""A cheaper start for a process whose numba kernels need no BLAS.

On its first call of any jitted function numba loads its NumPy implementations, and
one of them (``numba.np.arraymath``) probes for a BLAS by importing
``scipy.linalg.cython_blas``: the whole of ``scipy.linalg``, 0.35-0.45 s of CPU on the
2-core machine, a quarter of a loop node's start-up. The kernels of the plant and the
controller are scalar code and use no BLAS routine (no ``np.dot``, ``np.linalg``).

:func:`skip_blas_probe` lets that probe fail, as it fails where scipy is not
installed (a configuration numba supports: it then computes the few inner products it
would hand to BLAS with a loop of its own), and leaves ``scipy.linalg`` importable
afterwards: a later ``np.dot`` in a kernel compiled in this process still finds the
BLAS at its compile time (numba's ``ensure_blas``), and any Python code that imports
scipy.linalg gets it.
"""

from __future__ import annotations

import sys

_PROBED = "scipy.linalg.cython_blas"


def skip_blas_probe() -> bool:
    """Load numba's NumPy implementations with the BLAS probe failing; False (nothing
    done) when they are loaded already or scipy.linalg is imported anyway (no time to
    save)."""
    if "numba.np.arraymath" in sys.modules or _PROBED in sys.modules:
        return False
    sys.modules[_PROBED] = None  # an import of a module set to None raises ImportError
    try:
        import numba.np.arraymath  # noqa: F401
    finally:
        del sys.modules[_PROBED]
    return True
