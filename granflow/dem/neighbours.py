"""The Verlet list: cells, rows, the carry-over of the tangential springs, the transpose.

Contract: :func:`_rebuild` re-sorts the flowing disks by cell and rebuilds the half list of
:mod:`granflow.dem.state` (every pair j > i closer than ``r_i + r_j + skin``, history carried
over, its transpose, the reference positions of the skin test); it returns a status code. The
force ranges of the new list are the caller's (:func:`granflow.dem.step._build_list`). It runs
as phases in order (:func:`_rebuild_begin`: cells, sort, copy of the old list;
:func:`_rows_range`: row lengths; :func:`_rebuild_starts`; :func:`_fill_range`: the entries
with their carried-over springs and gamma_n; :func:`_rebuild_end`: transpose, reference
positions). ``bs`` is the build workspace (:class:`BuildSpace`, allocated by
:class:`granflow.dem.system.System`).

The sort keeps the slots of neighbours close (cells in rows of constant y), whatever the mixing
of the flow: locality for the pair loop and few boundary disks between force ranges.
``ids[slot]`` follows the disks; wall disks keep their slots. The list is rebuilt when a disk
moved more than skin/2 since the last build, so every contact is in it.
"""

from collections import namedtuple

import numpy as np

from granflow._numba import jit
from granflow.dem.contact import _gamma_n
from granflow.dem.geometry import _min_image
from granflow.dem.state import (
    DASH,
    ERR_EXTENT,
    ERR_ROW_OVERFLOW,
    GAMMA_N,
    HIST,
    OK,
    R,
    X,
    Y,
)

#: the list build's workspace: cell items, the sort permutation (new slot -> old), row lengths
#: and rows (``W`` per disk), the old list (row starts, partners, springs)
BuildSpace = namedtuple("BuildSpace", "citems perm row_len tmp old_start old_nbr old_hist")


@jit
def _cell_list(P, par, n):
    """Counting sort of disks into cells; returns (cstart, citems, cell, ncx, ncy, ok)."""
    L = par[0].L_x
    c = par[0].cell
    ymin = 1e300
    ymax = -1e300
    for i in range(n):
        yi = P[i, Y]
        if yi < ymin:
            ymin = yi
        if yi > ymax:
            ymax = yi
    ok = True
    if not (ymax - ymin < 1e6):
        ok = False
        ymin = 0.0
        ymax = 1.0
    ncx = max(1, int(L / c))
    wx = L / ncx
    ncy = int((ymax - ymin) / c) + 1
    ncell = ncx * ncy
    cell = np.empty(n, np.int64)
    cstart = np.zeros(ncell + 1, np.int64)
    for i in range(n):
        cx = int(P[i, X] / wx)
        if cx >= ncx:
            cx = ncx - 1
        elif cx < 0:
            cx = 0
        cy = int((P[i, Y] - ymin) / c)
        if cy >= ncy:
            cy = ncy - 1
        elif cy < 0:
            cy = 0
        k = cy * ncx + cx
        cell[i] = k
        cstart[k + 1] += 1
    for k in range(ncell):
        cstart[k + 1] += cstart[k]
    fill = cstart[:-1].copy()
    citems = np.empty(n, np.int64)
    for i in range(n):
        k = cell[i]
        citems[fill[k]] = i
        fill[k] += 1
    return cstart, citems, cell, ncx, ncy, ok


@jit
def _rows_range(c0, c1, nf, P, par, cstart, citems, ncx, ncy, W, tmp, row_len):
    """Rows of the disks in cells c0 <= c < c1: the disks j > i within r_i + r_j + skin of each
    flowing disk i into ``tmp[i*W:(i+1)*W]`` (count in ``row_len[i]``, capped at W; wall disks get
    empty rows); returns the number of rows over W.

    The candidates of a cell (its 3 x 3 neighbourhood, at most 256) are copied once into a buffer
    shared by the disks of the cell, and the test is branch-free: short loops over single cells
    and unpredictable branches cost more than the distance tests.
    """
    L = par[0].L_x
    half = 0.5 * L
    skin = par[0].skin
    ncap = 256
    cj = np.empty(ncap, np.int64)
    cx_ = np.empty(ncap)
    cy_ = np.empty(ncap)
    cr_ = np.empty(ncap)
    nover = 0
    for kc in range(c0, c1):
        if cstart[kc] == cstart[kc + 1]:
            continue
        cy0 = kc // ncx
        cx0 = kc - cy0 * ncx
        nc = 0
        for ddy in range(-1, 2):
            cy = cy0 + ddy
            if cy < 0 or cy >= ncy:
                continue
            for ddx in range(-1, 2):
                cx = cx0 + ddx
                if cx < 0:
                    cx += ncx
                elif cx >= ncx:
                    cx -= ncx
                k2 = cy * ncx + cx
                for a in range(cstart[k2], cstart[k2 + 1]):
                    if nc == ncap:  # impossible without huge overlaps: report as overflow
                        return 1
                    j = citems[a]
                    cj[nc] = j
                    cx_[nc] = P[j, X]
                    cy_[nc] = P[j, Y]
                    cr_[nc] = P[j, R] + skin
                    nc += 1
        for a in range(cstart[kc], cstart[kc + 1]):
            i = citems[a]
            c = 0
            if i < nf:
                xi = P[i, X]
                yi = P[i, Y]
                ri = P[i, R]
                base = i * W
                last = W - 1
                for q in range(nc):
                    j = cj[q]
                    dx = _min_image(cx_[q] - xi, L, half)
                    dy = cy_[q] - yi
                    rc = ri + cr_[q]
                    tmp[base + min(c, last)] = j
                    c += 1 if (j > i) & (dx * dx + dy * dy < rc * rc) else 0
            if c > W:
                nover += 1
                c = W
            row_len[i] = c
    return nover


