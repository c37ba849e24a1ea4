"""The list build of :mod:`granflow.dem.neighbours` on the threads of one parallel region.

Contract: :func:`_rebuild_shared` is called by all ``nth`` threads of the region at the same
point of the step; it runs the build's phases between barriers (the sort and the copy of the
old list by thread 0, the rows and the entries by all threads on equal chunks of the cells and
of the disks, the transpose and the force ranges by thread 0) and returns the same status to
every thread. The rows and entries do not depend on the chunks, so the list is the one of
:func:`granflow.dem.neighbours._rebuild` bit for bit. More cells than the shared cell buffer
``bs.cstart`` holds: thread 0 builds alone.
"""

from granflow._numba import jit
from granflow.dem.neighbours import (
    _fill_range,
    _rebuild_begin,
    _rebuild_end,
    _rebuild_starts,
    _rows_range,
)
from granflow.dem.parallel.ranges import _chunk
from granflow.dem.parallel.sync import S_STATUS, _barrier, _reduce
from granflow.dem.state import ERR_ROW_OVERFLOW, OK


@jit
def _rebuild_shared(t, nth, phase, d, par, nl, rg, bs, sw):
    """Thread ``t``'s part of the list build; returns (status, reductions so far)."""
    sync = sw.sync
    info = bs.info
    n = d.P.shape[0]
    cap = nl.nbr.shape[0]
    if t == 0:
        st, cst, ncx, ncy = _rebuild_begin(d, par, nl, bs)
        ncell = cst.shape[0] - 1
        info[0] = ncx
        info[1] = ncy
        info[2] = ncell
        info[3] = 1 if ncell < bs.cstart.shape[0] else 0
        if st == OK and info[3] == 1:
            for c in range(ncell + 1):
                bs.cstart[c] = cst[c]
        elif st == OK:  # more cells than the shared buffer holds: finish alone
            nover = _rows_range(0, ncell, d.nf, d.P, par, cst, bs.citems, ncx, ncy, nl.W, bs.tmp,
                                bs.tc)  # fmt: skip
            st = ERR_ROW_OVERFLOW if nover > 0 else _rebuild_starts(bs.tc, nl.rstart, cap)
            if st == OK:
                _fill_range(0, n, d, par, nl, bs)
                _rebuild_end(d, nl, rg)
        sync[S_STATUS] = st
    _barrier(sync, nth)
    if sync[S_STATUS] != OK or info[3] == 0:
        return sync[S_STATUS], phase
    c0, c1 = _chunk(t, nth, info[2])
    nover = _rows_range(c0, c1, d.nf, d.P, par, bs.cstart, bs.citems, info[0], info[1], nl.W,
                        bs.tmp, bs.tc)  # fmt: skip
    nover, _b, _c = _reduce(sw, t, nth, phase, nover, 0, 0)
    phase += 1
    if t == 0:
        sync[S_STATUS] = ERR_ROW_OVERFLOW if nover > 0 else _rebuild_starts(bs.tc, nl.rstart, cap)
    _barrier(sync, nth)
    if sync[S_STATUS] != OK:
        return sync[S_STATUS], phase
    d0, d1 = _chunk(t, nth, n)
    _fill_range(d0, d1, d, par, nl, bs)
    _barrier(sync, nth)
    if t == 0:
        _rebuild_end(d, nl, rg)
    _barrier(sync, nth)
    return OK, phase
