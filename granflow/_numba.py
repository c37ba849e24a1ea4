"""The one place where numba compilation options live.

Every kernel in granflow is compiled through :func:`jit` (serial) or :func:`pjit`
(``parallel=True``)
so that caching and floating-point semantics are uniform. ``fastmath`` is off: results must be
reproducible and IEEE-exact across runs; set ``GRANFLOW_FASTMATH=1`` to experiment.
"""

import os

import numba

FASTMATH = os.environ.get("GRANFLOW_FASTMATH", "0") == "1"
OPTIONS = {"cache": True, "fastmath": FASTMATH, "nogil": True, "error_model": "numpy"}


def jit(func=None, **overrides):
    """``numba.njit`` with granflow's options (serial kernel)."""
    opts = {**OPTIONS, **overrides}
    if func is None:
        return lambda f: numba.njit(**opts)(f)
    return numba.njit(**opts)(func)


def pjit(func=None, **overrides):
    """``numba.njit(parallel=True)`` with granflow's options (kernel with ``prange`` loops)."""
    return jit(func, parallel=True, **overrides)


def set_threads(threads: int) -> int:
    """Set the number of numba threads (clipped to what numba was started with); return it."""
    threads = max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS))
    numba.set_num_threads(threads)
    return threads
