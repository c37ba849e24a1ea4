"""Which thread runs which phase of the core inside the one-region driver.

Contract: called by every one of the ``nth`` threads of :mod:`granflow.dem.parallel.region` at
the same point of the step sequence (:func:`granflow.dem.integrate._advance`); nothing here
computes physics.

* :func:`_forces_of_range` - thread ``t`` computes the contact law of its own force range
  (:func:`granflow.dem.contact._range_forces`) and then publishes its "forces done" flag;
* :func:`_wait_for_earlier` - thread ``t`` waits until every range before its own has
  published (their rows hold the other entries on ``t``'s boundary disks);
* :func:`_rebuild_by_thread0` - thread 0 rebuilds the neighbour list while the others wait at a
  barrier; every thread returns the build's status.

Measured and dropped (docs/performance.md): waiting threads taking blocks of another range's
contact law, and the list build's rows and entries on all threads; without them a 2-thread
step of the benchmark cell took 0.995 and 1.022 (one run), 0.983 and 0.987 (another) of the
time with them, below the 5 % that earns code its place.
"""

from granflow._numba import jit
from granflow.dem.contact import _range_forces
from granflow.dem.neighbours import _rebuild
from granflow.dem.parallel.sync import R_FLAG, RED_STRIDE, S_STATUS, _barrier, _publish, _wait_for


@jit
def _forces_of_range(t, step, d, par, nl, rg, red):
    """Contact forces of force range ``t`` for ``step``, then its flag; the overlaps above
    the limit."""
    nbad = _range_forces(rg.frng[t], rg.frng[t + 1], d.P, d.F, par, nl)
    _publish(red, t * RED_STRIDE + R_FLAG, step)
    return nbad


@jit
def _wait_for_earlier(t, step, red):
    """Wait until every force range before ``t`` has finished its forces of ``step``."""
    for q in range(t):
        _wait_for(red, q * RED_STRIDE + R_FLAG, step)


@jit
def _rebuild_by_thread0(t, nth, d, par, nl, rg, bs, sync):
    """The list build (:func:`granflow.dem.neighbours._rebuild`) by thread 0 while the others
    wait; the status, the same on every thread."""
    if t == 0:
        sync[S_STATUS] = _rebuild(d, par, nl, rg, bs)
    _barrier(sync, nth)
    return sync[S_STATUS]
