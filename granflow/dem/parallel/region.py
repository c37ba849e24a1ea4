"""The one-region driver: the step sequence on ``nth`` threads in one parallel region.

Contract: :func:`_advance_par` runs :func:`granflow.dem.integrate._advance` for threads
``t = 0 .. nth-1`` of one ``prange(nth)`` (one numba thread each, one force range each:
``rg.frng`` holds ``nth`` ranges), writing ``w.out = (status, steps done, rows)``. It
computes nothing itself. Needs ``numba.get_num_threads() == nth``, ``w.sync`` zeros of
:data:`granflow.dem.parallel.sync.SYNC_SIZE`, ``w.red`` zeros of ``nth * RED_STRIDE`` and
``w.out[0] = NOT_RUN``; ``w.out`` is left at ``NOT_RUN`` (and
nothing changed) when the threads could not all run at once (a bounded check-in, for a
threading layer that would run the iterations one after another). The result is
bit-identical to ``_advance`` on one thread.

Why one region: numba has no barrier inside a ``prange``; one region per phase costs 5-8 us
of launch and join per phase with numba's ``omp`` layer, against ~0.35 us for one spin
barrier (docs/performance.md has the measurements).
"""

from numba import prange

from granflow._numba import pjit
from granflow.dem.integrate import State, Work, _advance
from granflow.dem.neighbours import BuildSpace
from granflow.dem.parallel.sync import CHECKIN_SPINS, _check_in
from granflow.dem.state import Disks, NeighbourList, Ranges


@pjit
def _advance_par(nth, nsteps, law, ts_every, s, w, ts):
    """:func:`granflow.dem.integrate._advance` on ``nth`` threads (module docstring)."""
    # numba cannot pass tuples of arrays into the body of a parallel loop: the structures are
    # taken apart here and put together again in the body (views, nothing is copied)
    nf, it0, P, F, mass, ids, x0top = s.d
    W, rstart, nbr, nbi, EH, PF, tstart, tidx, xref, yref = s.nl
    frng, bnd, bstart = s.rg
    par, wall, ctr = s.par, s.wall, s.ctr
    citems, perm, tc, tmp, old_start, old_nbr, old_hist = w.bs
    sync, red, out, prof = w.sync, w.red, w.out, w.prof
    for t in prange(nth):
        if _check_in(sync, nth, CHECKIN_SPINS):
            st = State(
                Disks(nf, it0, P, F, mass, ids, x0top), par, wall, ctr,
                NeighbourList(W, rstart, nbr, nbi, EH, PF, tstart, tidx, xref, yref),
                Ranges(frng, bnd, bstart),
            )  # fmt: skip
            bs = BuildSpace(citems, perm, tc, tmp, old_start, old_nbr, old_hist)
            wk = Work(bs, sync, red, out, prof)
            status, done, rows = _advance(t, nth, nsteps, law, ts_every, st, wk, ts)
            if t == 0:
                out[0] = status
                out[1] = done
                out[2] = rows