@jit
def _fill_range(i0, i1, disks, par, nl, bs):
    """Entries of rows i0 <= i < i1 from ``bs.tmp``: j, i, the carried-over spring and
    dashpot force (``EH[DASH]``) and the pair's gamma_n
    (:func:`granflow.dem.contact._gamma_n`, kept per entry for the law).

    The old list is in the slots before the re-sort (``perm[new slot] = old slot``): the pair's
    old entry is in the old row of the smaller old slot."""
    nf = disks.nf
    mass = disks.mass
    W = nl.W
    tmp = bs.tmp
    perm = bs.perm
    old_start = bs.old_start
    old_nbr = bs.old_nbr
    old_hist = bs.old_hist
    rstart = nl.rstart
    nbr = nl.nbr
    nbi = nl.nbi
    EH = nl.EH
    for i in range(i0, i1):
        oi = perm[i]
        r0 = rstart[i]
        for e in range(rstart[i + 1] - r0):
            k = r0 + e
            j = tmp[i * W + e]
            nbr[k] = j
            nbi[k] = i
            oj = perm[j]
            orow = min(oi, oj)
            ocol = max(oi, oj)
            h = 0.0
            fd = 0.0
            for ko in range(old_start[orow], old_start[orow + 1]):
                if old_nbr[ko] == ocol:
                    h = old_hist[0, ko]
                    fd = old_hist[1, ko]
                    break
            EH[HIST, k] = h
            EH[DASH, k] = fd
            EH[GAMMA_N, k] = _gamma_n(i, j, nf, mass, par)


@jit
def _rebuild_begin(disks, par, nl, bs):
    """First phase of a list build (one thread): cell list, re-sort of the flowing disks by cell
    (``bs.perm[new slot] = old slot``; ``bs.citems`` the cells' disks in new slots) and a copy
    of the old list into ``bs``. Returns (status, cstart, ncx, ncy)."""
    P = disks.P
    F = disks.F
    mass = disks.mass
    ids = disks.ids
    nf = disks.nf
    perm = bs.perm
    n = P.shape[0]
    cstart, cit, cell, ncx, ncy, ok = _cell_list(P, par, n)
    if not ok:
        return ERR_EXTENT, cstart, ncx, ncy
    c = 0
    for a in range(n):
        if cit[a] < nf:
            perm[c] = cit[a]
            c += 1
    for i in range(nf, n):
        perm[i] = i
    inv = np.empty(n, np.int64)
    for i in range(n):
        inv[perm[i]] = i
    P_old = P[:nf].copy()
    F_old = F[:nf].copy()
    m_old = mass[:nf].copy()
    id_old = ids[:nf].copy()
    for i in range(nf):
        o = perm[i]
        for q in range(P.shape[1]):
            P[i, q] = P_old[o, q]
        for q in range(F.shape[1]):
            F[i, q] = F_old[o, q]
        mass[i] = m_old[o]
        ids[i] = id_old[o]
    for a in range(n):
        bs.citems[a] = inv[cit[a]]
    rstart = nl.rstart
    for i in range(n + 1):
        bs.old_start[i] = rstart[i]
    for k in range(rstart[n]):
        bs.old_nbr[k] = nl.nbr[k]
        bs.old_hist[0, k] = nl.EH[HIST, k]
        bs.old_hist[1, k] = nl.EH[DASH, k]
    return OK, cstart, ncx, ncy


@jit
def _rebuild_starts(row_len, rstart, cap):
    """Row starts from the row lengths ``row_len``; ERR_ROW_OVERFLOW if the list exceeds ``cap``."""
    n = row_len.shape[0]
    m = 0
    for i in range(n):
        m += row_len[i]
    if m > cap:
        return ERR_ROW_OVERFLOW
    rstart[0] = 0
    for i in range(n):
        rstart[i + 1] = rstart[i] + row_len[i]
    return OK


@jit
def _rebuild_end(disks, nl):
    """Last phase of a list build (one thread): the transpose and the reference positions of
    the skin test."""
    P = disks.P
    n = P.shape[0]
    rstart = nl.rstart
    nbr = nl.nbr
    tstart = nl.tstart
    tidx = nl.tidx
    m = rstart[n]
    # transpose: counting sort of the entries by their second disk, in increasing k
    for i in range(n + 1):
        tstart[i] = 0
    for k in range(m):
        tstart[nbr[k] + 1] += 1
    for i in range(n):
        tstart[i + 1] += tstart[i]
    fill = tstart[:n].copy()
    for k in range(m):
        j = nbr[k]
        tidx[fill[j]] = k
        fill[j] += 1
    for i in range(n):
        nl.xref[i] = P[i, X]
        nl.yref[i] = P[i, Y]


@jit
def _rebuild(disks, par, nl, bs):
    """The whole list build on one thread (the phases above in order); a status code."""
    st, cstart, ncx, ncy = _rebuild_begin(disks, par, nl, bs)
    if st != OK:
        return st
    ncell = cstart.shape[0] - 1
    nover = _rows_range(0, ncell, disks.nf, disks.P, par, cstart, bs.citems, ncx, ncy, nl.W, bs.tmp,
                        bs.row_len)  # fmt: skip
    if nover > 0:
        return ERR_ROW_OVERFLOW
    st = _rebuild_starts(bs.row_len, nl.rstart, nl.nbr.shape[0])
    if st != OK:
        return st
    _fill_range(0, disks.P.shape[0], disks, par, nl, bs)
    _rebuild_end(disks, nl)
    return OK
