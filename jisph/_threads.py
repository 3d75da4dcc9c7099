"""The BLAS thread pool under compiled steps (docs/performance.md, *BLAS threads*).

On the CPU, jaxlib's LAPACK kernels (the two-level preconditioner's Cholesky factor) call the
OpenBLAS that SciPy ships. Its own thread pool then competes with XLA's for the same cores
inside every step: measured on a 2-core CPU, the factor of a 116-slot coarse matrix took 9 ms
per step that way against 0.3 ms alone. jisph therefore limits the BLAS pools of the process
to one thread when it is imported.
"""

from __future__ import annotations

import os

#: environment variable: a positive integer sets the BLAS pools' threads, ``keep`` leaves them
#: alone (as does an ``OPENBLAS_NUM_THREADS`` set by the user)
ENV = "JISPH_BLAS_THREADS"


def blas_threads_wanted(environ=os.environ) -> int | None:
    """The BLAS threads jisph sets on import: None where the user keeps their own setting."""
    value = environ.get(ENV)
    if value is None:
        return None if "OPENBLAS_NUM_THREADS" in environ else 1
    if value.strip().lower() == "keep":
        return None
    try:
        n = int(value)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"{ENV} = {value!r} must be a positive integer or 'keep'")
    return n


def limit_blas_threads(environ=os.environ) -> int | None:
    """Limit the process's BLAS pools (:func:`blas_threads_wanted`); returns the limit set."""
    n = blas_threads_wanted(environ)
    if n is None:
        return None
    try:
        import scipy.linalg.cython_lapack  # noqa: F401  (loads the OpenBLAS jaxlib calls)
        from threadpoolctl import threadpool_limits
    except ImportError:  # nothing to limit without them
        return None
    threadpool_limits(limits=n, user_api="blas")
    return n
