"""The one place where numba compilation options live.

Every kernel in granflow is compiled through :func:`jit` (serial) or :func:`pjit`
(``parallel=True``)
so that caching and floating-point semantics are uniform. ``fastmath`` is off: results must be
reproducible and IEEE-exact across runs; set ``GRANFLOW_FASTMATH=1`` to experiment.
"""

import os

import numba
from numba import types
from numba.extending import intrinsic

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


@intrinsic
def float_bits(typingctx, x):
    """The bits of a float64 as an int64 (``np.float64(x).view(np.int64)``, which numba does not
    allow on scalars): a register bitcast, so loops using it still vectorise."""
    if x != types.float64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], context.get_value_type(types.int64))

    return types.int64(types.float64), codegen
