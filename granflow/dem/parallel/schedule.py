"""Where the threads of the one-region driver meet inside the step sequence.

Contract: called by every one of the ``nth`` threads of the one-region driver
(:func:`granflow.dem.step._advance_par`) at the same point of the step sequence
(:func:`granflow.dem.step._advance`), which decides which thread computes what (each thread
its own force range's forces, thread 0 the list build); these functions only order the
threads. Nothing here computes or imports physics.

* :func:`_forces_done` - thread ``t`` publishes its "forces done" flag for ``step``;
* :func:`_wait_for_earlier` - thread ``t`` waits until every range before its own has
  published (their rows hold the other entries on ``t``'s boundary disks);
* :func:`_status_of_thread0` - every thread returns the status thread 0 computed (the list
  build, while the others wait at a barrier).

A waiting thread does not take over another range's work, and the list build runs on thread
0 alone: neither gains 5 % of a 2-thread step (docs/performance.md, "What each parallel piece
buys").
"""

from granflow._numba import jit
from granflow.dem.parallel.sync import R_FLAG, RED_STRIDE, S_STATUS, _barrier, _publish, _wait_for


@jit
def _forces_done(t, step, red):
    """Force range ``t`` has finished its contact forces of ``step``."""
    _publish(red, t * RED_STRIDE + R_FLAG, step)


@jit
def _wait_for_earlier(t, step, red):
    """Wait until every force range before ``t`` has finished its forces of ``step``."""
    for q in range(t):
        _wait_for(red, q * RED_STRIDE + R_FLAG, step)


@jit
def _status_of_thread0(t, nth, status, sync):
    """``status`` of thread 0, on every thread once all have arrived (a barrier)."""
    if t == 0:
        sync[S_STATUS] = status
    _barrier(sync, nth)
    return sync[S_STATUS]
